#!/bin/sh
# The browser tests drive Debian's Chromium and its driver (no browser download at test time).
# Installs them when they are missing and this user may (root, or sudo without a password);
# otherwise says in one line how, and the test run goes on (the browser tests then skip, saying why).
if command -v chromium >/dev/null 2>&1 && command -v chromedriver >/dev/null 2>&1; then
    exit 0
fi
if [ "$(id -u)" -eq 0 ]; then
    SUDO=""
elif command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then
    SUDO="sudo"
else
    echo "tests: the browser tests need Chromium: sudo apt-get install chromium chromium-driver" >&2
    exit 0
fi
if ! command -v apt-get >/dev/null 2>&1; then
    echo "tests: the browser tests need Chromium and chromedriver on PATH (no apt-get here to install them)" >&2
    exit 0
fi
echo "tests: installing chromium and chromium-driver for the browser tests" >&2
$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq chromium chromium-driver >&2 \
    || echo "tests: could not install Chromium: sudo apt-get install chromium chromium-driver" >&2
exit 0

#!/bin/sh
# Install teleforce on a host from a clone of the repository.
#   deploy/install.sh                 the virtual environment in <clone>/.venv, nothing else
#   deploy/install.sh --systemd ROLE  also the host's service (ROLE: slave, master or router):
#                                     a `teleforce` system user, /etc/teleforce with the example
#                                     configs (existing files are kept), the systemd unit(s)
# Run as root for --systemd. Certificates are not made here: see `teleforce certs` in docs/deploy.md.
set -eu
PREFIX=$(cd "$(dirname "$0")/.." && pwd)
VENV="$PREFIX/.venv"
ROLE=""
UNITS=/etc/systemd/system
while [ $# -gt 0 ]; do
    case "$1" in
        --systemd|--units-dir)
            [ $# -ge 2 ] || { echo "install: $1 needs a value (see --help)" >&2; exit 2; }
            if [ "$1" = --systemd ]; then ROLE=$2; else UNITS=$2; fi
            shift 2 ;;
        -h|--help) sed -n '2,7p' "$0"; exit 0 ;;
        *) echo "install: unknown argument $1 (see --help)" >&2; exit 2 ;;
    esac
done
case "$ROLE" in ""|slave|master|router) ;; *) echo "install: role must be slave, master or router" >&2; exit 2;; esac

python3 -m venv "$VENV"
"$VENV/bin/pip" install --quiet --upgrade pip
"$VENV/bin/pip" install --quiet "$PREFIX"
"$VENV/bin/teleforce" --help >/dev/null
echo "installed: $VENV/bin/teleforce"
[ -n "$ROLE" ] || exit 0

id teleforce >/dev/null 2>&1 || useradd --system --no-create-home --shell /usr/sbin/nologin teleforce
install -d -m 0755 /etc/teleforce /etc/teleforce/zenoh
install -d -m 0750 -g teleforce /etc/teleforce/pki
for f in "$PREFIX"/deploy/zenoh/*.json5; do
    [ -e "/etc/teleforce/zenoh/$(basename "$f")" ] || install -m 0644 "$f" /etc/teleforce/zenoh/
done
[ -e "/etc/teleforce/$ROLE.toml" ] || install -m 0644 "$PREFIX/deploy/$ROLE.toml" "/etc/teleforce/$ROLE.toml"
install -d "$UNITS"
units="teleforce-$ROLE.service"
[ "$ROLE" = slave ] && units="$units teleforce-can.service"
for u in $units; do
    sed -e "s#@VENV@#$VENV#g" -e "s#@PREFIX@#$PREFIX#g" "$PREFIX/deploy/systemd/$u" > "$UNITS/$u"
done
if command -v systemctl >/dev/null 2>&1 && [ "$UNITS" = /etc/systemd/system ]; then
    systemctl daemon-reload
    echo "edit /etc/teleforce/$ROLE.toml, copy the host's certificates into /etc/teleforce/pki, then:"
    echo "  systemctl enable --now $units"
fi

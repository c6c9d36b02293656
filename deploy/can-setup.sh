#!/bin/sh
# Bring a socketcan interface up at the machine's bit rate (run as root, or by teleforce-can.service).
#   deploy/can-setup.sh [IFACE] [BITRATE]     defaults: can0 500000
# restart-ms lets the controller recover from bus-off by itself; the slave's fail-safe stops the
# valves meanwhile (sensor frames stop).
set -eu
IFACE=${1:-can0}
BITRATE=${2:-500000}
case "$BITRATE" in *[!0-9]*|'') echo "can-setup: bit rate must be a number, got '$BITRATE'" >&2; exit 2;; esac
if ! ip link show "$IFACE" >/dev/null 2>&1; then
    echo "can-setup: no interface $IFACE (is the CAN adapter plugged in and its driver loaded?)" >&2
    exit 1
fi
ip link set "$IFACE" down
ip link set "$IFACE" type can bitrate "$BITRATE" restart-ms 100
ip link set "$IFACE" up
ip -details link show "$IFACE"

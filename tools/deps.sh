#!/bin/sh
# deps.sh - check the libraries bvhd builds against; install them when we can.
#
# Usage: tools/deps.sh [test]   ("test" adds the unit-test library cmocka)
# Each pkg-config module maps to the Debian package that provides it. When
# one is missing this prints exactly which packages to install; when run as
# root with apt-get available it installs them itself.
set -u
modules="libmicrohttpd:libmicrohttpd-dev jansson:libjansson-dev libwebsockets:libwebsockets-dev"
if [ "${1:-}" = "test" ]; then
    modules="$modules cmocka:libcmocka-dev"
fi
missing=""
if ! command -v pkg-config >/dev/null 2>&1; then
    missing="pkg-config"
    for entry in $modules; do missing="$missing ${entry#*:}"; done
else
    for entry in $modules; do
        pkg-config --exists "${entry%%:*}" || missing="$missing ${entry#*:}"
    done
fi
[ -z "$missing" ] && exit 0
echo "bvhd: missing build dependencies; the Debian packages are:$missing" >&2
if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null 2>&1; then
    echo "bvhd: running as root, installing them with apt-get" >&2
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq >&2 && apt-get install -y -qq $missing >&2 && exit 0
    echo "bvhd: apt-get install failed" >&2
    exit 1
fi
echo "bvhd: install them with: sudo apt-get install$missing" >&2
exit 1

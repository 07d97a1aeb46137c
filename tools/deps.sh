#!/bin/sh
# deps.sh - check what bvhd needs on this machine; install what is missing.
#
# Usage: tools/deps.sh          what `make` and `make run` need: a C compiler,
#                               pkg-config and the five -dev libraries
#        tools/deps.sh test     all of that, plus what `make test` needs:
#                               cmocka, oscdump (liblo-tools), node and npm,
#                               the npm packages of package-lock.json,
#                               chromium, nginx, openssl, wrk,
#                               curl, systemd-analyze, git, ca-certificates,
#                               clang (libFuzzer: make fuzz-smoke, make fuzz)
#
# Every check is local (a program on PATH, a pkg-config module, a file), so
# when everything is present this runs no apt-get and touches no network.
# What is missing maps to Debian packages: run as root with apt-get, this
# prints the list and installs it; otherwise it prints the sudo command to
# run and fails. A node already on PATH is kept, whatever its origin; Debian's
# nodejs and npm are installed only when `node` or `npm` is absent. Last,
# `npm ci` installs the locked npm packages when node_modules is missing or
# older than package-lock.json.
set -u
cd "$(dirname "$0")/.." || exit 1

group=build; what="make or make run"
case "${1:-}" in
    "") ;;
    test) group="test"; what="make test" ;;
    *) echo "usage: tools/deps.sh [test]" >&2; exit 2 ;;
esac

missing=""
add() {
    case " $missing " in *" $1 "*) ;; *) missing="${missing:+$missing }$1" ;; esac
}
have() { command -v "$1" >/dev/null 2>&1; }
# have_sbin NAME: a program root finds in /usr/sbin even when PATH lacks it
have_sbin() { have "$1" || [ -x "/usr/sbin/$1" ] || [ -x "/sbin/$1" ]; }
# need_pc MODULE PACKAGE: a pkg-config module; without pkg-config, ask dpkg
need_pc() {
    if have pkg-config; then
        pkg-config --exists "$1" || add "$2"
    elif ! dpkg-query -W -f='${Status}\n' "$2" 2>/dev/null | grep -q '^install ok installed'; then
        add "$2"
    fi
}

# ---- the build: make, make run, and the objects of make test -------------
have cc || add gcc
[ -f /usr/include/stdio.h ] || add libc6-dev
have pkg-config || add pkg-config
need_pc libmicrohttpd libmicrohttpd-dev
need_pc jansson libjansson-dev
need_pc libwebsockets libwebsockets-dev
need_pc liblo liblo-dev
need_pc liburing liburing-dev

# ---- the tests ------------------------------------------------------------
if [ "$group" = test ]; then
    need_pc cmocka libcmocka-dev
    have oscdump || add liblo-tools
    have node || add nodejs
    have npm || add npm
    [ -x "${CHROMIUM:-/usr/bin/chromium}" ] || add chromium
    have_sbin nginx || add nginx
    have wrk || add wrk
    have openssl || add openssl
    have curl || add curl
    have systemd-analyze || add systemd
    have git || add git
    [ -f /etc/ssl/certs/ca-certificates.crt ] || add ca-certificates
    have clang || add clang
fi

if [ -n "$missing" ]; then
    if [ "$(id -u)" != 0 ] || ! have apt-get; then
        echo "bvhd: $what needs these Debian packages: $missing" >&2
        echo "bvhd: install them with:  sudo apt-get install $missing" >&2
        echo "bvhd: then run $what again" >&2
        exit 1
    fi
    echo "bvhd: installing with apt-get (for $what): $missing"
    export DEBIAN_FRONTEND=noninteractive
    # shellcheck disable=SC2086 # the list is words on purpose
    if ! { apt-get update -qq && apt-get install -y -qq $missing; } >&2; then
        echo "bvhd: apt-get install $missing failed" >&2
        exit 1
    fi
fi

# ---- the npm packages of the end-to-end tests, from the committed lock file
if [ "$group" = test ]; then
    stamp=node_modules/.package-lock.json
    if [ ! -f "$stamp" ] || [ -n "$(find package-lock.json -newer "$stamp")" ]; then
        if [ -f "$stamp" ]; then
            echo "bvhd: package-lock.json changed; running npm ci"
        else
            echo "bvhd: node_modules is missing; running npm ci"
        fi
        npm ci --no-audit --no-fund >&2 || { echo "bvhd: npm ci failed" >&2; exit 1; }
        touch "$stamp"
    fi
fi
exit 0

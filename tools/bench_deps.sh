#!/bin/sh
# bench_deps.sh - check what `make bench` needs beyond the build; install what is missing.
#
# Usage: tools/bench_deps.sh
#
# The peers and tools of make bench: Debian's python3-numpy and python3-scipy
# (for /usr/bin/python3: the numpy/scipy peer and the accuracy oracle), wrk,
# nginx (nginx-light when absent) and curl (bench/bench_http.sh), node and npm,
# and the npm packages of package-lock.json (three, pinned, and ws). The same
# pattern as tools/deps.sh: every check is local, so when everything is present
# this runs no apt-get and touches no network. Run as root with apt-get, it
# installs the missing Debian packages (without letting the nginx package start
# a system nginx); otherwise it prints the sudo command and fails. Last, `npm ci`
# runs when node_modules is missing or older than package-lock.json.
set -u
cd "$(dirname "$0")/.." || exit 1

missing=""
add() {
    case " $missing " in *" $1 "*) ;; *) missing="${missing:+$missing }$1" ;; esac
}
have() { command -v "$1" >/dev/null 2>&1; }
have_sbin() { have "$1" || [ -x "/usr/sbin/$1" ] || [ -x "/sbin/$1" ]; }

[ -x /usr/bin/python3 ] || add python3
/usr/bin/python3 -c 'import numpy' 2>/dev/null || add python3-numpy
/usr/bin/python3 -c 'import scipy.spatial.transform' 2>/dev/null || add python3-scipy
have wrk || add wrk
have_sbin nginx || add nginx-light
have curl || add curl
have node || add nodejs
have npm || add npm

if [ -n "$missing" ]; then
    if [ "$(id -u)" != 0 ] || ! have apt-get; then
        echo "bvhd: make bench needs these Debian packages: $missing" >&2
        echo "bvhd: install them with:  sudo apt-get install $missing" >&2
        echo "bvhd: then run make bench again" >&2
        exit 1
    fi
    echo "bvhd: installing with apt-get (for make bench): $missing"
    export DEBIAN_FRONTEND=noninteractive
    # Debian's invoke-rc.d asks policy-rc.d; 101 = do not start the nginx service
    policy_rc=
    if [ ! -e /usr/sbin/policy-rc.d ]; then
        printf '#!/bin/sh\nexit 101\n' >/usr/sbin/policy-rc.d && chmod 755 /usr/sbin/policy-rc.d &&
            policy_rc=1
    fi
    # shellcheck disable=SC2086 # the list is words on purpose
    { apt-get update -qq && apt-get install -y -qq $missing; } >&2
    status=$?
    [ -n "$policy_rc" ] && rm -f /usr/sbin/policy-rc.d
    if [ "$status" != 0 ]; then
        echo "bvhd: apt-get install $missing failed" >&2
        exit 1
    fi
fi

stamp=node_modules/.package-lock.json
if [ ! -f "$stamp" ] || [ ! -d node_modules/three ] || [ -n "$(find package-lock.json -newer "$stamp")" ]; then
    echo "bvhd: node_modules is missing or older than package-lock.json; running npm ci"
    npm ci --no-audit --no-fund >&2 || { echo "bvhd: npm ci failed" >&2; exit 1; }
    touch "$stamp"
fi
exit 0

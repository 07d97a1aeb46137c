#!/usr/bin/env bash
# bench_http.sh - HTTP benchmark of bvhd against nginx serving a static file.
#
#   bench/bench_http.sh [BVHD_BINARY]        (default: build/bvhd of this checkout)
#
# Builds nothing. Starts `BVHD_BINARY serve` on the project's clips/ with the
# access log off, and nginx on a static file of exactly the size of one frame
# response (the bytes of frame 0), both on 127.0.0.1 with the same number of
# workers. Then wrk, with the same threads, connections and duration for
# every target, measures:
#
#   nginx        GET of the static file: the baseline
#   frame-fixed  bvhd GET /clips/walk/frames/0
#   frame-cycle  bvhd GET /clips/walk/frames/{n}, n cycling over every frame
#   ik           bvhd POST /ik from frame 0, LeftUpLeg -> LeftToeBase_end, to a
#                target computed from `bvhd fk` that the chain can reach
#
# Each target first gets a warm-up run (discarded; it also fills bvhd's frame
# cache), then the targets take turns for ROUNDS measured runs and each
# keeps its best round. The table gives req/s, the worst/best spread of the
# rounds, the 50/90/99 % latencies of the best round, and req/s over nginx's.
# Ratios are the figures to compare between runs and machines; absolute
# numbers on these shared 2-core machines drift by tens of percent.
#
# Knobs (environment): BENCH_HTTP_ROUNDS (3), BENCH_HTTP_DURATION (s per
# measured run, 3), BENCH_HTTP_WARMUP (s, 1), BENCH_HTTP_CONNECTIONS (32),
# BENCH_HTTP_THREADS (wrk threads, 2), BENCH_HTTP_WORKERS (bvhd --threads and
# nginx worker_processes, default the number of online cores). About 45 s
# with the defaults.
#
# Needs wrk, nginx and curl. Run as root with apt-get, it installs the missing
# Debian packages itself; otherwise it names them and exits 1. Exit status is
# 1 when a tool is missing or a server does not come up or answers a probe
# wrongly; speed never decides the exit status. The last line is the
# machine-readable `SUMMARY http ...` of bench/README.md.
set -euo pipefail

self=$(basename "$0")
root=$(cd "$(dirname "$0")/.." && pwd)
# shellcheck source=bench/daemon.sh
. "$root/bench/daemon.sh"
bench_dir="$root/bench"
clips_dir="$root/clips"
clip_id=walk
ik_start=LeftUpLeg
ik_end=LeftToeBase_end

duration=${BENCH_HTTP_DURATION:-3}
rounds=${BENCH_HTTP_ROUNDS:-3}
warmup=${BENCH_HTTP_WARMUP:-1}
connections=${BENCH_HTTP_CONNECTIONS:-32}
wrk_threads=${BENCH_HTTP_THREADS:-2}
workers=${BENCH_HTTP_WORKERS:-$(getconf _NPROCESSORS_ONLN 2>/dev/null || echo 2)}

die() {
    echo "$self: $*" >&2
    exit 1
}

# ---- tools ---------------------------------------------------------------

# command -> Debian package
declare -A package_of=([wrk]=wrk [nginx]=nginx-light [curl]=curl [awk]=mawk)

find_nginx() {
    command -v nginx 2>/dev/null || { [ -x /usr/sbin/nginx ] && echo /usr/sbin/nginx; } || true
}

missing_packages() {
    local tool packages=()
    for tool in wrk curl awk; do
        command -v "$tool" >/dev/null 2>&1 || packages+=("${package_of[$tool]}")
    done
    [ -n "$(find_nginx)" ] || packages+=("${package_of[nginx]}")
    echo "${packages[*]:-}"
}

policy_rc_created=
tmp=
bvhd_pid=
nginx_pid=

cleanup() {
    stop_bounded "$bvhd_pid" "$nginx_pid"
    [ -n "$policy_rc_created" ] && rm -f /usr/sbin/policy-rc.d
    [ -n "$tmp" ] && rm -rf "$tmp"
    return 0
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

need=$(missing_packages)
if [ -n "$need" ]; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
        echo "$self: installing $need (apt-get)" >&2
        # Keep the package from starting a system nginx on port 80: Debian's
        # invoke-rc.d asks policy-rc.d, and 101 means "do not start".
        if [ ! -e /usr/sbin/policy-rc.d ]; then
            printf '#!/bin/sh\nexit 101\n' >/usr/sbin/policy-rc.d
            chmod 755 /usr/sbin/policy-rc.d
            policy_rc_created=1
        fi
        # shellcheck disable=SC2086
        { DEBIAN_FRONTEND=noninteractive apt-get update -qq &&
          DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $need; } >&2 ||
            die "apt-get install $need failed"
        [ -n "$policy_rc_created" ] && rm -f /usr/sbin/policy-rc.d
        policy_rc_created=
        need=$(missing_packages)
        [ -z "$need" ] || die "still missing after apt-get: $need"
    else
        die "missing tools; install them with: apt-get install $need"
    fi
fi
nginx_bin=$(find_nginx)

bvhd=${1:-$root/build/bvhd}
[ -x "$bvhd" ] || die "no bvhd binary at $bvhd (build it with make)"
bvhd=$(cd "$(dirname "$bvhd")" && pwd)/$(basename "$bvhd")
[ -r "$clips_dir/$clip_id.bvh" ] || die "no clip at $clips_dir/$clip_id.bvh"
[ -r "$bench_dir/wrk_ik.lua" ] || die "no $bench_dir/wrk_ik.lua"

tmp=$(mktemp -d "${TMPDIR:-/tmp}/bench_http.XXXXXX")
chmod 755 "$tmp" # nginx workers run as 'nobody' when started by root

# ---- bvhd ----------------------------------------------------------------

mkdir "$tmp/web"
cat >"$tmp/bvhd.json" <<EOF
{"bind": "127.0.0.1", "port": 0, "ws_port": 0, "access_log": false}
EOF
"$bvhd" serve --config "$tmp/bvhd.json" --clips "$clips_dir" --port 0 --web "$tmp/web" \
    --threads "$workers" 2>"$tmp/bvhd.log" &
bvhd_pid=$!
bvhd_port=$(wait_http_port "$bvhd_pid" "$tmp/bvhd.log")
if [ -z "$bvhd_port" ]; then
    cat "$tmp/bvhd.log" >&2
    die "bvhd did not report its port"
fi
bvhd_url="http://127.0.0.1:$bvhd_port"

# probe: status and size of one frame response, and the clip's frame count
curl_get() { curl -sS --max-time 5 "$@"; }
probe=$(curl_get -o "$tmp/frame0.json" -w '%{http_code} %{size_download}' \
    "$bvhd_url/clips/$clip_id/frames/0") || die "GET /clips/$clip_id/frames/0 failed"
read -r frame_status frame_bytes <<<"$probe"
[ "$frame_status" = 200 ] || die "GET /clips/$clip_id/frames/0 answered $frame_status"
frame_count=$(curl_get "$bvhd_url/clips/$clip_id" |
    sed -n 's/^{.*"frames":\([0-9][0-9]*\).*/\1/p')
[[ "$frame_count" =~ ^[1-9][0-9]*$ ]] || die "cannot read the frame count of '$clip_id'"

# ---- the IK request: a reachable target from FK of frame 0 ---------------
#
# The end site is moved a fifth of the way toward the chain's base joint:
# closer than it already is, so the chain reaches it by bending.
fk_json=$("$bvhd" fk "$clips_dir/$clip_id.bvh" --frame 0) || die "bvhd fk failed"
target=$(awk -v start="$ik_start" -v end="$ik_end" '
    {
        text = text $0
    }
    END {
        names = text
        sub(/.*"joints":\[/, "", names); sub(/\].*/, "", names)
        gsub(/"/, "", names)
        joint_count = split(names, joint, ",")
        s = e = 0
        for (i = 1; i <= joint_count; i++) {
            if (joint[i] == start) s = i
            if (joint[i] == end) e = i
        }
        points = text
        sub(/.*"positions":\[\[/, "", points); sub(/\]\].*/, "", points)
        point_count = split(points, point, /\],\[/)
        if (!s || !e || point_count != joint_count) exit 1
        split(point[s], a, ","); split(point[e], b, ",")
        printf "[%.6f,%.6f,%.6f]", b[1] + 0.2 * (a[1] - b[1]), b[2] + 0.2 * (a[2] - b[2]),
               b[3] + 0.2 * (a[3] - b[3])
    }' <<<"$fk_json") || die "cannot find joints $ik_start and $ik_end in bvhd fk output"
ik_body="{\"clip\":\"$clip_id\",\"frame\":0,\"start\":\"$ik_start\",\"end\":\"$ik_end\",\"target\":$target}"
probe=$(curl_get -o "$tmp/ik.json" -w '%{http_code} %{size_download}' \
    -H 'Content-Type: application/json' --data-binary "$ik_body" "$bvhd_url/ik") ||
    die "POST /ik failed"
read -r ik_status ik_bytes <<<"$probe"
[ "$ik_status" = 200 ] || { cat "$tmp/ik.json" >&2; echo >&2; die "POST /ik answered $ik_status"; }
ik_reached=$(sed -n 's/.*"reached":\([a-z]*\).*/\1/p' "$tmp/ik.json" | head -n 1)
ik_iterations=$(sed -n 's/.*"iterations":\([0-9]*\).*/\1/p' "$tmp/ik.json" | head -n 1)

# ---- nginx on a static file of the same size ------------------------------

mkdir -p "$tmp/www" "$tmp/nginx"
head -c "$frame_bytes" "$tmp/frame0.json" >"$tmp/www/frame.json"
chmod 644 "$tmp/www/frame.json"
[ "$(wc -c <"$tmp/www/frame.json")" -eq "$frame_bytes" ] || die "static file size mismatch"
# and every frame of the clip at bvhd's own path, for the cycling comparison: nginx serves
# the same bytes under the same URLs, driven by the same wrk script as bvhd
mkdir -p "$tmp/www/clips/$clip_id/frames"
for n in $(seq 0 $((frame_count - 1))); do
    curl_get -o "$tmp/www/clips/$clip_id/frames/$n" "$bvhd_url/clips/$clip_id/frames/$n" ||
        die "GET /clips/$clip_id/frames/$n failed"
done
chmod -R a+rX "$tmp/www"

nginx_build=$("$nginx_bin" -V 2>&1 || true)
temp_paths="client_body_temp_path $tmp/nginx/body;"
for module in proxy fastcgi uwsgi scgi; do
    case "$nginx_build" in
    *"--without-http_${module}_module"*) ;;
    *) temp_paths="$temp_paths ${module}_temp_path $tmp/nginx/$module;" ;;
    esac
done

port_is_free() { ! (exec 3<>"/dev/tcp/127.0.0.1/$1") 2>/dev/null; }

nginx_port=
for _ in 1 2 3 4 5; do
    port=$((20000 + (RANDOM * 32768 + RANDOM) % 40000))
    port_is_free "$port" || continue
    cat >"$tmp/nginx.conf" <<EOF
daemon off;
master_process on;
worker_processes $workers;
pid $tmp/nginx/nginx.pid;
error_log $tmp/nginx/error.log warn;
events { worker_connections 4096; }
http {
    access_log off;
    default_type application/json;
    # The fastest settings measured here for a 2 KB file: one writev of
    # header and body (sendfile adds a syscall) and no open/fstat per request.
    sendfile off;
    open_file_cache max=$((frame_count + 16)) inactive=60s;
    open_file_cache_valid 60s;
    keepalive_timeout 30s;
    keepalive_requests 1000000; # like bvhd: no forced reconnects during a run
    $temp_paths
    server {
        listen 127.0.0.1:$port;
        root $tmp/www;
    }
}
EOF
    "$nginx_bin" -p "$tmp/nginx" -e "$tmp/nginx/error.log" -c "$tmp/nginx.conf" \
        >"$tmp/nginx/stdout.log" 2>&1 &
    nginx_pid=$!
    for _ in $(seq 50); do
        kill -0 "$nginx_pid" 2>/dev/null || break
        if curl -s --max-time 1 -o /dev/null "http://127.0.0.1:$port/frame.json"; then
            nginx_port=$port
            break
        fi
        sleep 0.1
    done
    [ -n "$nginx_port" ] && break
    kill -TERM "$nginx_pid" 2>/dev/null || true
    wait "$nginx_pid" 2>/dev/null || true
    nginx_pid=
done
if [ -z "$nginx_port" ]; then
    cat "$tmp/nginx/error.log" "$tmp/nginx/stdout.log" >&2 2>/dev/null || true
    die "nginx did not start"
fi
nginx_url="http://127.0.0.1:$nginx_port"
probe=$(curl_get -o /dev/null -w '%{http_code} %{size_download}' "$nginx_url/frame.json")
[ "$probe" = "200 $frame_bytes" ] || die "nginx static probe answered '$probe'"

# ---- the frame-cycling script (its own file, as wrk wants) ----------------

cat >"$tmp/wrk_frames.lua" <<'EOF'
-- GET /clips/CLIP/frames/N with N cycling 0 .. COUNT-1 on each connection's
-- thread. Arguments after --: CLIP COUNT. Request texts are built once.
local texts, next_index = {}, 1
function init(args)
    local clip, count = args[1], tonumber(args[2])
    for n = 0, count - 1 do
        texts[#texts + 1] = wrk.format("GET", "/clips/" .. clip .. "/frames/" .. n)
    end
end
function request()
    local text = texts[next_index]
    next_index = next_index % #texts + 1
    return text
end
EOF

# ---- running wrk ------------------------------------------------------------
#
# Neighbours on these machines take whole cores for seconds at a time, so
# one long run per target can land in a quiet or a busy moment. Instead the
# targets take turns, ROUNDS times, and each keeps its best round (most
# req/s), as bench_core keeps its best timing; the worst/best ratio of the
# rounds shows how much the machine moved meanwhile.

targets=(nginx frame-fixed nginx-cycle frame-cycle ik)

# wrk_target NAME SECONDS [wrk options...]: one wrk run against target NAME
wrk_target() {
    local name=$1 seconds=$2
    shift 2
    local common=(-t"$wrk_threads" -c"$connections" -d"${seconds}s" "$@")
    case $name in
    nginx) wrk "${common[@]}" "$nginx_url/frame.json" ;;
    nginx-cycle) wrk "${common[@]}" -s "$tmp/wrk_frames.lua" "$nginx_url/" -- "$clip_id" "$frame_count" ;;
    frame-fixed) wrk "${common[@]}" "$bvhd_url/clips/$clip_id/frames/0" ;;
    frame-cycle) wrk "${common[@]}" -s "$tmp/wrk_frames.lua" "$bvhd_url/" -- "$clip_id" "$frame_count" ;;
    ik) wrk "${common[@]}" -s "$bench_dir/wrk_ik.lua" "$bvhd_url/ik" -- "$ik_body" ;;
    esac
}

# measure NAME ROUND: one measured run; appends
# "NAME ROUND rps p50_us p90_us p99_us errors" to $tmp/results
measure() {
    local name=$1 round=$2 out="$tmp/wrk_$1_$2.txt"
    wrk_target "$name" "$duration" --latency >"$out" 2>&1 ||
        { cat "$out" >&2; die "wrk failed on $name"; }
    awk -v name="$name" -v round="$round" '
        function us(text,   value) {
            value = text + 0
            if (text ~ /us$/) return value
            if (text ~ /ms$/) return value * 1000
            if (text ~ /m$/) return value * 60e6
            if (text ~ /s$/) return value * 1e6
            return value
        }
        $1 == "50%" { p50 = us($2) }
        $1 == "90%" { p90 = us($2) }
        $1 == "99%" { p99 = us($2) }
        $1 == "Requests/sec:" { rps = $2 }
        /Non-2xx or 3xx responses:/ { bad += $NF }
        /Socket errors:/ {
            for (i = 1; i <= NF; i++) if ($i ~ /^[0-9]+,?$/) bad += $i + 0
        }
        END {
            if (rps == "" || p99 == "") exit 1
            printf "%s %s %s %s %s %s %d\n", name, round, rps, p50, p90, p99, bad
        }' "$out" >>"$tmp/results" || { cat "$out" >&2; die "cannot read wrk output for $name"; }
}

cores=$(getconf _NPROCESSORS_ONLN 2>/dev/null || echo '?')
load_before=$(cut -d' ' -f1-3 /proc/loadavg 2>/dev/null || echo '?')
echo "bench_http: wrk -t$wrk_threads -c$connections, $rounds rounds of ${duration}s per target" \
    "(best round kept) after a ${warmup}s warm-up each; servers with $workers workers;" \
    "$cores cores, load average $load_before"
echo "  bvhd  $bvhd_url  frame 0 = $frame_bytes bytes, clip '$clip_id' has $frame_count frames"
echo "  nginx $("$nginx_bin" -v 2>&1 | sed 's/^nginx version: //')  $nginx_url/frame.json  $frame_bytes bytes"
echo "  ik    $ik_start -> $ik_end, target $target: reached $ik_reached in $ik_iterations" \
    "iterations, response $ik_bytes bytes"

for name in "${targets[@]}"; do
    wrk_target "$name" "$warmup" >/dev/null 2>&1 || true
done
: >"$tmp/results"
for round in $(seq "$rounds"); do
    for name in "${targets[@]}"; do
        measure "$name" "$round"
    done
done

kill -0 "$bvhd_pid" 2>/dev/null || { cat "$tmp/bvhd.log" >&2; die "bvhd died during the run"; }

awk -v load_after="$(cut -d' ' -f1-3 /proc/loadavg 2>/dev/null || echo '?')" -v rounds="$rounds" '
    function ms(v) { return sprintf("%.3f", v / 1000) }
    !($1 in best) { order[++count] = $1; worst[$1] = $3 }
    !($1 in best) || $3 + 0 > best[$1] + 0 {
        best[$1] = $3; p50[$1] = $4; p90[$1] = $5; p99[$1] = $6
    }
    $3 + 0 < worst[$1] + 0 { worst[$1] = $3 }
    { bad[$1] += $7 }
    END {
        nginx = best["nginx"]
        printf "\n%-12s %9s %7s %8s %8s %8s %7s %9s\n", "target", "req/s", "spread", "p50 ms",
               "p90 ms", "p99 ms", "errors", "vs nginx"
        for (i = 1; i <= count; i++) {
            n = order[i]
            ratio = n == "nginx" ? "1" : sprintf("%.2f", best[n] / nginx)
            printf "%-12s %9.0f %7.2f %8s %8s %8s %7d %9s\n", n, best[n], worst[n] / best[n],
                   ms(p50[n]), ms(p90[n]), ms(p99[n]), bad[n], ratio
        }
        printf "\nratios of req/s (best round of each):\n"
        printf "  bvhd-frame / nginx = %.2f (fixed frame 0), %.2f (cycling over frames, against nginx cycling)\n",
               best["frame-fixed"] / nginx, best["frame-cycle"] / best["nginx-cycle"]
        printf "  bvhd-ik    / nginx = %.2f\n", best["ik"] / nginx
        printf "  bvhd-ik    / bvhd-frame = %.2f (fixed frame 0)\n", best["ik"] / best["frame-fixed"]
        printf "noise: spread = worst / best round of %d; load average after %s\n", rounds, load_after
        for (i = 1; i <= count; i++)
            if (bad[order[i]] > 0)
                printf "warning: %s had %d non-2xx responses or socket errors\n", order[i], bad[order[i]]
    }' "$tmp/results"

# The machine-readable last line (bench/README.md): the median over rounds of each
# target's req/s, and the median over rounds of each round's bvhd / nginx ratio (the
# targets of one round run seconds apart, so a round's ratio sees one machine state).
awk -v rounds="$rounds" '
    function median(list, n,   i, j, t, a) {
        split(list, a, " ")
        for (i = 1; i <= n; i++)
            for (j = i + 1; j <= n; j++)
                if (a[j] + 0 < a[i] + 0) { t = a[i]; a[i] = a[j]; a[j] = t }
        return n % 2 ? a[(n + 1) / 2] : (a[n / 2] + a[n / 2 + 1]) / 2
    }
    { rps[$1, $2] = $3; bad += $7 }
    END {
        # frame-cycle is judged against nginx cycling over the same files with the same
        # script (each wrk request then costs the client the same Lua call on both sides)
        split("nginx frame-fixed frame-cycle ik nginx-cycle", names, " ")
        split("nginx nginx nginx-cycle nginx nginx", peer, " ")
        line = "SUMMARY http rounds=" rounds
        for (k = 1; k <= 5; k++) {
            list = ""; ratios = ""
            for (r = 1; r <= rounds; r++) {
                list = list " " rps[names[k], r]
                ratios = ratios " " rps[names[k], r] / rps[peer[k], r]
            }
            key = names[k]; gsub(/-/, "_", key)
            line = line sprintf(" %s_rps=%.0f", key, median(list, rounds))
            if (k > 1 && k < 5) vs[k] = sprintf(" %s_vs_nginx=%.4f", key, median(ratios, rounds))
        }
        print line vs[2] vs[3] vs[4] " errors=" bad
    }' "$tmp/results"

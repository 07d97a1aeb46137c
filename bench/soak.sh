#!/usr/bin/env bash
# soak.sh - the long soak of issue 16 (docs/RELIABILITY.md, "Soak").
#
#   bench/soak.sh [BVHD_BINARY]        (default: build/bvhd of this checkout)
#
# Builds nothing. Starts `BVHD_BINARY serve` on the project's clips/ (access
# log off, loopback, free ports) and runs, one after the other:
#
#   frames   wrk, SOAK_CONNECTIONS connections for SOAK_SECONDS, GET
#            /clips/walk/frames/N with N cycling over every frame
#            (bench/wrk_frames.lua)
#   ik       the same on POST /ik, LeftUpLeg -> LeftToeBase_end of walk
#            (bench/wrk_ik.lua)
#   streams  SOAK_STREAMS concurrent 60 fps JSON streams of walk for
#            SOAK_STREAM_SECONDS (build/bench/bench_stream_client)
#
# Each phase starts with a warm-up of its own load (SOAK_WARMUP s of wrk; the
# first SOAK_STREAM_WARMUP s of the streams), after which the daemon's VmRSS
# is the phase's baseline; /proc/PID/status is then sampled every second.
# A phase passes with zero errors (wrk: no non-2xx answer, no socket error
# of any kind, timeouts included; streams: no refused connection, no error
# message, no stream closed: the load client's exit status) and resident
# memory flat: the largest and
# the last sample within SOAK_RSS_RATIO (1.10) of the baseline. The table
# gives requests (frames received for streams), rate (the share of frames
# on time for streams: the load client's definition), errors, the three RSS figures
# and the verdict. Exit status 1 when a phase fails, a tool is missing or
# the daemon does not come up or dies.
#
# Knobs (environment): SOAK_SECONDS (60), SOAK_CONNECTIONS (64),
# SOAK_THREADS (wrk threads, 2), SOAK_WARMUP (10), SOAK_STREAMS (200),
# SOAK_STREAM_SECONDS (300, including SOAK_STREAM_WARMUP, 30),
# SOAK_RSS_RATIO (1.10). About 8 minutes with the defaults.
#
# Needs wrk, curl and the load client (make build/bench/bench_stream_client).
set -euo pipefail

self=$(basename "$0")
root=$(cd "$(dirname "$0")/.." && pwd)
# shellcheck source=bench/daemon.sh
. "$root/bench/daemon.sh"

seconds=${SOAK_SECONDS:-60}
connections=${SOAK_CONNECTIONS:-64}
wrk_threads=${SOAK_THREADS:-2}
warmup=${SOAK_WARMUP:-10}
streams=${SOAK_STREAMS:-200}
stream_seconds=${SOAK_STREAM_SECONDS:-300}
stream_warmup=${SOAK_STREAM_WARMUP:-30}
rss_ratio=${SOAK_RSS_RATIO:-1.10}

die() {
    echo "$self: $*" >&2
    exit 1
}

for tool in wrk curl awk; do
    command -v "$tool" >/dev/null 2>&1 || die "$tool is missing (Debian package $tool; tools/deps.sh test)"
done
bvhd=${1:-$root/build/bvhd}
[ -x "$bvhd" ] || die "no bvhd binary at $bvhd (build it with make)"
client_bin=${SOAK_STREAM_CLIENT_BIN:-$root/build/bench/bench_stream_client}
[ -x "$client_bin" ] || die "no load client at $client_bin (make build/bench/bench_stream_client)"
[ "$stream_seconds" -gt "$stream_warmup" ] || die "SOAK_STREAM_SECONDS must exceed SOAK_STREAM_WARMUP"

tmp=
bvhd_pid=
sampler_pid=
cleanup() {
    stop_bounded "$sampler_pid" "$bvhd_pid"
    [ -n "$tmp" ] && rm -rf "$tmp"
    return 0
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

tmp=$(mktemp -d "${TMPDIR:-/tmp}/soak.XXXXXX")
cat >"$tmp/bvhd.json" <<JSON
{"bind": "127.0.0.1", "port": 0, "ws_port": 0, "access_log": false, "web_dir": "$tmp",
 "ws_max_clients": $((streams + 64))}
JSON
ulimit -n 16384 2>/dev/null || ulimit -n "$(ulimit -Hn)" 2>/dev/null || true

"$bvhd" serve --config "$tmp/bvhd.json" --clips "$root/clips" 2>"$tmp/bvhd.log" &
bvhd_pid=$!
http_port=$(wait_http_port "$bvhd_pid" "$tmp/bvhd.log")
[ -n "$http_port" ] || { cat "$tmp/bvhd.log" >&2; die "bvhd did not start"; }
url="http://127.0.0.1:$http_port"
ws_port=$(curl -sf --max-time 5 "$url/stream-info" | sed -n 's/.*"port":\([0-9][0-9]*\).*/\1/p')
info=$(curl -sf --max-time 5 "$url/clips/walk") || die "no clip walk at $url"
frames=$(sed -n 's/^{.*"frames":\([0-9][0-9]*\).*/\1/p' <<<"$info")
duration=$(sed -n 's/.*"duration":\([0-9.eE+-][0-9.eE+-]*\).*/\1/p' <<<"$info")
[ -n "$ws_port" ] && [ -n "$frames" ] && [ -n "$duration" ] || die "cannot read the stream port or walk's frames"
ik_body='{"clip":"walk","frame":0,"start":"LeftUpLeg","end":"LeftToeBase_end","target":[15,-70,20]}'
ik_status=$(curl -s -o /dev/null -w '%{http_code}' --max-time 5 -H 'Content-Type: application/json' \
    --data-binary "$ik_body" "$url/ik")
[ "$ik_status" = 200 ] || die "POST /ik answered $ik_status"

echo "bvhd: $bvhd (pid $bvhd_pid), $url/, stream port $ws_port, $(nproc) cores"
echo "soak: wrk -t$wrk_threads -c$connections -d${seconds}s --timeout 10s after a ${warmup} s warm-up;" \
    "$streams streams for ${stream_seconds} s (baseline at ${stream_warmup} s)"

rss_kib() { awk '/^VmRSS:/ { print $2 }' "/proc/$bvhd_pid/status"; }

# sample VmRSS every second into FILE until stopped
start_sampler() {
    : >"$1"
    ( while kill -0 "$bvhd_pid" 2>/dev/null; do rss_kib >>"$1" || true; sleep 1; done ) &
    sampler_pid=$!
}
stop_sampler() {
    kill -TERM "$sampler_pid" 2>/dev/null || true
    wait "$sampler_pid" 2>/dev/null || true
    sampler_pid=
}

rows=()
failed=0

# record NAME COUNT RATE ERRORS BASELINE SAMPLES_FILE: one table row
record() {
    local name=$1 count=$2 rate=$3 errors=$4 base=$5 samples=$6 max last verdict
    max=$(sort -n "$samples" | tail -n 1)
    last=$(tail -n 1 "$samples")
    [ -n "$max" ] || { max=$(rss_kib); last=$max; }
    verdict=$(awk -v b="$base" -v m="$max" -v l="$last" -v r="$rss_ratio" -v e="$errors" \
        'BEGIN { print (e == 0 && m <= b * r && l <= b * r) ? "ok" : "FAIL" }')
    [ "$verdict" = ok ] || failed=1
    rows+=("$(printf '%-8s %12s %10s %7s %10s %10s %10s %8s  %s' "$name" "$count" "$rate" "$errors" \
        "$base" "$max" "$last" "$(awk -v b="$base" -v m="$max" 'BEGIN { printf "%.3f", m / b }')" "$verdict")")
}

# wrk_phase NAME SCRIPT ARGS...: warm-up, baseline, the measured run
wrk_phase() {
    local name=$1 script=$2
    shift 2
    wrk -t"$wrk_threads" -c"$connections" -d"${warmup}s" --timeout 10s -s "$script" "$url" -- "$@" \
        >"$tmp/$name.warmup.txt"
    local base
    base=$(rss_kib)
    start_sampler "$tmp/$name.rss"
    wrk -t"$wrk_threads" -c"$connections" -d"${seconds}s" --timeout 10s -s "$script" "$url" -- "$@" \
        >"$tmp/$name.txt"
    stop_sampler
    kill -0 "$bvhd_pid" 2>/dev/null || { cat "$tmp/bvhd.log" >&2; die "bvhd died during $name"; }
    local count rate non2xx sockets
    count=$(awk '/requests in/ { print $1 }' "$tmp/$name.txt")
    rate=$(awk '/^Requests\/sec:/ { printf "%.0f", $2 }' "$tmp/$name.txt")
    non2xx=$(awk '/Non-2xx or 3xx responses:/ { print $NF }' "$tmp/$name.txt")
    # "Socket errors: connect A, read B, write C, timeout D"
    sockets=$(awk '/Socket errors:/ { gsub(/,/, ""); print $4 + $6 + $8 + $10 }' "$tmp/$name.txt")
    echo "--- wrk $name (measured run)"
    cat "$tmp/$name.txt"
    record "$name" "$count" "$rate/s" "$(( ${non2xx:-0} + ${sockets:-0} ))" "$base" "$tmp/$name.rss"
}

wrk_phase frames "$root/bench/wrk_frames.lua" walk "$frames"
wrk_phase ik "$root/bench/wrk_ik.lua" "$ik_body"

# ---- streams: one step of the load client, measured after its warm-up ----
start_sampler "$tmp/streams.rss.all"
client_status=0
"$client_bin" --port "$ws_port" --pid "$bvhd_pid" --duration "$duration" --fps 60 \
    --levels "$streams" --formats json --warmup "$stream_warmup" \
    --window "$((stream_seconds - stream_warmup))" >"$tmp/streams.txt" 2>&1 || client_status=$?
stop_sampler
kill -0 "$bvhd_pid" 2>/dev/null || { cat "$tmp/bvhd.log" >&2; die "bvhd died during the streams"; }
echo "--- streams (bench_stream_client)"
cat "$tmp/streams.txt"
# baseline: the sample at the end of the warm-up (connecting takes a few s too)
base_line=$((stream_warmup + 5))
base=$(sed -n "${base_line}p" "$tmp/streams.rss.all")
[ -n "$base" ] || base=$(head -n 1 "$tmp/streams.rss.all")
tail -n +"$base_line" "$tmp/streams.rss.all" >"$tmp/streams.rss"
read -r expected received on_time < <(awk -v n="$streams" '$1 == "json" && $2 == n { print $3, $4, $5 }' "$tmp/streams.txt")
stream_errors=$(( client_status != 0 ))
[ -n "${received:-}" ] || { stream_errors=1; received=0; on_time=0; }
record streams "$received" "$on_time%" "$stream_errors" "$base" "$tmp/streams.rss"

echo
echo "soak of $bvhd on $(nproc) cores: errors = non-2xx + socket errors (wrk), a stream error (streams); RSS in KiB"
printf '%-8s %12s %10s %7s %10s %10s %10s %8s  %s\n' phase "requests" rate errors "rss base" "rss max" "rss end" max/base verdict
printf '%s\n' "${rows[@]}"
kill -0 "$bvhd_pid" 2>/dev/null || die "bvhd is not alive at the end"
exit "$failed"

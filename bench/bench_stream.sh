#!/usr/bin/env bash
# bench_stream.sh - load benchmark of bvhd's WebSocket pose stream.
#
#   bench/bench_stream.sh [BVHD_BINARY]        (default build/bvhd)
#
# Builds nothing. Starts `BVHD_BINARY serve` on the project's clips/ (access
# log off, ws_max_clients raised, no per-address cap (every load connection is 127.0.0.1), loopback, free ports) from a temporary
# config, runs a load client against it (N concurrent 60 fps streams of
# walk, JSON then binary, growing N until under 99 % of frames arrive on
# time in two windows of the same N), and stops the daemon. The load client is build/bench/
# bench_stream_client (C, epoll or libwebsockets; `make build/bench/bench_stream_client`),
# or bench/bench_stream.mjs (Node) with BENCH_STREAM_CLIENT=node. The
# definitions (on time, expected, CPU per 1000 frames) are at the top of
# both; the load client shares the machine's cores with bvhd and prints its
# own CPU share. The last line is
#   SUMMARY stream json_streams=N binary_streams=N json_cpu_ms_per_1000=X binary_cpu_ms_per_1000=Y
# (the C client's; `make bench` parses it).
#
# Knobs (environment): BENCH_STREAM_WINDOW (s measured per step, default 3),
# BENCH_STREAM_LEVELS (C: 500,1000,2000,3000; node: 50,100,...,3200),
# BENCH_STREAM_FPS (60), BENCH_STREAM_THREADS (C client threads, 1),
# BENCH_STREAM_ENGINE (C client: raw, plain sockets and epoll; or lws),
# BENCH_STREAM_CLIENT (c or node), BENCH_STREAM_BUDGET (node: s, 75),
# BENCH_STREAM_WS_THREADS (the daemon's ws_threads; unset: its default, one
# service thread per online core), BENCH_STREAM_IO_URING (true or false: the
# daemon's ws_io_uring; unset: its default, true).
# About 40-80 s with the defaults.
#
# Needs curl; the Node client needs node and the npm package ws (npm ci).
# Exit status is 1 when something is missing or the daemon does not come up;
# speed never decides the exit status.
set -euo pipefail

self=$(basename "$0")
root=$(cd "$(dirname "$0")/.." && pwd)
# shellcheck source=bench/daemon.sh
. "$root/bench/daemon.sh"

die() {
    echo "$self: $*" >&2
    exit 1
}

bvhd=${1:-$root/build/bvhd}
[ -x "$bvhd" ] || die "no bvhd binary at $bvhd (build it with make)"
bvhd=$(cd "$(dirname "$bvhd")" && pwd)/$(basename "$bvhd")
client=${BENCH_STREAM_CLIENT:-c}
client_bin=${BENCH_STREAM_CLIENT_BIN:-$root/build/bench/bench_stream_client}
floor_bin=${BENCH_STREAM_FLOOR_BIN:-$root/build/bench/bench_send_floor}
if [ "$client" = node ]; then
    command -v node >/dev/null 2>&1 || die "node is missing"
    [ -d "$root/node_modules/ws" ] || die "the npm package ws is missing: run npm ci in $root"
else
    [ -x "$client_bin" ] || die "no load client at $client_bin (make build/bench/bench_stream_client)"
    command -v curl >/dev/null 2>&1 || die "curl is missing"
fi
[ -r "$root/clips/walk.bvh" ] || die "no clip at $root/clips/walk.bvh"

tmp=
bvhd_pid=
cleanup() {
    stop_bounded "$bvhd_pid"
    [ -n "$tmp" ] && rm -rf "$tmp"
    return 0
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

tmp=$(mktemp -d "${TMPDIR:-/tmp}/bench_stream.XXXXXX")
ws_threads_line=
if [ -n "${BENCH_STREAM_WS_THREADS:-}" ]; then
    case $BENCH_STREAM_WS_THREADS in *[!0-9]*) die "BENCH_STREAM_WS_THREADS is not a number" ;; esac
    ws_threads_line=$'\n  "ws_threads": '"$BENCH_STREAM_WS_THREADS,"
fi
if [ -n "${BENCH_STREAM_IO_URING:-}" ]; then
    case $BENCH_STREAM_IO_URING in true|false) ;; *) die "BENCH_STREAM_IO_URING is true or false" ;; esac
    ws_threads_line="$ws_threads_line"$'\n  "ws_io_uring": '"$BENCH_STREAM_IO_URING,"
fi
cat >"$tmp/bvhd.json" <<JSON
{
  "_comment": "bench_stream.sh: loopback, free ports, no access log, room for many stream clients",
  "bind": "127.0.0.1",
  "port": 0,
  "ws_port": 0,
  "clips_dir": "$root/clips",
  "web_dir": "$tmp",
  "access_log": false,
  "ws_max_clients": 8000,$ws_threads_line
  "ws_max_per_address": 0
}
JSON

# more descriptors than clients: one per stream, plus the HTTP side
ulimit -n 16384 2>/dev/null || ulimit -n "$(ulimit -Hn)" 2>/dev/null || true

"$bvhd" serve --config "$tmp/bvhd.json" 2>"$tmp/bvhd.log" &
bvhd_pid=$!
http_port=$(wait_http_port "$bvhd_pid" "$tmp/bvhd.log")
[ -n "$http_port" ] || { cat "$tmp/bvhd.log" >&2; die "bvhd did not start"; }

echo "bvhd: $bvhd (pid $bvhd_pid), http://127.0.0.1:$http_port/"
status=0
if [ "$client" = node ]; then
    node "$root/bench/bench_stream.mjs" --url "http://127.0.0.1:$http_port" --pid "$bvhd_pid" \
        --fps "${BENCH_STREAM_FPS:-60}" --window "${BENCH_STREAM_WINDOW:-3}" \
        --levels "${BENCH_STREAM_LEVELS:-50,100,200,400,800,1600,3200}" \
        --budget "${BENCH_STREAM_BUDGET:-75}" || status=$?
else
    ws_port=$(curl -sf --max-time 5 "http://127.0.0.1:$http_port/stream-info" | sed -n 's/.*"port":\([0-9][0-9]*\).*/\1/p')
    duration=$(curl -sf --max-time 5 "http://127.0.0.1:$http_port/clips/walk" | sed -n 's/.*"duration":\([0-9.eE+-][0-9.eE+-]*\).*/\1/p')
    [ -n "$ws_port" ] && [ -n "$duration" ] || die "no stream port or no clip walk at http://127.0.0.1:$http_port/"
    frame_bytes=$(curl -sf --max-time 5 "http://127.0.0.1:$http_port/clips/walk/frames/0" | wc -c)
    # the client's table as it comes; its SUMMARY line is printed last, with the floor's fields
    "$client_bin" --port "$ws_port" --pid "$bvhd_pid" --duration "$duration" \
        --fps "${BENCH_STREAM_FPS:-60}" --window "${BENCH_STREAM_WINDOW:-3}" \
        --levels "${BENCH_STREAM_LEVELS:-500,1000,2000,3000}" \
        --threads "${BENCH_STREAM_THREADS:-1}" --engine "${BENCH_STREAM_ENGINE:-raw}" \
        >"$tmp/client.out" || status=$?
    grep -v '^SUMMARY stream' "$tmp/client.out" || true
    summary=$(grep '^SUMMARY stream' "$tmp/client.out" | tail -n 1)
fi
kill -0 "$bvhd_pid" 2>/dev/null || { cat "$tmp/bvhd.log" >&2; die "bvhd died during the benchmark"; }
if [ "$client" != node ]; then
    # The floor: bare send()s of a frame's size over as many loopback connections as the
    # level each format's CPU figure was taken at (bench_send_floor.c), so that figure can be
    # read against what the kernel alone costs here, in the same run.
    extra=""
    if [ -n "$summary" ] && [ -x "$floor_bin" ]; then
        for format in json binary; do
            n=$(printf '%s\n' "$summary" | sed -n "s/.* ${format}_streams=\([0-9]*\).*/\1/p")
            [ -n "$n" ] && [ "$n" -gt 0 ] || n=${BENCH_STREAM_LEVELS:-500}; n=${n%%,*}
            floor_out=$("$floor_bin" --streams "$n" --bytes "${frame_bytes:-1024}" \
                --fps "${BENCH_STREAM_FPS:-60}" --seconds "${BENCH_STREAM_WINDOW:-3}") ||
                { printf '%s\n' "$floor_out" >&2; die "bench_send_floor failed"; }
            printf '%s (%s level)\n' "$(printf '%s\n' "$floor_out" | head -n 1)" "$format"
            extra="$extra ${format}_floor_ms_per_1000=$(printf '%s\n' "$floor_out" |
                sed -n 's/^SUMMARY floor .* ms_per_1000=\([0-9.]*\) .*/\1/p')"
        done
    fi
    [ -n "$summary" ] && echo "$summary$extra"
fi
exit "$status"

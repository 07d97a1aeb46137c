# bench/daemon.sh - what the benchmark scripts share (sourced by bench_http.sh,
# bench_stream.sh and soak.sh): stopping a process within a bounded time, and
# the HTTP port `bvhd serve` logs once it listens.

# stop_bounded PID...: SIGTERM to each live one, SIGKILL to any still alive
# after 5 s, then reap them. Empty arguments are skipped.
stop_bounded() {
    local pid
    for pid in "$@"; do
        [ -n "$pid" ] && kill -TERM "$pid" 2>/dev/null || true
    done
    for pid in "$@"; do
        [ -n "$pid" ] || continue
        for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
        kill -KILL "$pid" 2>/dev/null || true
        wait "$pid" 2>/dev/null || true
    done
    return 0
}

# wait_http_port PID LOG: prints the port of the first "bvhd: listening on"
# line in LOG, waiting up to 10 s while PID lives; prints nothing when the
# line never comes.
wait_http_port() {
    local pid=$1 log=$2 port=
    for _ in $(seq 100); do
        port=$(sed -n 's|^bvhd: listening on http://127\.0\.0\.1:\([0-9][0-9]*\)/.*|\1|p' "$log" | head -n 1)
        [ -n "$port" ] && break
        kill -0 "$pid" 2>/dev/null || break
        sleep 0.1
    done
    printf '%s' "$port"
}

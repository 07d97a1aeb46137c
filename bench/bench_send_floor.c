/* bench_send_floor.c - what the kernel alone costs a stream server here: the
 * baseline of bench_stream.sh's "server CPU per 1000 frames".
 *
 *   bench_send_floor [--streams N] [--bytes B] [--fps F] [--seconds S]
 *
 * N loopback TCP connections (TCP_NODELAY on both ends, as libwebsockets and
 * the load client set). A sender thread writes one B-byte message to each
 * connection F times a second, in batches every 2 ms of the connections
 * due by then (bvhd's stream thread sends in batches the same way: its
 * BATCH_EARLY_S). Every connection is due on the same ticks, the multiples
 * of 1 / F, as bvhd's subscriptions at one fps are (src/core/player.h);
 * `--phases spread` spreads them evenly over a period instead, as bvhd's
 * were before (each subscription on its own start phase). One send() per
 * message and nothing else: no
 * WebSocket framing, no encoding, no schedule heap, no poll set. A reader
 * thread drains every connection from one epoll set, woken as the load
 * client's raw engine is. After a second of warm-up it measures S seconds:
 * the sender thread's CPU time (CLOCK_THREAD_CPUTIME_ID, user + system)
 * per 1000 messages is the floor a server on this machine pays for each
 * frame it sends over loopback, since loopback runs the receiver's TCP
 * input inside the sender's send().
 *
 * Its last line:
 *   SUMMARY floor streams=N bytes=B sent=M ms_per_1000=X reader_ms_per_1000=Y
 * Exit status 1 when the connections cannot be set up or a message is lost.
 */
#define _GNU_SOURCE
#include <arpa/inet.h>
#include <errno.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/epoll.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

enum { BATCH_NS = 2000000, READ_BYTES = 1 << 16 };

typedef struct {
    int count;
    int *receive_fds;
    atomic_bool stop;
    atomic_llong received_bytes;
    double cpu_s; /* the reader thread's, over the measured window */
    atomic_bool measuring;
    double cpu_at_start;
} reader_state;

static double clock_s(clockid_t id)
{
    struct timespec ts;
    clock_gettime(id, &ts);
    return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

static void die(const char *what)
{
    fprintf(stderr, "bench_send_floor: %s: %s\n", what, strerror(errno));
    exit(1);
}

static void *read_all(void *arg)
{
    reader_state *r = arg;
    int epoll_fd = epoll_create1(EPOLL_CLOEXEC);
    if (epoll_fd < 0)
        die("epoll_create1");
    for (int i = 0; i < r->count; i++) {
        struct epoll_event e = {.events = EPOLLIN, .data.fd = r->receive_fds[i]};
        if (epoll_ctl(epoll_fd, EPOLL_CTL_ADD, r->receive_fds[i], &e) < 0)
            die("epoll_ctl");
    }
    static unsigned char buffer[READ_BYTES];
    struct epoll_event events[256];
    bool started = false;
    while (!atomic_load(&r->stop)) {
        if (!started && atomic_load(&r->measuring)) {
            started = true;
            r->cpu_at_start = clock_s(CLOCK_THREAD_CPUTIME_ID);
        }
        int n = epoll_wait(epoll_fd, events, 256, 10);
        for (int i = 0; i < n; i++) {
            ssize_t got;
            while ((got = recv(events[i].data.fd, buffer, sizeof buffer, MSG_DONTWAIT)) > 0)
                atomic_fetch_add(&r->received_bytes, got);
        }
    }
    r->cpu_s = clock_s(CLOCK_THREAD_CPUTIME_ID) - r->cpu_at_start;
    close(epoll_fd);
    return NULL;
}

/* Connect `count` pairs over loopback: send_fds[i] is the accepted end. */
static void connect_pairs(int count, int *send_fds, int *receive_fds)
{
    int listener = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    struct sockaddr_in address = {.sin_family = AF_INET, .sin_addr.s_addr = htonl(INADDR_LOOPBACK)};
    socklen_t length = sizeof address;
    if (listener < 0 || bind(listener, (struct sockaddr *)&address, sizeof address) < 0 ||
        listen(listener, 4096) < 0 || getsockname(listener, (struct sockaddr *)&address, &length) < 0)
        die("listen on loopback");
    int one = 1;
    for (int i = 0; i < count; i++) {
        receive_fds[i] = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
        if (receive_fds[i] < 0 ||
            connect(receive_fds[i], (struct sockaddr *)&address, sizeof address) < 0 ||
            (send_fds[i] = accept4(listener, NULL, NULL, SOCK_CLOEXEC)) < 0)
            die("connect over loopback (ulimit -n?)");
        setsockopt(send_fds[i], IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
        setsockopt(receive_fds[i], IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    }
    close(listener);
}

int main(int argc, char **argv)
{
    int streams = 1000, bytes = 1024;
    double fps = 60, seconds = 3, warmup_s = 1;
    bool spread = false;
    for (int i = 1; i < argc; i++) {
        const char *value = i + 1 < argc ? argv[i + 1] : NULL;
        if (value && strcmp(argv[i], "--streams") == 0)
            streams = atoi(value);
        else if (value && strcmp(argv[i], "--bytes") == 0)
            bytes = atoi(value);
        else if (value && strcmp(argv[i], "--fps") == 0)
            fps = atof(value);
        else if (value && strcmp(argv[i], "--seconds") == 0)
            seconds = atof(value);
        else if (value && strcmp(argv[i], "--phases") == 0 &&
                 (strcmp(value, "aligned") == 0 || strcmp(value, "spread") == 0))
            spread = strcmp(value, "spread") == 0;
        else {
            fprintf(stderr, "usage: bench_send_floor [--streams N] [--bytes B] [--fps F] [--seconds S] "
                            "[--phases aligned|spread]\n");
            return 2;
        }
        i++;
    }
    if (!(streams >= 1 && streams <= 100000 && bytes >= 1 && bytes <= (1 << 20) && fps > 0 &&
          fps <= 1000 && seconds > 0 && seconds <= 600)) {
        fprintf(stderr, "bench_send_floor: --streams 1..100000, --bytes 1..1048576, --fps 0..1000, "
                        "--seconds 0..600\n");
        return 2;
    }
    struct rlimit limit;
    if (getrlimit(RLIMIT_NOFILE, &limit) == 0 && limit.rlim_cur < (rlim_t)(2 * streams + 64)) {
        limit.rlim_cur = limit.rlim_max < (rlim_t)(2 * streams + 64) ? limit.rlim_max
                                                                     : (rlim_t)(2 * streams + 64);
        setrlimit(RLIMIT_NOFILE, &limit);
    }
    int *send_fds = calloc((size_t)streams, sizeof *send_fds);
    reader_state reader = {.count = streams, .receive_fds = calloc((size_t)streams, sizeof(int))};
    unsigned char *message = malloc((size_t)bytes);
    if (!send_fds || !reader.receive_fds || !message)
        die("out of memory");
    memset(message, 'x', (size_t)bytes);
    connect_pairs(streams, send_fds, reader.receive_fds);
    pthread_t reader_thread;
    if (pthread_create(&reader_thread, NULL, read_all, &reader))
        die("pthread_create");

    /* connection i is due at start + (k + phase) / fps: phase 0 (aligned, every connection on
     * the same ticks; sent in connection order), or i / streams (spread evenly over a period) */
    const double phase_step = spread ? 1.0 / streams : 0.0;
    double start = clock_s(CLOCK_MONOTONIC), period = 1.0 / fps;
    double measure_from = start + warmup_s, measure_to = measure_from + seconds;
    long long *k = calloc((size_t)streams, sizeof *k);
    if (!k)
        die("out of memory");
    long long sent = 0, sent_measured = 0, attempted = 0;
    double cpu_from = 0;
    bool measuring = false;
    int next = 0; /* the connection due first (round robin keeps them in order) */
    for (;;) {
        double now = clock_s(CLOCK_MONOTONIC);
        if (!measuring && now >= measure_from) {
            measuring = true;
            cpu_from = clock_s(CLOCK_THREAD_CPUTIME_ID);
            atomic_store(&reader.measuring, true);
        }
        if (now >= measure_to)
            break;
        double batch_end = now + BATCH_NS * 1e-9;
        for (;;) {
            double due = start + ((double)next * phase_step + (double)k[next]) * period;
            if (due > batch_end)
                break;
            attempted++;
            if (send(send_fds[next], message, (size_t)bytes, MSG_DONTWAIT | MSG_NOSIGNAL) == bytes) {
                sent++;
                sent_measured += measuring && due < measure_to;
            }
            k[next]++;
            next = (next + 1) % streams;
        }
        double due = start + ((double)next * phase_step + (double)k[next]) * period;
        double wait = due - BATCH_NS * 1e-9 - clock_s(CLOCK_MONOTONIC);
        if (wait > 0) {
            struct timespec ts = {(time_t)wait, (long)((wait - (double)(time_t)wait) * 1e9)};
            nanosleep(&ts, NULL);
        }
    }
    double cpu = clock_s(CLOCK_THREAD_CPUTIME_ID) - cpu_from;
    /* let the reader drain what is in flight, then stop it */
    for (int wait = 0; wait < 200 && atomic_load(&reader.received_bytes) < sent * bytes; wait++) {
        struct timespec ts = {0, 10000000};
        nanosleep(&ts, NULL);
    }
    atomic_store(&reader.stop, true);
    pthread_join(reader_thread, NULL);
    long long received = atomic_load(&reader.received_bytes);
    for (int i = 0; i < streams; i++) {
        close(send_fds[i]);
        close(reader.receive_fds[i]);
    }
    printf("bench_send_floor: %d loopback TCP connections, %d-byte messages at %g fps (%s), %g s measured: "
           "%lld sent (%.1f %% of the %.0f due), sender %.2f ms of CPU per 1000 sends (%.0f %% of a core), "
           "reader %.2f ms per 1000\n",
           streams, bytes, fps, spread ? "spread phases" : "aligned ticks", seconds, sent_measured, 100.0 * (double)sent_measured / (streams * fps * seconds),
           streams * fps * seconds, cpu / (double)sent_measured * 1e6,
           cpu / seconds * 100, reader.cpu_s / (double)sent_measured * 1e6);
    printf("SUMMARY floor streams=%d bytes=%d sent=%lld ms_per_1000=%.2f reader_ms_per_1000=%.2f\n",
           streams, bytes, sent_measured, cpu / (double)sent_measured * 1e6,
           reader.cpu_s / (double)sent_measured * 1e6);
    free(k);
    free(message);
    free(send_fds);
    free(reader.receive_fds);
    if (received != sent * (long long)bytes || sent != attempted) {
        fprintf(stderr, "bench_send_floor: %lld bytes received of %lld sent (%lld sends short)\n", received,
                sent * (long long)bytes, attempted - sent);
        return 1;
    }
    return 0;
}

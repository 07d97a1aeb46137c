/* bench_stream_client.c - a C load client for bvhd's WebSocket pose stream:
 * steps, definitions, report, and the libwebsockets client engine.
 *
 *   build/bench/bench_stream_client --port WS_PORT --pid BVHD_PID --duration S [options]
 *
 * Holds N concurrent streams of one clip at a fixed fps, for growing N, once
 * in JSON and once in binary, and prints per step the frames expected and
 * received, the share on time, the p99 lateness, the daemon's CPU time per
 * 1000 frames (utime + stime of /proc/PID/stat around the window) and this
 * client's own CPU share, so a step the client cannot carry is marked as
 * such. A step under 99 % on time is measured once more (a second window,
 * printed as "again"): on this shared host a stall of a second or two can
 * take a whole 3 s window, as when the bare-send floor of the same run
 * missed its own ticks at 500 connections. Growth stops, per format, at the
 * first N whose two windows are both under 99 % on time.
 *
 * The definitions are bench/bench_stream.mjs's (the Node client):
 *   origin    arrival of the stream's "subscribed" reply
 *   due       origin + t, t the frame's clip time unwrapped across loops
 *             (a t smaller than the last one adds one clip duration)
 *   on time   arrival <= due + one frame interval
 *   expected  N x fps x window; a frame counts when its due time falls in
 *             [last origin + warm-up, that + window]
 *
 * The last line is the summary `make bench` parses:
 *   SUMMARY stream json_streams=N binary_streams=N json_cpu_ms_per_1000=X
 *           binary_cpu_ms_per_1000=Y
 * (on one line): the largest N of each format with >= 99 % on time, and the
 * daemon's CPU ms per 1000 frames at that N (at the first N when none held).
 *
 * Options: --clip ID (walk) --fps F (60) --window S (3) --warmup S (0.5)
 *   --levels 500,1000,2000 --formats json,binary --threads T (1: service
 *   threads of this client, each with its own context and share of the
 *   streams) --engine raw|lws (raw: the default) --host 127.0.0.1
 *
 * Engines: `lws` is libwebsockets' client API; its client-side frame
 * parser goes through every payload byte one call at a time, so it cost
 * about 12-15 us of client CPU per frame and the client, not bvhd, was the
 * limit past 1000 streams on 2 cores. `raw` (bench_stream_raw.c) speaks
 * the same WebSocket handshake and framing on plain sockets and epoll,
 * reading each socket in 64 KiB chunks and looking only at frame headers
 * and the first HEAD_BYTES of each message.
 * Exit status 1 on a setup error (bad options, refused connections, a
 * stream error); speed never decides it.
 */
#define _GNU_SOURCE /* memmem */
#include <libwebsockets.h>
#include <math.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "bench_stream_client.h"

/* shared with the workers */
atomic_int g_opened, g_failed, g_subscribed;
atomic_bool g_subscribe_now, g_stop;
static _Atomic double g_window_start = INFINITY, g_window_end = INFINITY;

double now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

static double process_cpu_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

/* utime + stime of a process, seconds (fields 14 and 15 of /proc/PID/stat). */
static double pid_cpu_s(int pid)
{
    char path[64], text[1024];
    snprintf(path, sizeof path, "/proc/%d/stat", pid);
    FILE *f = fopen(path, "r");
    if (f == NULL)
        return NAN;
    size_t n = fread(text, 1, sizeof text - 1, f);
    fclose(f);
    text[n] = '\0';
    char *p = strrchr(text, ')');
    unsigned long long utime = 0, stime = 0;
    if (p == NULL || sscanf(p + 2, "%*c %*d %*d %*d %*d %*d %*u %*u %*u %*u %*u %llu %llu",
                            &utime, &stime) != 2)
        return NAN;
    return (double)(utime + stime) / (double)sysconf(_SC_CLK_TCK);
}

static void sleep_until_ms(double when)
{
    double left;
    while ((left = when - now_ms()) > 0) {
        struct timespec ts = {(time_t)(left / 1e3), (long)(fmod(left, 1e3) * 1e6)};
        nanosleep(&ts, NULL);
    }
}

/* ---- one message -------------------------------------------------------- */

static double le_f64(const unsigned char *p)
{
    double value;
    memcpy(&value, p, sizeof value); /* x86-64 and every target bvhd runs on: little-endian */
    return value;
}

static void on_frame(conn *c, double t, double at)
{
    worker *w = c->owner;
    if (t < c->last_t - 1e-6)
        c->loops++;
    c->last_t = t;
    double due = c->origin_ms + (t + c->loops * w->opt->duration_s) * 1e3;
    if (!(due >= atomic_load_explicit(&g_window_start, memory_order_relaxed) &&
          due < atomic_load_explicit(&g_window_end, memory_order_relaxed)))
        return;
    double late = at - due;
    w->received++;
    if (late <= 1e3 / w->opt->fps)
        w->on_time++;
    long bucket = late <= 0 ? 0 : (long)(late * 10.0);
    w->late_histogram[bucket > LATE_BUCKETS ? LATE_BUCKETS : bucket]++;
}

void on_message(conn *c, bool binary, double at)
{
    worker *w = c->owner;
    if (binary) {
        if (c->subscribed && c->head_length >= 24)
            on_frame(c, le_f64(c->head + 16), at);
        return;
    }
    const char *text = (const char *)c->head;
    static const char frame[] = "{\"type\":\"frame\"", subscribed[] = "{\"type\":\"subscribed\"",
                      error[] = "{\"type\":\"error\"";
    if (c->head_length >= sizeof frame - 1 && memcmp(text, frame, sizeof frame - 1) == 0) {
        const char *tp = memmem(text, c->head_length, "\"t\":", 4);
        if (tp && c->subscribed)
            on_frame(c, strtod(tp + 4, NULL), at);
    } else if (memcmp(text, subscribed, sizeof subscribed - 1) == 0 && !c->subscribed) {
        c->origin_ms = at;
        c->subscribed = true;
        atomic_fetch_add(&g_subscribed, 1);
    } else if (memcmp(text, error, sizeof error - 1) == 0 && w->error[0] == '\0') {
        snprintf(w->error, sizeof w->error, "%.*s", (int)c->head_length, text);
    }
}

int subscribe_text(const worker *w, char *out, size_t capacity)
{
    return snprintf(out, capacity, "{\"type\":\"subscribe\",\"clip\":\"%s\",\"fps\":%g,"
                    "\"format\":\"%s\"}", w->opt->clip, w->opt->fps, w->binary ? "binary" : "json");
}

/* ---- libwebsockets ---------------------------------------------------------- */

static int on_event(struct lws *wsi, enum lws_callback_reasons reason, void *user, void *in,
                    size_t len)
{
    conn *c = user;
    switch (reason) {
    case LWS_CALLBACK_CLIENT_ESTABLISHED:
        c->open = true;
        atomic_fetch_add(&g_opened, 1);
        break;
    case LWS_CALLBACK_CLIENT_CONNECTION_ERROR:
        if (c && !c->failed) {
            c->failed = true;
            atomic_fetch_add(&g_failed, 1);
            if (c->owner->error[0] == '\0')
                snprintf(c->owner->error, sizeof c->owner->error, "connection failed: %s",
                         in ? (const char *)in : "?");
        }
        break;
    case LWS_CALLBACK_CLIENT_RECEIVE: {
        if (lws_is_first_fragment(wsi))
            c->head_length = 0;
        size_t take = len < HEAD_BYTES - c->head_length ? len : HEAD_BYTES - c->head_length;
        memcpy(c->head + c->head_length, in, take);
        c->head_length += take;
        if (lws_is_final_fragment(wsi))
            on_message(c, lws_frame_is_binary(wsi), now_ms());
        break;
    }
    case LWS_CALLBACK_CLIENT_WRITEABLE: {
        if (c->subscribe_sent)
            break;
        unsigned char buf[LWS_PRE + 256];
        int n = subscribe_text(c->owner, (char *)buf + LWS_PRE, 256);
        if (lws_write(wsi, buf + LWS_PRE, (size_t)n, LWS_WRITE_TEXT) < n)
            return -1;
        c->subscribe_sent = true;
        break;
    }
    case LWS_CALLBACK_CLIENT_CLOSED:
        if (c && c->open && !atomic_load(&g_stop) && c->owner->error[0] == '\0')
            snprintf(c->owner->error, sizeof c->owner->error, "closed by the server");
        if (c)
            c->open = false;
        break;
    default:
        break;
    }
    return 0;
}

static const struct lws_protocols protocols[] = {
    {"bvhd.v1", on_event, 0, 8192, 0, NULL, 0},
    {NULL, NULL, 0, 0, 0, NULL, 0},
};

/* Every 10 ms: open the next batch of connections, send the subscribes
 * once main says so. */
static void on_tick(lws_sorted_usec_list_t *sul)
{
    worker *w = lws_container_of(sul, worker, tick);
    int opened_or_failed = 0;
    for (int i = 0; i < w->connected_so_far; i++)
        opened_or_failed += w->conns[i].open || w->conns[i].failed;
    /* batches of 50 per worker, so the listen backlog is not what is measured */
    if (opened_or_failed == w->connected_so_far && w->connected_so_far < w->count) {
        int until = w->connected_so_far + 50 < w->count ? w->connected_so_far + 50 : w->count;
        for (int i = w->connected_so_far; i < until; i++) {
            struct lws_client_connect_info info;
            memset(&info, 0, sizeof info);
            info.context = w->context;
            info.address = w->opt->host;
            info.port = w->opt->port;
            info.path = "/stream";
            info.host = w->opt->host;
            info.origin = w->opt->host;
            info.protocol = "bvhd.v1";
            info.userdata = &w->conns[i];
            info.pwsi = &w->conns[i].wsi;
            w->conns[i].owner = w;
            if (lws_client_connect_via_info(&info) == NULL && !w->conns[i].failed) {
                w->conns[i].failed = true;
                atomic_fetch_add(&g_failed, 1);
            }
        }
        w->connected_so_far = until;
    }
    if (atomic_load(&g_subscribe_now))
        for (int i = 0; i < w->count; i++)
            if (w->conns[i].open && !w->conns[i].subscribe_sent)
                lws_callback_on_writable(w->conns[i].wsi);
    if (!atomic_load(&g_stop))
        lws_sul_schedule(w->context, 0, &w->tick, on_tick, 10 * LWS_US_PER_MS);
}

static void *work(void *arg)
{
    worker *w = arg;
    lws_sul_schedule(w->context, 0, &w->tick, on_tick, 1);
    while (!atomic_load(&g_stop))
        if (lws_service(w->context, 0) < 0)
            break;
    return NULL;
}

/* ---- one step: N streams in one format ------------------------------------ */

typedef struct {
    long long expected, received, on_time;
    double p99_late_ms, server_cpu_s, client_cpu_s, wall_s;
    char error[160];
} step_result;

static int run_step(const options *opt, bool binary, int count, step_result *r)
{
    memset(r, 0, sizeof *r);
    atomic_store(&g_opened, 0);
    atomic_store(&g_failed, 0);
    atomic_store(&g_subscribed, 0);
    atomic_store(&g_subscribe_now, false);
    atomic_store(&g_stop, false);
    atomic_store(&g_window_start, INFINITY);
    atomic_store(&g_window_end, INFINITY);
    int threads = opt->threads < count ? opt->threads : count;
    worker *workers = calloc((size_t)threads, sizeof *workers);
    conn *conns = calloc((size_t)count, sizeof *conns);
    if (workers == NULL || conns == NULL) {
        snprintf(r->error, sizeof r->error, "out of memory");
        free(workers);
        free(conns);
        return -1;
    }
    for (int t = 0, first = 0; t < threads; t++) {
        worker *w = &workers[t];
        w->opt = opt;
        w->binary = binary;
        w->conns = conns + first;
        w->count = count / threads + (t < count % threads);
        first += w->count;
        struct lws_context_creation_info info;
        memset(&info, 0, sizeof info);
        info.port = CONTEXT_PORT_NO_LISTEN;
        info.protocols = protocols;
        info.fd_limit_per_thread = (unsigned int)w->count + 64;
        if (!opt->raw)
            w->context = lws_create_context(&info);
        if ((!opt->raw && w->context == NULL) ||
            pthread_create(&w->thread, NULL, opt->raw ? raw_work : work, w)) {
            fprintf(stderr, "bench_stream_client: cannot start a client context\n");
            exit(1);
        }
    }
    double deadline = now_ms() + 20000 + count * 5.0;
    while (atomic_load(&g_opened) + atomic_load(&g_failed) < count && now_ms() < deadline)
        sleep_until_ms(now_ms() + 10);
    int status = 0;
    if (atomic_load(&g_opened) < count) {
        status = -1;
    } else {
        atomic_store(&g_subscribe_now, true);
        deadline = now_ms() + 10000;
        while (atomic_load(&g_subscribed) < count && now_ms() < deadline)
            sleep_until_ms(now_ms() + 2);
        if (atomic_load(&g_subscribed) < count)
            status = -1;
    }
    if (status == 0) {
        double last_origin = 0;
        for (int i = 0; i < count; i++)
            last_origin = conns[i].origin_ms > last_origin ? conns[i].origin_ms : last_origin;
        double start = last_origin + opt->warmup_s * 1e3, end = start + opt->window_s * 1e3;
        atomic_store(&g_window_end, end);
        atomic_store(&g_window_start, start);
        sleep_until_ms(start);
        double server_before = pid_cpu_s(opt->pid), client_before = process_cpu_s();
        double wall_before = now_ms();
        sleep_until_ms(end);
        r->server_cpu_s = pid_cpu_s(opt->pid) - server_before;
        r->client_cpu_s = process_cpu_s() - client_before;
        r->wall_s = (now_ms() - wall_before) / 1e3;
        sleep_until_ms(end + 500); /* grace for frames due at the end of the window */
    }
    atomic_store(&g_stop, true);
    unsigned long histogram[LATE_BUCKETS + 1] = {0};
    for (int t = 0; t < threads; t++) {
        worker *w = &workers[t];
        if (w->context)
            lws_cancel_service(w->context);
        pthread_join(w->thread, NULL);
        if (w->context)
            lws_context_destroy(w->context); /* closes its connections */
        r->received += w->received;
        r->on_time += w->on_time;
        for (int b = 0; b <= LATE_BUCKETS; b++)
            histogram[b] += w->late_histogram[b];
        if (w->error[0] && r->error[0] == '\0')
            snprintf(r->error, sizeof r->error, "%s", w->error);
    }
    if (status && r->error[0] == '\0')
        snprintf(r->error, sizeof r->error, "%d of %d opened, %d subscribed",
                 atomic_load(&g_opened), count, atomic_load(&g_subscribed));
    r->expected = llround(count * opt->fps * opt->window_s);
    long long seen = 0, rank = (long long)(r->received * 0.99);
    r->p99_late_ms = NAN;
    for (int b = 0; b <= LATE_BUCKETS && r->received; b++)
        if ((seen += (long long)histogram[b]) > rank) {
            r->p99_late_ms = b / 10.0;
            break;
        }
    free(workers);
    free(conns);
    usleep(300000); /* let the server close its side before the next step */
    return status;
}

/* ---- options and report --------------------------------------------------- */

static void usage(void)
{
    fprintf(stderr, "usage: bench_stream_client --port WS_PORT --pid PID --duration S [--clip ID] "
                    "[--fps F] [--window S] [--warmup S] [--levels N,N,...] "
                    "[--formats json,binary] [--threads T] [--engine raw|lws] [--host H]\n");
    exit(1);
}

static void parse_options(int argc, char **argv, options *o)
{
    *o = (options){.host = "127.0.0.1", .clip = "walk", .threads = 1, .raw = true, .fps = 60,
                   .window_s = 3, .warmup_s = 0.5, .formats = {true, true}};
    int defaults[] = {500, 1000, 2000, 3000};
    memcpy(o->levels, defaults, sizeof defaults);
    o->level_count = 4;
    for (int i = 1; i + 1 < argc; i += 2) {
        const char *name = argv[i], *value = argv[i + 1];
        if (strcmp(name, "--port") == 0) o->port = atoi(value);
        else if (strcmp(name, "--pid") == 0) o->pid = atoi(value);
        else if (strcmp(name, "--duration") == 0) o->duration_s = atof(value);
        else if (strcmp(name, "--clip") == 0) o->clip = value;
        else if (strcmp(name, "--host") == 0) o->host = value;
        else if (strcmp(name, "--fps") == 0) o->fps = atof(value);
        else if (strcmp(name, "--window") == 0) o->window_s = atof(value);
        else if (strcmp(name, "--warmup") == 0) o->warmup_s = atof(value);
        else if (strcmp(name, "--threads") == 0) o->threads = atoi(value);
        else if (strcmp(name, "--engine") == 0 && (strcmp(value, "raw") == 0 ||
                                                    strcmp(value, "lws") == 0))
            o->raw = strcmp(value, "raw") == 0;
        else if (strcmp(name, "--formats") == 0) {
            o->formats[0] = strstr(value, "json") != NULL;
            o->formats[1] = strstr(value, "binary") != NULL;
        } else if (strcmp(name, "--levels") == 0) {
            o->level_count = 0;
            for (const char *p = value; *p && o->level_count < MAX_LEVELS; p += strcspn(p, ","),
                            p += *p == ',')
                o->levels[o->level_count++] = atoi(p);
        } else
            usage();
    }
    if (argc % 2 == 0 || o->port <= 0 || o->pid <= 0 || !(o->duration_s > 0) || !(o->fps > 0) ||
        !(o->window_s > 0) || o->threads < 1 || o->level_count == 0)
        usage();
    for (int i = 0; i < o->level_count; i++)
        if (o->levels[i] <= 0)
            usage();
}

int main(int argc, char **argv)
{
    options opt;
    parse_options(argc, argv, &opt);
    lws_set_log_level(LLL_ERR, NULL);
    if (isnan(pid_cpu_s(opt.pid))) {
        fprintf(stderr, "bench_stream_client: no process %d\n", opt.pid);
        return 1;
    }
    long cores = sysconf(_SC_NPROCESSORS_ONLN);
    printf("bench_stream_client: %g fps streams of '%s', %g s measured per step after %g s of "
           "warm-up, %d client thread(s) (%s engine) on the same %ld cores as bvhd (pid %d)\n",
           opt.fps, opt.clip, opt.window_s, opt.warmup_s, opt.threads,
           opt.raw ? "raw epoll" : "libwebsockets", cores, opt.pid);
    printf("on time = arrival <= origin + t + 1 frame interval; client CPU%% is of one core "
           "(its ceiling is %d00 %%)\n", opt.threads);
    printf("%-7s%6s%10s%10s%10s%13s%10s%14s%13s\n", "format", "N", "expected", "received",
           "on-time%", "p99 late ms", "srv CPU%", "srv ms/1k fr", "client CPU%");
    int best[2] = {0, 0};
    double best_cpu[2] = {NAN, NAN};
    int status = 0;
    for (int f = 0; f < 2; f++) {
        if (!opt.formats[f])
            continue;
        for (int l = 0, again = 0; l < opt.level_count; l++) {
            step_result r;
            int rc = run_step(&opt, f == 1, opt.levels[l], &r);
            double share = r.expected ? (double)r.on_time / (double)r.expected : 0;
            double per_thousand = r.received ? r.server_cpu_s * 1e3 / (r.received / 1e3) : NAN;
            if (rc) {
                printf("%-7s%6d  failed: %s\n", f ? "binary" : "json", opt.levels[l], r.error);
                status = 1;
                break;
            }
            printf("%-7s%6d%10lld%10lld%10.2f%13.1f%10.0f%14.2f%13.0f%s%s%s%s%s\n",
                   f ? "binary" : "json", opt.levels[l], r.expected, r.received, share * 100,
                   r.p99_late_ms, r.server_cpu_s / r.wall_s * 100, per_thousand,
                   r.client_cpu_s / r.wall_s * 100,
                   r.server_cpu_s / r.wall_s >= 0.9 ? "  server-bound" : "",
                   r.client_cpu_s / r.wall_s >= 0.9 * opt.threads ? "  client-bound" : "",
                   again ? "  again" : "", r.error[0] ? "  (e.g. " : "",
                   r.error[0] ? r.error : "");
            fflush(stdout);
            if (isnan(best_cpu[f]) || share >= 0.99)
                best_cpu[f] = per_thousand;
            if (share < 0.99 && !again) {
                again = 1; /* the same N, once more */
                l--;
                continue;
            }
            again = 0;
            if (share < 0.99)
                break;
            best[f] = opt.levels[l];
        }
    }
    printf("SUMMARY stream json_streams=%d binary_streams=%d json_cpu_ms_per_1000=%.2f "
           "binary_cpu_ms_per_1000=%.2f\n", best[0], best[1], best_cpu[0], best_cpu[1]);
    return status;
}

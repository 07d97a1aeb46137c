/* stream.c - the WebSocket stream on libwebsockets: connections, timers,
 * output queues, the service thread.
 *
 * The only file that includes libwebsockets.h. The protocol itself (what
 * a message does, which frame is due, what it carries) is session.c; this
 * file gives each connection a session and carries its bytes: one waiting
 * frame (often a grid's, shared: grid.h), a ring of control messages
 * written before it, and its place in the schedule: one libwebsockets timer
 * serves every connection from a heap ordered by due time, and a frame due
 * in a batch is written at once when nothing waits before it (no round trip
 * through poll). Who may connect at all is admission.c's.
 *
 * Threads (config ws_threads): one libwebsockets context per service
 * thread, each with its own connections, schedule, timer and grid cache,
 * so a connection and everything it touches stays on one thread. Debian's
 * libwebsockets is built with LWS_MAX_SMP 1 (count_threads is clamped to
 * one) and its LWS_SERVER_OPTION_ALLOW_LISTEN_SHARE does not set
 * SO_REUSEPORT there, so the first context alone listens: its filter
 * admits each new socket and gives it to the least loaded thread; another
 * thread's gets a dup() of the socket (lws closes the original) through that
 * worker's queue and adopts it when woken by lws_cancel_service(). What the
 * threads share: admission (a mutex), the clients list (a mutex), the
 * counters (atomics), next_id (atomic), the store (its own lock).
 * stream_client_metrics() and stream_stop() run on other threads.
 */
#include "server/stream.h"

#include <fcntl.h>
#include <libwebsockets.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "server/admission.h"
#include "server/clients.h"
#include "server/grid.h"
#include "server/listen.h"
#include "server/outbox.h"
#include "server/schedule.h"
#include "server/session.h"
#include "server/vmc.h"

/* frames due this soon are sent in the batch being run (early, never late) */
static const double BATCH_EARLY_S = 0.002;
/* a batch longer than this wakes the service loop when it ends (on_tick);
 * a shorter one lets the next timer wait about this much late at most, less
 * than one frame interval at any fps a subscription may ask (240: 4.2 ms;
 * a live one takes its clip's fps, uncapped). At 0.5 ms, 1000 streams cost
 * 20-30 % more server CPU per frame (more, smaller batches); 2 and 4 ms
 * measured alike at 2000 streams, 4 ms a little steadier. */
static const double BATCH_WAKE_S = 0.004;

_Static_assert(LWS_PRE <= GRID_HEADROOM, "grid frames keep room for the WebSocket header");

static double clock_s(clockid_t id)
{
    struct timespec ts;
    clock_gettime(id, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}
#define monotonic_s() clock_s(CLOCK_MONOTONIC)
#define realtime_s() clock_s(CLOCK_REALTIME)

/* ======================================================================
 * connections
 * ====================================================================== */

enum { STREAM_MAX_THREADS = 64 };

/* A socket accepted by the first thread for another one. */
typedef struct {
    int fd;
    admission_ticket *ticket;
} handoff;

/* One service thread: its libwebsockets context and what its connections
 * share, touched by that thread only (but load and the queue). */
typedef struct worker {
    struct stream *owner;
    int index;
    struct lws_context *context;
    struct lws_vhost *vhost;
    pthread_t thread;
    bool running;
    grid_cache *grids;             /* this thread's connections' shared frames */
    schedule due;                  /* the connections' next frames */
    lws_sorted_usec_list_t tick;   /* fires when the first is due */
    bool in_batch;                 /* running due connections: frames go out at once */
    double batch_now;
    atomic_int load;               /* admitted sockets given to it, not yet destroyed */
    admission_ticket *adopting;    /* the ticket of the socket being adopted */
    pthread_mutex_t lock;          /* guards the queue (the first thread fills it) */
    handoff *queue;
    size_t queued, queue_capacity;
} worker;

typedef struct connection {
    struct lws *wsi;
    worker *owner;
    clients_entry counters;       /* id, frames sent and dropped (/metrics) */
    schedule_item due;            /* monotonic s (schedule.h) */
    session protocol;

    /* messages, each with LWS_PRE headroom (grid.h), each a reference */
    grid_frame *pending;          /* the one frame waiting to be written */
    outbox control;               /* control messages, written before the frame */
    grid_frame *after_frame;      /* sent once the waiting frame is written ("end") */
    bool not_reading;             /* the control ring overflowed: close */

    char *rx;                     /* a message arriving in fragments */
    size_t rx_length;
    double rate_window;
    int rate_count;
} connection;

struct stream {
    const config *cfg;
    store *clips;
    metrics *stats;
    atomic_bool stopping;
    int port;
    atomic_ulong next_id;
    clients clients;               /* read by /metrics */
    lws_retry_bo_t retry;
    admission *door;               /* per-address and handshake caps (admission.h) */
    int worker_count;
    worker *workers;               /* [0] listens */
};

/* ---- the session's io: what session.c asks of the connection ---------- */

/* Append a message to the control ring; a ring that is full means a client
 * that does not read its replies: the connection is closed (control
 * messages are never dropped while it stays open). */
static void push_control(connection *c, grid_frame *m)
{
    if (!outbox_push(&c->control, m))
        c->not_reading = true;
    lws_callback_on_writable(c->wsi);
}

/* What waited for the waiting frame goes into the ring now. */
static void release_after_frame(connection *c)
{
    if (c->after_frame) {
        push_control(c, c->after_frame);
        c->after_frame = NULL;
    }
}

static void io_send_control(void *cls, const char *text, size_t length, bool after_frame)
{
    connection *c = cls;
    if (after_frame && c->pending && c->after_frame == NULL)
        c->after_frame = outbox_text_new(text, length);
    else
        push_control(c, outbox_text_new(text, length));
}

static void drop_pending(connection *c)
{
    if (c->pending) {
        atomic_fetch_add_explicit(&c->counters.frames_dropped, 1, memory_order_relaxed);
        atomic_fetch_add_explicit(&c->owner->owner->stats->ws_frames_dropped, 1, memory_order_relaxed);
        grid_frame_release(c->pending);
        c->pending = NULL;
    }
}

static void io_ended(void *cls)
{
    connection *c = cls;
    drop_pending(c);
    release_after_frame(c);
}

static void count_sent(connection *c)
{
    atomic_fetch_add_explicit(&c->counters.frames_sent, 1, memory_order_relaxed);
    atomic_fetch_add_explicit(&c->owner->owner->stats->ws_frames_sent, 1, memory_order_relaxed);
}

static void io_send_frame(void *cls, grid_frame *frame)
{
    connection *c = cls;
    /* a newer frame replaces the waiting one, which counts as dropped; what
     * waited for it ("end") goes first */
    drop_pending(c);
    release_after_frame(c);
    if (c->owner->in_batch && c->control.count == 0 && !c->not_reading &&
        !lws_partial_buffered(c->wsi)) {
        /* nothing waits before it: write now (libwebsockets keeps what the
         * socket does not take, and then this branch waits for it) */
        count_sent(c); /* before the write: the client may read it before we return */
        int n = lws_write(c->wsi, frame->bytes, frame->length,
                          frame->binary ? LWS_WRITE_BINARY : LWS_WRITE_TEXT);
        if (n < (int)frame->length) {
            c->not_reading = true; /* closed in the next WRITEABLE */
            lws_callback_on_writable(c->wsi);
        }
        return;
    }
    grid_frame_retain(frame);
    c->pending = frame;
    lws_callback_on_writable(c->wsi);
}

/* ---- the schedule: one timer for the connection due first -------------- */

static void on_tick(lws_sorted_usec_list_t *timer);

/* Arm the thread's one timer for its connection due first. */
static void arm(worker *st)
{
    schedule_item *first = schedule_first(&st->due);
    if (first == NULL)
        return;
    double delay = first->due - monotonic_s();
    lws_sul_schedule(st->context, 0, &st->tick, on_tick,
                     delay > 0 ? (lws_usec_t)(delay * 1e6) : 0);
}

/* Run every connection due within BATCH_EARLY_S, then arm for the next.
 *
 * libwebsockets runs this timer from its list of due timers with the time it
 * read before calling it, and sets its next poll timeout from that same
 * time: a timer armed here after a batch of d seconds waits d longer than
 * asked. At 2000 streams a thread's batch took 8-30 ms, so it then slept as
 * long with every stream overdue, sent two frames per stream in the next,
 * longer, batch and settled at half its frame rate (each thread busy 48 %
 * of the time in turns of about 100 ms, a fifth of the frames skipped).
 * Waking the loop (lws_cancel_service) after a long batch makes it read the
 * clock again before it waits. */
static void on_tick(lws_sorted_usec_list_t *timer)
{
    worker *st = lws_container_of(timer, worker, tick);
    double now = monotonic_s(), realtime = realtime_s();
    st->in_batch = true;
    st->batch_now = now;
    /* each connection at most twice (a schedule catching up is due again at once) */
    schedule_item *first;
    for (size_t runs = 2 * st->due.count + 2; runs > 0 && (first = schedule_first(&st->due)) &&
                                              first->due <= now + BATCH_EARLY_S; runs--) {
        connection *c = lws_container_of(first, connection, due);
        /* it stays in the heap (a reschedule moves it once); unrescheduled, it goes */
        double was_due = first->due;
        session_on_timer(&c->protocol, now, realtime);
        if (first->index >= 0 && first->due == was_due)
            schedule_remove(&st->due, first);
    }
    st->in_batch = false;
    arm(st);
    if (monotonic_s() - now > BATCH_WAKE_S)
        lws_cancel_service(st->context);
}

static void io_schedule(void *cls, double delay_s)
{
    connection *c = cls;
    worker *st = c->owner;
    if (delay_s < 0) {
        schedule_remove(&st->due, &c->due);
        return;
    }
    double due = (st->in_batch ? st->batch_now : monotonic_s()) + delay_s;
    if (!schedule_put(&st->due, &c->due, due)) {
        c->not_reading = true; /* out of memory: close it */
        lws_callback_on_writable(c->wsi);
    } else if (!st->in_batch && schedule_first(&st->due) == &c->due) {
        arm(st);
    }
}

static void io_dropped(void *cls, long long count)
{
    connection *c = cls;
    atomic_fetch_add_explicit(&c->counters.frames_dropped, (unsigned long)count, memory_order_relaxed);
    atomic_fetch_add_explicit(&c->owner->owner->stats->ws_frames_dropped, (unsigned long)count,
                              memory_order_relaxed);
}

/* ======================================================================
 * the libwebsockets callback
 * ====================================================================== */

static int close_with(struct lws *wsi, enum lws_close_status status, const char *reason)
{
    lws_close_reason(wsi, status, (unsigned char *)reason, strlen(reason));
    return -1;
}

static int on_established(struct lws *wsi, worker *w, connection *c)
{
    stream *st = w->owner;
    memset(c, 0, sizeof *c);
    c->wsi = wsi;
    c->owner = w;
    c->counters.id = atomic_fetch_add(&st->next_id, 1) + 1;
    c->rate_window = monotonic_s();
    c->due = (schedule_item)SCHEDULE_ITEM_INIT;
    /* room for a second's worth of replies at the message rate limit:
     * only a client that sends and never reads fills it */
    bool ring = outbox_init(&c->control, st->cfg->ws_max_messages_per_s + 16);
    session_io io = {c, io_send_control, io_send_frame, io_schedule, io_dropped, io_ended};
    session_init(&c->protocol, st->clips, st->cfg->json_precision, &io);
    session_set_grid(&c->protocol, w->grids);
    session_vmc vmc = {&vmc_session_ops, st->cfg->vmc_targets, st->cfg->vmc_target_count};
    session_set_vmc(&c->protocol, &vmc);
    admission_established(st->door, lws_get_opaque_user_data(wsi));
    long clients = atomic_fetch_add(&st->stats->ws_clients, 1) + 1;
    clients_add(&st->clients, &c->counters);
    if (!ring)
        return close_with(wsi, LWS_CLOSE_STATUS_UNEXPECTED_CONDITION, "out of memory");
    if (clients > st->cfg->ws_max_clients)
        return close_with(wsi, LWS_CLOSE_STATUS_POLICY_VIOLATION, "too many clients");
    session_hello(&c->protocol);
    return 0;
}

static int on_receive(struct lws *wsi, stream *st, connection *c, const void *in, size_t len)
{
    if (c->rx_length + len > (size_t)st->cfg->ws_max_message_bytes)
        return close_with(wsi, LWS_CLOSE_STATUS_POLICY_VIOLATION, "message too large");
    char *grown = realloc(c->rx, c->rx_length + len + 1);
    if (grown == NULL)
        return close_with(wsi, LWS_CLOSE_STATUS_UNEXPECTED_CONDITION, "out of memory");
    c->rx = grown;
    memcpy(c->rx + c->rx_length, in, len);
    c->rx_length += len;
    if (!lws_is_final_fragment(wsi))
        return 0;
    double now = monotonic_s();
    if (now - c->rate_window >= 1.0) {
        c->rate_window = now;
        c->rate_count = 0;
    }
    if (++c->rate_count > st->cfg->ws_max_messages_per_s)
        return close_with(wsi, LWS_CLOSE_STATUS_POLICY_VIOLATION, "message rate limit");
    if (lws_frame_is_binary(wsi))
        session_on_binary(&c->protocol);
    else
        session_on_message(&c->protocol, c->rx, c->rx_length, now, realtime_s());
    c->rx_length = 0;
    if (c->not_reading)
        return close_with(wsi, LWS_CLOSE_STATUS_POLICY_VIOLATION, "not reading replies");
    return 0;
}

/* Write one message: control messages first, then the waiting frame, then
 * what waits for the frame. */
static int on_writeable(struct lws *wsi, connection *c)
{
    if (c->not_reading)
        return close_with(wsi, LWS_CLOSE_STATUS_POLICY_VIOLATION, "not reading replies");
    if (lws_partial_buffered(wsi)) { /* what libwebsockets holds goes first */
        lws_callback_on_writable(wsi);
        return 0;
    }
    grid_frame **slot = c->pending ? &c->pending : &c->after_frame;
    grid_frame *m = c->control.count ? outbox_front(&c->control) : *slot;
    if (m == NULL)
        return 0;
    if (m == c->pending && !c->control.count)
        count_sent(c); /* before the write: the client may read it before we return */
    if (lws_write(wsi, m->bytes, m->length, m->binary ? LWS_WRITE_BINARY : LWS_WRITE_TEXT) <
        (int)m->length)
        return -1;
    if (c->control.count) {
        outbox_pop(&c->control);
    } else {
        grid_frame_release(m);
        *slot = NULL;
    }
    if (c->control.count || c->pending || c->after_frame)
        lws_callback_on_writable(wsi);
    return 0;
}

static void on_closed(worker *w, connection *c)
{
    if (c->owner == NULL)
        return;
    stream *st = w->owner;
    clients_remove(&st->clients, &c->counters);
    atomic_fetch_sub(&st->stats->ws_clients, 1);
    session_fini(&c->protocol);
    schedule_remove(&w->due, &c->due);
    outbox_fini(&c->control);
    grid_frame_release(c->pending);
    grid_frame_release(c->after_frame);
    free(c->rx);
    c->owner = NULL;
}

/* ---- handing sockets to the other threads ------------------------------ */

/* The thread a new socket goes to: the least loaded (the first on ties). */
static worker *least_loaded(stream *st)
{
    worker *best = &st->workers[0];
    int best_load = atomic_load(&best->load);
    for (int k = 1; k < st->worker_count; k++) {
        int load = atomic_load(&st->workers[k].load);
        if (load < best_load) {
            best = &st->workers[k];
            best_load = load;
        }
    }
    return best;
}

/* On the first thread, for a socket just admitted (its ticket unclaimed):
 * give a copy of it and its ticket to another thread. Returns true when
 * given (the caller lets libwebsockets close the original), false to keep
 * it here (the ticket stays unclaimed). */
static bool hand_off(stream *st, int fd)
{
    worker *to = least_loaded(st);
    if (to->index == 0)
        return false;
    int copy = fcntl(fd, F_DUPFD_CLOEXEC, 0);
    if (copy < 0)
        return false;
    pthread_mutex_lock(&to->lock);
    bool queued = true;
    if (to->queued == to->queue_capacity) {
        size_t capacity = to->queue_capacity ? 2 * to->queue_capacity : 64;
        handoff *grown = realloc(to->queue, capacity * sizeof *grown);
        if (grown) {
            to->queue = grown;
            to->queue_capacity = capacity;
        } else {
            queued = false;
        }
    }
    if (queued) {
        to->queue[to->queued++] = (handoff){copy, admission_claim(st->door)};
        atomic_fetch_add(&to->load, 1);
    }
    pthread_mutex_unlock(&to->lock);
    if (!queued) {
        close(copy);
        return false;
    }
    lws_cancel_service(to->context);
    return true;
}

/* On a thread woken by lws_cancel_service(): adopt what was handed to it
 * (the whole queue at once; while stopping, close it instead). */
static void adopt_queued(worker *w)
{
    pthread_mutex_lock(&w->lock);
    handoff *taken = w->queue;
    size_t count = w->queued;
    w->queue = NULL;
    w->queued = w->queue_capacity = 0;
    pthread_mutex_unlock(&w->lock);
    for (size_t i = 0; i < count; i++) {
        if (atomic_load(&w->owner->stopping)) {
            close(taken[i].fd);
            admission_release(w->owner->door, taken[i].ticket);
            atomic_fetch_sub(&w->load, 1);
            continue;
        }
        /* LWS_CALLBACK_SERVER_NEW_CLIENT_INSTANTIATED takes the ticket */
        w->adopting = taken[i].ticket;
        lws_adopt_socket_vhost(w->vhost, taken[i].fd); /* closes the socket on failure */
        if (w->adopting) { /* never instantiated */
            admission_release(w->owner->door, w->adopting);
            w->adopting = NULL;
            atomic_fetch_sub(&w->load, 1);
        }
    }
    free(taken);
}

static int on_event(struct lws *wsi, enum lws_callback_reasons reason, void *user, void *in,
                    size_t len)
{
    connection *c = user;
    struct lws_context *context = lws_get_context(wsi);
    worker *w = context ? lws_context_user(context) : NULL;
    stream *st = w ? w->owner : NULL;
    switch (reason) {
    case LWS_CALLBACK_FILTER_NETWORK_CONNECTION: { /* accepted (the first thread): user is its
                                                    * peer and socket */
        const struct lws_filter_network_conn_args *peer = user;
        if (admission_admit(st->door, (const struct sockaddr *)&peer->cli_addr, peer->accept_fd))
            return 1;
        return hand_off(st, peer->accept_fd) ? 1 : 0; /* 1: lws closes the original */
    }
    case LWS_CALLBACK_SERVER_NEW_CLIENT_INSTANTIATED: { /* the wsi of the one just admitted */
        admission_ticket *ticket = NULL;
        if (w->adopting) { /* handed to this thread */
            ticket = w->adopting;
            w->adopting = NULL;
        } else if (w->index == 0 && (ticket = admission_claim(st->door)) != NULL) {
            /* accepted here (only the first thread listens and claims) */
            atomic_fetch_add(&w->load, 1);
        }
        lws_set_opaque_user_data(wsi, ticket);
        return 0;
    }
    case LWS_CALLBACK_WSI_DESTROY: /* every wsi; an admitted one has its ticket */
        if (st) {
            admission_ticket *ticket = lws_get_opaque_user_data(wsi);
            if (ticket) {
                admission_release(st->door, ticket);
                atomic_fetch_sub(&w->load, 1);
            }
        }
        return 0;
    case LWS_CALLBACK_EVENT_WAIT_CANCELLED:
        if (w)
            adopt_queued(w);
        return 0;
    case LWS_CALLBACK_FILTER_PROTOCOL_CONNECTION: {
        char uri[64];
        if (lws_hdr_copy(wsi, uri, sizeof uri, WSI_TOKEN_GET_URI) <= 0 || strcmp(uri, "/stream") != 0)
            return 1; /* only /stream upgrades */
        return 0;
    }
    case LWS_CALLBACK_ESTABLISHED:
        return on_established(wsi, w, c);
    case LWS_CALLBACK_RECEIVE:
        return on_receive(wsi, st, c, in, len);
    case LWS_CALLBACK_SERVER_WRITEABLE:
        return on_writeable(wsi, c);
    case LWS_CALLBACK_CLOSED:
        on_closed(w, c);
        return 0;
    default:
        return 0;
    }
}

static const struct lws_protocols protocols[] = {
    {"bvhd.v1", on_event, sizeof(connection), 4096, 0, NULL, 0},
    {NULL, NULL, 0, 0, 0, NULL, 0},
};

/* ======================================================================
 * thread and lifetime
 * ====================================================================== */

static void *service(void *arg)
{
    worker *w = arg;
    while (!atomic_load(&w->owner->stopping))
        if (lws_service(w->context, 0) < 0)
            break;
    return NULL;
}

/* libwebsockets' own messages, marked as such. */
static void log_library(int level, const char *line)
{
    (void)level;
    fprintf(stderr, "bvhd: libwebsockets: %s", line);
}

/* The service threads of cfg: ws_threads, 0 = one per online core. */
static int thread_count(const config *cfg)
{
    long n = cfg->ws_threads > 0 ? cfg->ws_threads : sysconf(_SC_NPROCESSORS_ONLN);
    return n < 1 ? 1 : n > STREAM_MAX_THREADS ? STREAM_MAX_THREADS : (int)n;
}

/* Stop and free every worker (those never started or never made included). */
static void workers_free(stream *st)
{
    if (st->workers == NULL)
        return;
    atomic_store(&st->stopping, true);
    for (int k = 0; k < st->worker_count; k++)
        if (st->workers[k].running)
            lws_cancel_service(st->workers[k].context);
    for (int k = 0; k < st->worker_count; k++)
        if (st->workers[k].running)
            pthread_join(st->workers[k].thread, NULL);
    for (int k = 0; k < st->worker_count; k++) {
        worker *w = &st->workers[k];
        if (w->context)
            lws_context_destroy(w->context); /* closes its connections (LWS_CALLBACK_CLOSED) */
        for (size_t i = 0; i < w->queued; i++) { /* handed over, never adopted */
            close(w->queue[i].fd);
            admission_release(st->door, w->queue[i].ticket);
        }
        free(w->queue);
        grid_cache_free(w->grids);
        schedule_fini(&w->due);
        pthread_mutex_destroy(&w->lock);
    }
    free(st->workers);
    st->workers = NULL;
}

int stream_start(const config *cfg, store *clips, metrics *stats, stream **stream_out,
                 bvhd_error *err)
{
    *stream_out = NULL;
    stream *st = calloc(1, sizeof *st);
    int count = thread_count(cfg);
    worker *workers = calloc((size_t)count, sizeof *workers);
    int rc = 0, probe = -1;
    if (st == NULL || workers == NULL) {
        free(st);
        free(workers);
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    }
    *st = (stream){.cfg = cfg, .clips = clips, .stats = stats, .worker_count = count,
                   .workers = workers};
    clients_init(&st->clients);
    /* the frame cache's bound is the whole stream's: each thread has its share */
    size_t cache_bytes = ((size_t)cfg->stream_cache_mb << 20) / (size_t)count;
    for (int k = 0; k < count; k++) {
        workers[k].owner = st;
        workers[k].index = k;
        pthread_mutex_init(&workers[k].lock, NULL);
    }
    for (int k = 0; k < count; k++) {
        worker *w = &workers[k];
        if ((w->grids = grid_cache_new(cache_bytes, cfg->json_precision)) == NULL) {
            rc = bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
            goto fail;
        }
    }
    lws_set_log_level(LLL_ERR, log_library);
    /* libwebsockets would only log a busy port: find out first, and say so */
    if ((probe = listen_socket(cfg->bind, cfg->ws_port, NULL, err)) < 0) {
        rc = probe;
        goto fail;
    }
    close(probe);
    if ((st->door = admission_new(cfg)) == NULL) {
        rc = bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
        goto fail;
    }
    const admission_sizes *sizes = admission_sizes_get(st->door);
    admission_raise_fd_limit(sizes);
    st->retry.secs_since_valid_ping = (uint16_t)sizes->ping_s;
    st->retry.secs_since_valid_hangup = (uint16_t)sizes->hangup_s;
    struct lws_context_creation_info info;
    memset(&info, 0, sizeof info);
    info.port = cfg->ws_port;
    /* an IPv4 bind address is only honoured with IPv6 off */
    const char *bind_address = strcmp(cfg->bind, "localhost") == 0 ? "127.0.0.1" : cfg->bind;
    info.iface = bind_address;
    info.protocols = protocols;
    info.options = LWS_SERVER_OPTION_VALIDATE_UTF8;
    if (strchr(bind_address, ':') == NULL)
        info.options |= LWS_SERVER_OPTION_DISABLE_IPV6;
    info.retry_and_idle_policy = &st->retry;
    info.ka_time = 0;
    /* a header buffer for every connection admitted to its handshake (admission.c refuses
     * past that, so none waits for one), held at most ws_handshake_timeout_s; each thread
     * may be given all of them */
    info.max_http_header_pool2 = (unsigned int)sizes->handshakes;
    info.max_http_header_data = (unsigned short)cfg->ws_max_header_bytes;
    info.timeout_secs = info.timeout_secs_ah_idle = (unsigned int)cfg->ws_handshake_timeout_s;
    info.fd_limit_per_thread = (unsigned int)sizes->fd_limit;
    for (int k = 0; k < count; k++) {
        worker *w = &workers[k];
        info.user = w;
        if (k > 0) { /* a server that only adopts what the first thread accepted */
            info.port = CONTEXT_PORT_NO_LISTEN_SERVER;
            info.iface = NULL;
        }
        if ((w->context = lws_create_context(&info)) == NULL) {
            rc = k ? bvhd_error_set(err, BVHD_E_INTERNAL, 0, 0,
                                    "cannot start WebSocket service thread %d", k + 1)
                   : bvhd_error_set(err, BVHD_E_IO, 0, 0,
                                    "cannot listen for WebSocket on %s port %d", cfg->bind,
                                    cfg->ws_port);
            goto fail;
        }
        w->vhost = lws_get_vhost_by_name(w->context, "default");
        if (k > 0 && w->vhost == NULL) {
            rc = bvhd_error_set(err, BVHD_E_INTERNAL, 0, 0,
                                "cannot start WebSocket service thread %d", k + 1);
            goto fail;
        }
    }
    st->port = workers[0].vhost ? lws_get_vhost_listen_port(workers[0].vhost) : cfg->ws_port;
    for (int k = 0; k < count; k++) {
        if (pthread_create(&workers[k].thread, NULL, service, &workers[k])) {
            rc = bvhd_error_set(err, BVHD_E_INTERNAL, 0, 0, "cannot start the stream thread");
            goto fail;
        }
        workers[k].running = true;
    }
    *stream_out = st;
    return 0;
fail:
    workers_free(st);
    admission_free(st->door);
    clients_fini(&st->clients);
    free(st);
    return rc;
}

int stream_port(const stream *s)
{
    return s->port;
}

void stream_stop(stream *st)
{
    if (st == NULL)
        return;
    workers_free(st); /* every thread joined, every connection closed */
    admission_free(st->door);
    clients_fini(&st->clients);
    free(st);
}

char *stream_client_metrics(void *arg)
{
    return clients_render(&((stream *)arg)->clients);
}

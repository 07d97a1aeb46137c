/* stream.c - the WebSocket stream on libwebsockets: connections, timers,
 * output queues, the service thread.
 *
 * The only file that includes libwebsockets.h. The protocol itself (what
 * a message does, which frame is due, what it carries) is session.c; this
 * file gives each connection a session and carries its bytes: one waiting
 * frame (often a grid's, shared: grid.h), a ring of control messages
 * written before it, and its place in the schedule: one timer per thread
 * serves every connection from a heap ordered by due time, and a frame due
 * in a batch is written at once when nothing waits before it (no round trip
 * through poll). Who may connect at all is admission.c's. A thread with a
 * send ring (sendring.h, config ws_io_uring) writes a batch's frames in
 * one system call: each frame whole, its WebSocket header put in the
 * frame's headroom (wire_ws_header); what a full socket does not take goes
 * to libwebsockets' own output buffer, which it writes before anything
 * else on that connection.
 *
 * Threads (config ws_threads): one libwebsockets context per service
 * thread, each with its own connections, schedule, timer and grid cache,
 * so a connection and everything it touches stays on one thread. Debian's
 * libwebsockets is built with LWS_MAX_SMP 1 (count_threads is clamped to
 * one), so no context listens: the stream port is bvhd's own socket, the
 * first thread accepts on it, asks admission.c and gives each socket to the
 * least loaded thread, which adopts it (lws_adopt_socket_vhost) from its
 * queue when woken (wake()). Each thread sleeps in epoll_wait and runs its
 * own batch timer, and lets libwebsockets poll its sockets only when one
 * has an event (service()). What the
 * threads share: admission (a mutex), the clients list (a mutex), the
 * counters (atomics), next_id (atomic), the store (its own lock).
 * stream_client_metrics() and stream_stop() run on other threads.
 */
/* epoll_pwait2 (a wait to the nanosecond) is a GNU extension of glibc 2.35 */
#define _GNU_SOURCE
#include "server/stream.h"

#include <errno.h>
#include <fcntl.h>
#include <libwebsockets.h>
#include <math.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/epoll.h>
#include <sys/socket.h>
#include <sys/eventfd.h>
#include <time.h>
#include <unistd.h>

#include "api/wire.h"
#include "server/admission.h"
#include "server/clients.h"
#include "server/grid.h"
#include "server/listen.h"
#include "server/outbox.h"
#include "server/schedule.h"
#include "server/sendring.h"
#include "server/session.h"
#include "server/vmc.h"

/* frames due this soon are sent in the batch being run (early, never late) */
static const double BATCH_EARLY_S = 0.002;
/* libwebsockets is served at least this often with no socket ready: its own
 * timers (handshake, ping and close timeouts, all whole seconds) run at most
 * this late; a thread with no connection wakes only every IDLE */
static const double HOUSEKEEPING_S = 0.1, HOUSEKEEPING_IDLE_S = 5.0;
/* connections the first thread accepts before it turns to its own again */
enum { ACCEPTS_PER_WAKE = 64 };

_Static_assert(LWS_PRE <= GRID_HEADROOM, "grid frames keep room for the WebSocket header");
/* a server frame's header is at most 10 bytes (wire_ws_header) */
_Static_assert(GRID_HEADROOM >= 10, "grid frames keep room for a header of wire_ws_header");
/* sends a thread's ring holds between two system calls */
enum { RING_ENTRIES = 64 };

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
    schedule_item **batch;         /* the connections of the batch being run */
    size_t batch_capacity;
    int epoll_fd;                  /* the loop sleeps on it: its sockets, wake_fd, [0] listen */
    int wake_fd;                   /* eventfd: another thread has handed it sockets, or stop */
    bool busy;                     /* libwebsockets has work that no socket event announces */
    bool in_batch;                 /* running due connections: frames go out at once */
    double batch_now;
    atomic_int load;               /* admitted sockets given to it, not yet destroyed */
    admission_ticket *adopting;    /* the ticket of the socket being adopted */
    pthread_mutex_t lock;          /* guards the queue (the first thread fills it) */
    handoff *queue;
    size_t queued, queue_capacity;
    bool listen_paused;            /* [0]: accept failed (out of descriptors): retry later */
    sendring *ring;                /* a batch's frames in one system call; NULL: one by one */
    double listen_retry, accept_warned;
} worker;

/* What a frame touches first (the session's hot part opens it, session.h),
 * so a batch reads a few adjacent cache lines per connection. */
typedef struct connection {
    struct lws *wsi;
    worker *owner;
    clients_entry counters;       /* id, frames sent and dropped (/metrics) */
    schedule_item due;            /* monotonic s (schedule.h) */

    /* messages, each with LWS_PRE headroom (grid.h), each a reference */
    grid_frame *pending;          /* the one frame waiting to be written */
    outbox control;               /* control messages, written before the frame */
    grid_frame *after_frame;      /* sent once the waiting frame is written ("end") */
    bool not_reading;             /* the control ring overflowed: close */
    grid_frame *in_ring;          /* its frame in its thread's send ring (retained), or NULL */

    char *rx;                     /* a message arriving in fragments */
    size_t rx_length;
    double rate_window;
    int rate_count;
    session protocol;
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
    int listen_fd;                 /* the stream port; the first thread accepts on it */
    admission *door;               /* per-address and handshake caps (admission.h) */
    int worker_count;
    worker *workers;               /* [0] listens */
};

/* ---- the session's io: what session.c asks of the connection ---------- */

/* Ask for a WRITEABLE callback. The service loop serves libwebsockets next
 * without sleeping: a writable socket raises no event on the epoll set, only
 * one that was full and drains does (service()). */
static void want_writable(connection *c)
{
    c->owner->busy = true;
    lws_callback_on_writable(c->wsi);
}

/* Append a message to the control ring; a ring that is full means a client
 * that does not read its replies: the connection is closed (control
 * messages are never dropped while it stays open). */
static void push_control(connection *c, grid_frame *m)
{
    if (!outbox_push(&c->control, m))
        c->not_reading = true;
    want_writable(c);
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

/* The result of a frame's send from the ring (sendring_done): what the
 * socket did not take (all of it at -EAGAIN) goes to libwebsockets' output
 * buffer as it is, already framed, which it writes before anything else;
 * a socket that failed is closed in its next WRITEABLE. */
static void ring_done(void *tag, long result, void *context)
{
    (void)context;
    connection *c = tag;
    grid_frame *frame = c->in_ring;
    c->in_ring = NULL;
    size_t header = wire_ws_header(frame->length, frame->binary, NULL, 0);
    size_t length = header + frame->length;
    if (result == (long)length) {
        grid_frame_release(frame);
        return;
    }
    /* -EINVAL, -EOPNOTSUPP: a send the kernel's ring cannot do (sendring_new
     * checks for IORING_OP_SEND): nothing was sent, libwebsockets sends it */
    if (result >= 0 || result == -EAGAIN || result == -EINVAL || result == -EOPNOTSUPP) {
        size_t taken = result > 0 ? (size_t)result : 0, rest = length - taken;
        atomic_fetch_add_explicit(&c->owner->owner->stats->ws_short_sends, 1, memory_order_relaxed);
        /* LWS_WRITE_RAW: no framing, and nothing written before the bytes */
        if (lws_write(c->wsi, frame->bytes - header + taken, rest, LWS_WRITE_RAW) < (int)rest) {
            c->not_reading = true;
            want_writable(c);
        }
    } else {
        c->not_reading = true;
        want_writable(c);
    }
    grid_frame_release(frame);
}

/* Send every frame in w's ring and settle each one's connection. */
static void ring_flush(worker *w)
{
    if (w->ring)
        sendring_flush(w->ring, ring_done, NULL);
}

/* Put a frame in w's ring (the ring is sent when full, and at the end of
 * the batch): its header goes in its headroom, the same bytes for every
 * connection that sends it. false when it could not be queued. */
static bool ring_queue(connection *c, grid_frame *frame)
{
    worker *w = c->owner;
    if (sendring_queued(w->ring) == RING_ENTRIES)
        ring_flush(w);
    size_t header = wire_ws_header(frame->length, frame->binary, NULL, 0);
    wire_ws_header(frame->length, frame->binary, frame->bytes - header, header);
    if (!sendring_add(w->ring, lws_get_socket_fd(c->wsi), frame->bytes - header,
                      header + frame->length, c))
        return false;
    grid_frame_retain(frame);
    c->in_ring = frame;
    return true;
}

static void io_send_frame(void *cls, grid_frame *frame)
{
    connection *c = cls;
    /* a newer frame replaces the waiting one, which counts as dropped; what
     * waited for it ("end") goes first */
    drop_pending(c);
    release_after_frame(c);
    if (c->owner->in_batch && c->control.count == 0 && !c->not_reading && !c->in_ring &&
        !lws_partial_buffered(c->wsi)) {
        /* nothing waits before it: write now (libwebsockets keeps what the
         * socket does not take, and then this branch waits for it) */
        count_sent(c); /* before the write: the client may read it before we return */
        if (c->owner->ring && ring_queue(c, frame))
            return;
        int n = lws_write(c->wsi, frame->bytes, frame->length,
                          frame->binary ? LWS_WRITE_BINARY : LWS_WRITE_TEXT);
        if (n < (int)frame->length) {
            c->not_reading = true; /* closed in the next WRITEABLE */
            want_writable(c);
        }
        return;
    }
    grid_frame_retain(frame);
    c->pending = frame;
    want_writable(c);
}

/* ---- the schedule: one timer for the connection due first -------------- */

/* Ask for what a frame reads of connection c: its hot part (the order of
 * connection and session: everything before the session's clip id), and
 * the lines of its struct lws that lws_partial_buffered and lws_write read,
 * which libwebsockets keeps opaque: in 4.1.6 (perf annotate) +0x0, +0xc8,
 * +0x278, +0x2d0, +0x30c, +0x337 (another version only loses the gain).
 * Thousands of connections do not stay in cache from one frame to the
 * next, and each of these lines was a miss. */
enum { BATCH_AHEAD = 4 };

static void prefetch_connection(const connection *c)
{
    const char *p = (const char *)c;
    const char *end = (const char *)&c->protocol + offsetof(session, clip_id);
    for (; p < end; p += 64)
        __builtin_prefetch(p);
}

static void prefetch_wsi(const struct lws *wsi)
{
    static const unsigned short lines[] = {0x0, 0xc8, 0x278, 0x2d0, 0x30c, 0x337};
    for (size_t k = 0; k < sizeof lines / sizeof lines[0]; k++)
        __builtin_prefetch((const char *)wsi + lines[k]);
}

/* Run every connection due within BATCH_EARLY_S (service() runs it when the
 * schedule's first is due).
 * They are taken out of the schedule at once (schedule_take), so that the
 * ones after the one being run can be fetched ahead of it; each puts
 * itself back (io_schedule) for its next frame. One due again at once (a
 * schedule catching up) runs in the next batch, on the service loop's next
 * turn, which does not sleep. */
static void run_batch(worker *st, double now)
{
    double realtime = realtime_s();
    if (st->batch_capacity < st->due.count) {
        size_t capacity = st->due.count + st->due.count / 2 + 16;
        schedule_item **grown = realloc(st->batch, capacity * sizeof *grown);
        if (grown) { /* else a smaller batch: the rest are due at once */
            st->batch = grown;
            st->batch_capacity = capacity;
        }
    }
    schedule_item *one, **items = st->batch_capacity ? st->batch : &one;
    size_t n = schedule_take(&st->due, now + BATCH_EARLY_S, items,
                             st->batch_capacity ? st->batch_capacity : 1);
    st->in_batch = true;
    st->batch_now = now;
    for (size_t i = 0; i < n && i < BATCH_AHEAD; i++)
        prefetch_connection(lws_container_of(items[i], connection, due));
    /* nothing a connection does here closes another (a failed write is
     * closed in its next WRITEABLE), so the taken ones all stay valid */
    for (size_t i = 0; i < n; i++) {
        if (i + BATCH_AHEAD < n)
            prefetch_connection(lws_container_of(items[i + BATCH_AHEAD], connection, due));
        if (i + 1 < n) /* its connection was asked for BATCH_AHEAD ago */
            prefetch_wsi(lws_container_of(items[i + 1], connection, due)->wsi);
        connection *c = lws_container_of(items[i], connection, due);
        session_on_timer(&c->protocol, now, realtime);
    }
    ring_flush(st);
    st->in_batch = false;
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
        want_writable(c);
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

/* ---- the service loop's wake-ups and the sockets it watches ------------ */

/* Wake w's service loop from another thread (its eventfd). */
static void wake(worker *w)
{
    uint64_t one = 1;
    if (write(w->wake_fd, &one, sizeof one) < 0) {
        /* EAGAIN: the counter is already nonzero, so the loop wakes anyway */
    }
}

/* Adopt a socket admitted for this thread (its ticket claimed) into its
 * libwebsockets context, and watch it: edge-triggered, since every wake-up
 * lets libwebsockets poll all its sockets, and an edge is all the loop needs
 * to know that input arrived or that a full socket drained. */
static void adopt(worker *w, int fd, admission_ticket *ticket)
{
    /* LWS_CALLBACK_SERVER_NEW_CLIENT_INSTANTIATED takes the ticket */
    w->adopting = ticket;
    struct lws *wsi = lws_adopt_socket_vhost(w->vhost, fd); /* closes the socket on failure */
    if (w->adopting) { /* never instantiated */
        admission_release(w->owner->door, w->adopting);
        w->adopting = NULL;
        atomic_fetch_sub(&w->load, 1);
    }
    if (wsi) {
        struct epoll_event ev = {.events = EPOLLIN | EPOLLOUT | EPOLLRDHUP | EPOLLET,
                                 .data.fd = fd};
        /* a socket leaves the set when it is closed; one that cannot join it
         * (fs.epoll.max_user_watches) would be served only by housekeeping:
         * close it */
        if (epoll_ctl(w->epoll_fd, EPOLL_CTL_ADD, fd, &ev) < 0)
            lws_set_timeout(wsi, PENDING_TIMEOUT_CLOSE_SEND, LWS_TO_KILL_ASYNC);
    }
    w->busy = true; /* its handshake may wait in libwebsockets already */
}

/* Woken by wake(): adopt what was handed to this thread (the whole queue at
 * once; while stopping, close it instead). */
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
        adopt(w, taken[i].fd, taken[i].ticket);
    }
    free(taken);
}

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

/* Give a socket just admitted, and its ticket, to thread `to` (another
 * than the caller's). False when out of memory (the caller closes it). */
static bool hand_off(worker *to, int fd, admission_ticket *ticket)
{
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
        to->queue[to->queued++] = (handoff){fd, ticket};
        atomic_fetch_add(&to->load, 1);
    }
    pthread_mutex_unlock(&to->lock);
    if (queued)
        wake(to);
    return queued;
}

static bool accept_error_is_transient(int error)
{
    /* accept(2): errors of the connection taken, or already pending on it */
    switch (error) {
    case EINTR: case ECONNABORTED: case EPROTO: case ENETDOWN: case ENOPROTOOPT:
    case EHOSTDOWN: case ENONET: case EHOSTUNREACH: case EOPNOTSUPP: case ENETUNREACH:
    case EPERM:
        return true;
    default:
        return false;
    }
}

/* On the first thread, the listening socket readable: accept what waits,
 * ask admission.c about each (a refused one has had its 503) and give it to
 * the least loaded thread. Out of descriptors, stop watching the socket for
 * a moment (it would stay readable and spin the loop). */
static void accept_ready(worker *w)
{
    stream *st = w->owner;
    /* the socket is watched level-triggered: what is left waits for the next
     * wake, after this thread's own batch and connections */
    for (int accepted = 0; accepted < ACCEPTS_PER_WAKE; accepted++) {
        struct sockaddr_storage peer;
        socklen_t peer_length = sizeof peer;
        int fd = accept4(st->listen_fd, (struct sockaddr *)&peer, &peer_length,
                         SOCK_NONBLOCK | SOCK_CLOEXEC);
        if (fd < 0) {
            int error = errno;
            if (accept_error_is_transient(error))
                continue;
            if (error != EAGAIN && error != EWOULDBLOCK) { /* EMFILE, ENFILE, ENOBUFS, ENOMEM */
                struct epoll_event ev = {.events = 0, .data.fd = st->listen_fd};
                epoll_ctl(w->epoll_fd, EPOLL_CTL_MOD, st->listen_fd, &ev);
                w->listen_paused = true;
                double now = monotonic_s();
                w->listen_retry = now + HOUSEKEEPING_S;
                if (now >= w->accept_warned + 10.0) {
                    w->accept_warned = now;
                    fprintf(stderr, "bvhd: stream: cannot accept a connection: %s; retrying "
                                    "every %.1f s\n", strerror(error), HOUSEKEEPING_S);
                }
            }
            return;
        }
        int one = 1; /* as libwebsockets sets its own accepted sockets */
        setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
        if (admission_admit(st->door, (const struct sockaddr *)&peer, fd)) {
            close(fd);
            continue;
        }
        admission_ticket *ticket = admission_claim(st->door);
        worker *to = least_loaded(st);
        if (to == w) {
            atomic_fetch_add(&w->load, 1);
            adopt(w, fd, ticket);
        } else if (!hand_off(to, fd, ticket)) {
            close(fd);
            admission_release(st->door, ticket);
        }
    }
}

/* Watch the listening socket again after a pause. */
static void resume_listen(worker *w)
{
    struct epoll_event ev = {.events = EPOLLIN, .data.fd = w->owner->listen_fd};
    epoll_ctl(w->epoll_fd, EPOLL_CTL_MOD, w->owner->listen_fd, &ev);
    w->listen_paused = false;
}

static int on_event(struct lws *wsi, enum lws_callback_reasons reason, void *user, void *in,
                    size_t len)
{
    connection *c = user;
    struct lws_context *context = lws_get_context(wsi);
    worker *w = context ? lws_context_user(context) : NULL;
    stream *st = w ? w->owner : NULL;
    if (w && reason != LWS_CALLBACK_GET_THREAD_ID)
        w->busy = true; /* what it does may want a WRITEABLE, which no socket event announces */
    switch (reason) {
    case LWS_CALLBACK_SERVER_NEW_CLIENT_INSTANTIATED: /* the wsi of a socket being adopted */
        lws_set_opaque_user_data(wsi, w->adopting);
        w->adopting = NULL;
        return 0;
    case LWS_CALLBACK_WSI_DESTROY: /* every wsi; an admitted one has its ticket */
        if (st) {
            admission_ticket *ticket = lws_get_opaque_user_data(wsi);
            if (ticket) {
                admission_release(st->door, ticket);
                atomic_fetch_sub(&w->load, 1);
            }
        }
        return 0;
    case LWS_CALLBACK_HTTP: /* a request that is no upgrade: closed, no answer */
        return 1;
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

/* epoll_pwait2 (a wait to the nanosecond) where the kernel (5.11) and a
 * container's seccomp profile allow it; else epoll_wait, the wait rounded
 * up to the millisecond (a batch then runs up to 1 ms late). */
static atomic_bool no_pwait2;

static int wait_events(int epoll_fd, struct epoll_event *ready, int max, double wait_s)
{
    if (!atomic_load_explicit(&no_pwait2, memory_order_relaxed)) {
        struct timespec timeout = {(time_t)wait_s,
                                   (long)((wait_s - (double)(time_t)wait_s) * 1e9)};
        int n = epoll_pwait2(epoll_fd, ready, max, &timeout, NULL);
        if (n >= 0 || (errno != ENOSYS && errno != EPERM))
            return n;
        atomic_store_explicit(&no_pwait2, true, memory_order_relaxed);
    }
    double ms = ceil(wait_s * 1000.0);
    return epoll_wait(epoll_fd, ready, max, ms < 60000 ? (int)ms : 60000);
}

/* The service thread. It sleeps in epoll_wait, whose cost does not grow with
 * the sockets watched, until the batch is due, a socket has an event, another
 * thread wakes it or HOUSEKEEPING_S has passed; runs the batch itself; and
 * lets libwebsockets serve its sockets (lws_service with a negative timeout:
 * one poll() that does not wait, then what it found) only when there is
 * something for it: a socket event, a WRITEABLE asked for (busy), buffered
 * input, or its own timers' housekeeping. Left to itself, libwebsockets
 * sleeps in a poll() over every socket it has: at 3000 streams that was 19 %
 * of the daemon's CPU, about 240 calls a second over 1500 sockets each (the
 * timer, and a second wake after each long batch, since it computes its next
 * timeout from the time before its timers ran), each sleeping call joining
 * and leaving the wait queue of every socket. */
static void *service(void *arg)
{
    worker *w = arg;
    stream *st = w->owner;
    struct epoll_event ready[64];
    double housekeeping = 0; /* when libwebsockets is served next with no socket event */
    while (!atomic_load(&st->stopping)) {
        double now = monotonic_s();
        schedule_item *first = schedule_first(&w->due);
        if (first && first->due <= now) {
            run_batch(w, now);
            now = monotonic_s();
            first = schedule_first(&w->due);
        }
        if (w->listen_paused && now >= w->listen_retry)
            resume_listen(w);
        bool serve = w->busy || lws_service_adjust_timeout(w->context, 1, 0) == 0;
        double until = housekeeping;
        if (first && first->due < until)
            until = first->due;
        if (w->listen_paused && w->listen_retry < until)
            until = w->listen_retry;
        double wait = serve || until <= now ? 0 : until - now;
        int n = wait_events(w->epoll_fd, ready, (int)(sizeof ready / sizeof ready[0]), wait);
        bool socket_event = false;
        for (int i = 0; i < n; i++) {
            if (ready[i].data.fd == w->wake_fd) {
                uint64_t count;
                if (read(w->wake_fd, &count, sizeof count) > 0)
                    adopt_queued(w);
            } else if (ready[i].data.fd == st->listen_fd && w->index == 0) {
                accept_ready(w);
            } else {
                serve = socket_event = true;
            }
        }
        if (serve || w->busy || monotonic_s() >= housekeeping) {
            w->busy = false;
            if (lws_service(w->context, -1) < 0) {
                fprintf(stderr, "bvhd: stream thread %d: libwebsockets' service failed; the "
                                "thread stops\n", w->index + 1);
                break;
            }
            /* what it read may have made it want to write without a callback
             * to bvhd (a pong, buffered output): one more pass, at once */
            if (socket_event)
                w->busy = true;
            housekeeping = monotonic_s() +
                           (atomic_load(&w->load) ? HOUSEKEEPING_S : HOUSEKEEPING_IDLE_S);
        }
    }
    return NULL;
}

/* libwebsockets' own messages, marked as such. */
static void log_library(int level, const char *line)
{
    (void)level;
    fprintf(stderr, "bvhd: libwebsockets: %s", line);
}

/* Give w a send ring where the kernel allows io_uring; where it does not,
 * say so once (`say`) and leave w sending frame by frame. false only when
 * out of memory. */
static bool start_ring(worker *w, bool say)
{
    bvhd_error err = {0};
    int rc = sendring_new(RING_ENTRIES, &w->ring, &err);
    if (rc == BVHD_E_NOMEM)
        return false;
    if (rc != 0) {
        if (say)
            fprintf(stderr, "bvhd: streams: %s; each frame is sent by itself (ws_io_uring)\n",
                    err.message);
        return true;
    }
    atomic_fetch_add(&w->owner->stats->ws_ring_threads, 1);
    return true;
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
            wake(&st->workers[k]);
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
        free(w->batch);
        if (w->epoll_fd >= 0)
            close(w->epoll_fd);
        if (w->wake_fd >= 0)
            close(w->wake_fd);
        if (w->ring) { /* empty: every batch sends its ring before it ends */
            sendring_free(w->ring);
            atomic_fetch_sub(&st->stats->ws_ring_threads, 1);
        }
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
    int rc = 0;
    if (st == NULL || workers == NULL) {
        free(st);
        free(workers);
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    }
    *st = (stream){.cfg = cfg, .clips = clips, .stats = stats, .listen_fd = -1,
                   .worker_count = count, .workers = workers};
    clients_init(&st->clients);
    /* the frame cache's bound is the whole stream's: each thread has its share */
    size_t cache_bytes = ((size_t)cfg->stream_cache_mb << 20) / (size_t)count;
    for (int k = 0; k < count; k++) {
        workers[k].owner = st;
        workers[k].index = k;
        workers[k].epoll_fd = workers[k].wake_fd = -1;
        pthread_mutex_init(&workers[k].lock, NULL);
    }
    for (int k = 0; k < count; k++) {
        worker *w = &workers[k];
        if ((w->grids = grid_cache_new(cache_bytes, cfg->json_precision)) == NULL) {
            rc = bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
            goto fail;
        }
        if (cfg->ws_io_uring && !start_ring(w, k == 0)) {
            rc = bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
            goto fail;
        }
        struct epoll_event ev = {.events = EPOLLIN};
        if ((w->epoll_fd = epoll_create1(EPOLL_CLOEXEC)) < 0 ||
            (w->wake_fd = eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC)) < 0 ||
            (ev.data.fd = w->wake_fd,
             epoll_ctl(w->epoll_fd, EPOLL_CTL_ADD, w->wake_fd, &ev) < 0)) {
            rc = bvhd_error_set(err, BVHD_E_INTERNAL, 0, 0,
                                "cannot start the stream thread: %s", strerror(errno));
            goto fail;
        }
    }
    lws_set_log_level(LLL_ERR, log_library);
    /* the stream port is bvhd's own socket (the first thread accepts on it and
     * hands each connection to a libwebsockets context), so a busy port is said
     * as the HTTP port's is; the backlog as libwebsockets' own (SOMAXCONN) */
    if ((st->listen_fd = listen_socket(cfg->bind, cfg->ws_port, NULL, err)) < 0) {
        rc = st->listen_fd;
        st->listen_fd = -1;
        goto fail;
    }
    int flags = fcntl(st->listen_fd, F_GETFL);
    struct epoll_event listening = {.events = EPOLLIN, .data.fd = st->listen_fd};
    if (listen(st->listen_fd, SOMAXCONN) < 0 || flags < 0 ||
        fcntl(st->listen_fd, F_SETFL, flags | O_NONBLOCK) < 0 ||
        epoll_ctl(workers[0].epoll_fd, EPOLL_CTL_ADD, st->listen_fd, &listening) < 0) {
        rc = bvhd_error_set(err, BVHD_E_INTERNAL, 0, 0, "cannot start the stream thread: %s",
                            strerror(errno));
        goto fail;
    }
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
    info.port = CONTEXT_PORT_NO_LISTEN_SERVER; /* servers that only adopt */
    info.protocols = protocols;
    info.options = LWS_SERVER_OPTION_VALIDATE_UTF8;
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
        if ((w->context = lws_create_context(&info)) == NULL) {
            rc = bvhd_error_set(err, BVHD_E_INTERNAL, 0, 0,
                                "cannot start WebSocket service thread %d", k + 1);
            goto fail;
        }
        w->vhost = lws_get_vhost_by_name(w->context, "default");
        if (w->vhost == NULL) {
            rc = bvhd_error_set(err, BVHD_E_INTERNAL, 0, 0,
                                "cannot start WebSocket service thread %d", k + 1);
            goto fail;
        }
    }
    st->port = listen_port(st->listen_fd);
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
    if (st->listen_fd >= 0)
        close(st->listen_fd);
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
    close(st->listen_fd);
    admission_free(st->door);
    clients_fini(&st->clients);
    free(st);
}

char *stream_client_metrics(void *arg)
{
    return clients_render(&((stream *)arg)->clients);
}

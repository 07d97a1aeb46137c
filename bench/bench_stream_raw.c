/* bench_stream_raw.c - the load client's raw engine: WebSocket streams on
 * plain non-blocking sockets and one epoll set per worker thread.
 *
 * Only what the benchmark needs of RFC 6455: the upgrade request (the
 * bvhd.v1 subprotocol), an answer starting "HTTP/1.1 101", masked text
 * frames out (the subscribe, pongs), and unmasked frames in. Each socket is
 * read in 64 KiB chunks; of each message only the first HEAD_BYTES are
 * kept (the head on_message reads); every other payload byte is skipped
 * without being looked at. Arrival time is taken once per epoll wake-up.
 */
#define _GNU_SOURCE
#include <arpa/inet.h>
#include <errno.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <stdio.h>
#include <string.h>
#include <sys/epoll.h>
#include <sys/socket.h>
#include <unistd.h>

#include "bench_stream_client.h"

enum { READ_BYTES = 1 << 16, BATCH = 50, TICK_MS = 10 };

enum { OP_CONTINUATION = 0, OP_TEXT = 1, OP_BINARY = 2, OP_CLOSE = 8, OP_PING = 9 };

static void fail(conn *c, const char *why)
{
    worker *w = c->owner;
    if (!c->failed && !c->open) {
        c->failed = true;
        atomic_fetch_add(&g_failed, 1);
    }
    if (w->error[0] == '\0' && !atomic_load(&g_stop))
        snprintf(w->error, sizeof w->error, "%s", why);
    c->open = false;
    if (c->fd >= 0)
        close(c->fd);
    c->fd = -1;
}

/* One masked client frame (payload under 126 bytes). */
static bool send_frame(conn *c, int opcode, const void *payload, size_t length)
{
    static const unsigned char mask[4] = {0x5a, 0x17, 0xc3, 0x9e};
    unsigned char out[6 + 125];
    if (length > 125)
        return false;
    out[0] = (unsigned char)(0x80 | opcode);
    out[1] = (unsigned char)(0x80 | length);
    memcpy(out + 2, mask, 4);
    for (size_t i = 0; i < length; i++)
        out[6 + i] = ((const unsigned char *)payload)[i] ^ mask[i % 4];
    return send(c->fd, out, 6 + length, MSG_NOSIGNAL) == (ssize_t)(6 + length);
}

static void start_connect(worker *w, int epoll_fd, conn *c)
{
    c->owner = w;
    c->fd = socket(AF_INET, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
    struct sockaddr_in to = {.sin_family = AF_INET, .sin_port = htons((uint16_t)w->opt->port)};
    if (c->fd < 0 || inet_pton(AF_INET, w->opt->host, &to.sin_addr) != 1) {
        fail(c, "cannot make a socket (or --host is not an IPv4 address)");
        return;
    }
    int one = 1;
    setsockopt(c->fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    if (connect(c->fd, (struct sockaddr *)&to, sizeof to) && errno != EINPROGRESS) {
        fail(c, "connection failed");
        return;
    }
    struct epoll_event ev = {.events = EPOLLOUT | EPOLLIN, .data.ptr = c};
    if (epoll_ctl(epoll_fd, EPOLL_CTL_ADD, c->fd, &ev))
        fail(c, "epoll_ctl failed");
}

/* Connected: send the upgrade and wait for the answer. */
static void send_upgrade(worker *w, int epoll_fd, conn *c)
{
    int error = 0;
    socklen_t size = sizeof error;
    if (getsockopt(c->fd, SOL_SOCKET, SO_ERROR, &error, &size) || error) {
        fail(c, "connection failed");
        return;
    }
    char request[512];
    int n = snprintf(request, sizeof request,
                     "GET /stream HTTP/1.1\r\nHost: %s:%d\r\nUpgrade: websocket\r\n"
                     "Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                     "Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: bvhd.v1\r\n"
                     "Origin: %s\r\n\r\n", w->opt->host, w->opt->port, w->opt->host);
    struct epoll_event ev = {.events = EPOLLIN, .data.ptr = c};
    if (send(c->fd, request, (size_t)n, MSG_NOSIGNAL) != n ||
        epoll_ctl(epoll_fd, EPOLL_CTL_MOD, c->fd, &ev)) {
        fail(c, "cannot send the upgrade request");
        return;
    }
    c->phase = 1;
}

/* A frame's payload has been read. */
static void frame_done(conn *c, double at)
{
    c->in_payload = false;
    if (c->opcode == OP_PING) {
        send_frame(c, 0xA, NULL, 0);
    } else if (c->opcode == OP_CLOSE) {
        fail(c, "closed by the server");
    } else if (c->fin) {
        on_message(c, c->message_binary, at);
    }
}

/* Frames in bytes [p, end): headers byte by byte, payloads in one step. */
static void read_frames(conn *c, const unsigned char *p, const unsigned char *end, double at)
{
    while (p < end && c->fd >= 0) {
        if (!c->in_payload) {
            c->frame_head[c->frame_head_length++] = *p++;
            if (c->frame_head_length == 2) {
                int len7 = c->frame_head[1] & 0x7f;
                c->frame_head_need = 2 + (len7 == 126 ? 2 : len7 == 127 ? 8 : 0) +
                                     (c->frame_head[1] & 0x80 ? 4 : 0);
            }
            if (c->frame_head_length < 2 || c->frame_head_length < c->frame_head_need)
                continue;
            const unsigned char *h = c->frame_head;
            int len7 = h[1] & 0x7f;
            uint64_t length = (uint64_t)len7;
            if (len7 == 126)
                length = (uint64_t)h[2] << 8 | h[3];
            else if (len7 == 127)
                for (int i = 0; i < 8; i++)
                    length = length << 8 | h[2 + i];
            c->frame_head_length = 0;
            c->opcode = h[0] & 0x0f;
            c->fin = (h[0] & 0x80) != 0;
            if (c->opcode == OP_TEXT || c->opcode == OP_BINARY) {
                c->message_binary = c->opcode == OP_BINARY;
                c->head_length = 0;
            }
            c->payload_left = length;
            c->in_payload = true;
            if (length == 0)
                frame_done(c, at);
            continue;
        }
        size_t here = (size_t)(end - p);
        size_t take = c->payload_left < here ? (size_t)c->payload_left : here;
        if (c->opcode <= OP_BINARY && c->head_length < HEAD_BYTES) {
            size_t keep = take < HEAD_BYTES - c->head_length ? take : HEAD_BYTES - c->head_length;
            memcpy(c->head + c->head_length, p, keep);
            c->head_length += keep;
        }
        p += take;
        c->payload_left -= take;
        if (c->payload_left == 0)
            frame_done(c, at);
    }
}

/* Bytes of the upgrade answer; the rest after its blank line are frames. */
static void read_answer(conn *c, const unsigned char *p, const unsigned char *end, double at)
{
    static const char blank[] = "\r\n\r\n", ok[] = "HTTP/1.1 101";
    if (!c->answer_started) { /* its first bytes come in one read on loopback */
        c->answer_started = true;
        if ((size_t)(end - p) < sizeof ok - 1 || memcmp(p, ok, sizeof ok - 1) != 0) {
            fail(c, "the upgrade was refused");
            return;
        }
    }
    for (; p < end; p++) {
        c->header_match = *p == blank[c->header_match] ? c->header_match + 1
                                                       : (*p == '\r' ? 1 : 0);
        if (c->header_match == 4) {
            c->phase = 2;
            c->open = true;
            atomic_fetch_add(&g_opened, 1);
            read_frames(c, p + 1, end, at);
            return;
        }
    }
}

static void on_readable(conn *c, unsigned char *buffer, double at)
{
    for (;;) {
        ssize_t n = recv(c->fd, buffer, READ_BYTES, 0);
        if (n == 0 || (n < 0 && errno != EAGAIN && errno != EINTR)) {
            fail(c, c->open ? "closed by the server" : "connection failed");
            return;
        }
        if (n < 0)
            return;
        if (c->phase == 2)
            read_frames(c, buffer, buffer + n, at);
        else
            read_answer(c, buffer, buffer + n, at);
        if (n < READ_BYTES || c->fd < 0)
            return;
    }
}

/* Every TICK_MS: the next batch of connections, the subscribes when due. */
static void tick(worker *w, int epoll_fd)
{
    int settled = 0;
    for (int i = 0; i < w->connected_so_far; i++)
        settled += w->conns[i].open || w->conns[i].failed;
    if (settled == w->connected_so_far && w->connected_so_far < w->count) {
        int until = w->connected_so_far + BATCH < w->count ? w->connected_so_far + BATCH : w->count;
        for (int i = w->connected_so_far; i < until; i++)
            start_connect(w, epoll_fd, &w->conns[i]);
        w->connected_so_far = until;
    }
    if (!atomic_load(&g_subscribe_now))
        return;
    char text[128];
    int length = subscribe_text(w, text, sizeof text);
    for (int i = 0; i < w->count; i++) {
        conn *c = &w->conns[i];
        if (c->open && !c->subscribe_sent) {
            c->subscribe_sent = true;
            if (!send_frame(c, OP_TEXT, text, (size_t)length))
                fail(c, "cannot send the subscribe");
        }
    }
}

void *raw_work(void *arg)
{
    worker *w = arg;
    static _Thread_local unsigned char buffer[READ_BYTES];
    for (int i = 0; i < w->count; i++)
        w->conns[i].fd = -1;
    int epoll_fd = epoll_create1(EPOLL_CLOEXEC);
    if (epoll_fd < 0) {
        snprintf(w->error, sizeof w->error, "epoll_create1 failed");
        return NULL;
    }
    double next_tick = 0;
    struct epoll_event events[256];
    while (!atomic_load(&g_stop)) {
        double now = now_ms();
        if (now >= next_tick) {
            tick(w, epoll_fd);
            next_tick = now + TICK_MS;
        }
        int n = epoll_wait(epoll_fd, events, 256, (int)(next_tick - now) + 1);
        double at = now_ms();
        for (int i = 0; i < n; i++) {
            conn *c = events[i].data.ptr;
            if (c->fd < 0)
                continue;
            if (c->phase == 0 && (events[i].events & (EPOLLOUT | EPOLLERR | EPOLLHUP)))
                send_upgrade(w, epoll_fd, c);
            else if (events[i].events & (EPOLLIN | EPOLLERR | EPOLLHUP))
                on_readable(c, buffer, at);
        }
    }
    for (int i = 0; i < w->count; i++)
        if (w->conns[i].fd >= 0)
            close(w->conns[i].fd);
    close(epoll_fd);
    return NULL;
}

/* bench_stream_client.h - what the load client's two engines share: the
 * options, one stream's and one worker thread's state, and the message
 * bookkeeping (bench_stream_client.c). The engines: libwebsockets' client
 * API (bench_stream_client.c) and a plain epoll reader
 * (bench_stream_raw.c), chosen with --engine.
 */
#ifndef BENCH_STREAM_CLIENT_H
#define BENCH_STREAM_CLIENT_H

#include <libwebsockets.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

enum { HEAD_BYTES = 128, LATE_BUCKETS = 10000 /* 0.1 ms each, up to 1 s */, MAX_LEVELS = 32 };

typedef struct {
    const char *host, *clip;
    int port, pid, threads;
    bool raw;                       /* --engine raw (epoll) rather than lws */
    double fps, window_s, warmup_s, duration_s;
    int levels[MAX_LEVELS], level_count;
    bool formats[2]; /* json, binary */
} options;

struct worker;

typedef struct {
    struct worker *owner;
    struct lws *wsi;
    bool open, failed, subscribe_sent, subscribed;
    double origin_ms, last_t;
    int loops;
    unsigned char head[HEAD_BYTES]; /* the first bytes of the message arriving */
    size_t head_length;
    /* the raw engine's socket and WebSocket reader */
    int fd, phase;                  /* phase 0 connecting, 1 upgrade sent, 2 open */
    int header_match;               /* bytes of "\r\n\r\n" matched */
    unsigned char frame_head[14];   /* the frame header being read */
    int frame_head_length, frame_head_need, opcode;
    bool fin, in_payload, message_binary, answer_started;
    uint64_t payload_left;
} conn;

typedef struct worker {
    const options *opt;
    bool binary;
    conn *conns;
    int count;
    struct lws_context *context;
    pthread_t thread;
    lws_sorted_usec_list_t tick;
    int connected_so_far; /* connections asked for */
    /* counters of the window, read by main after the thread ends */
    long long received, on_time;
    unsigned long late_histogram[LATE_BUCKETS + 1];
    char error[160];
} worker;

/* shared by the workers and main */
extern atomic_int g_opened, g_failed, g_subscribed;
extern atomic_bool g_subscribe_now, g_stop;

/* CLOCK_MONOTONIC in ms. */
double now_ms(void);
/* A whole message arrived at `at` (ms): c->head holds its first bytes. */
void on_message(conn *c, bool binary, double at);
/* The subscribe message of w's streams into out; its length. */
int subscribe_text(const worker *w, char *out, size_t capacity);

/* The raw engine's thread: connects w's streams in batches of 50,
 * subscribes them when g_subscribe_now is set, reads until g_stop, then
 * closes every socket. */
void *raw_work(void *worker);

#endif

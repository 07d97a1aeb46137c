/* metrics.c - Prometheus text format from atomic counters. */
#include "server/metrics.h"

#include "api/errors.h"

#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const char *const route_names[ROUTE_COUNT] = {
    "clips", "clip", "frames", "frame", "pose", "rest", "bvh",
    "ik", "retarget", "healthz", "metrics", "stream_info", "static", "other",
};


/* Upper bounds in seconds; the last is +Inf. */
static const double bucket_bounds[METRICS_BUCKETS - 1] = {
    0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0,
};

const char *metrics_route_name(metrics_route route)
{
    return (unsigned)route < ROUTE_COUNT ? route_names[route] : "other";
}

void metrics_init(metrics *m)
{
    memset(m, 0, sizeof *m);
    /* a slot for each status of the wire table (api/errors.h), in order */
    int count = 0;
    for (int code = 0; code < API_CODE_COUNT; code++) {
        unsigned status = (unsigned)api_code_status((api_code)code);
        bool seen = false;
        for (int i = 0; i < count; i++)
            seen |= m->status_slots[i] == status;
        if (!seen && count < METRICS_STATUS_SLOTS - 1)
            m->status_slots[count++] = status;
    }
}

void metrics_request(metrics *m, metrics_route route, unsigned status, double elapsed_us,
                     size_t bytes)
{
    if ((unsigned)route >= ROUTE_COUNT)
        route = ROUTE_OTHER;
    int slot = METRICS_STATUS_SLOTS - 1;
    for (int i = 0; i < METRICS_STATUS_SLOTS - 1; i++)
        if (m->status_slots[i] == status) {
            slot = i;
            break;
        }
    atomic_fetch_add_explicit(&m->requests[route][slot], 1, memory_order_relaxed);
    int bucket = METRICS_BUCKETS - 1;
    for (int i = 0; i < METRICS_BUCKETS - 1; i++)
        if (elapsed_us <= bucket_bounds[i] * 1e6) {
            bucket = i;
            break;
        }
    atomic_fetch_add_explicit(&m->latency_buckets[bucket], 1, memory_order_relaxed);
    atomic_fetch_add_explicit(&m->latency_count, 1, memory_order_relaxed);
    atomic_fetch_add_explicit(&m->latency_sum_us, (unsigned long)(elapsed_us + 0.5),
                              memory_order_relaxed);
    atomic_fetch_add_explicit(&m->bytes_served, bytes, memory_order_relaxed);
}

typedef struct {
    char *data;
    size_t length, capacity;
    int failed;
} text;

static void emit(text *t, const char *format, ...) __attribute__((format(printf, 2, 3)));
static void emit(text *t, const char *format, ...)
{
    if (t->failed)
        return;
    for (;;) {
        va_list args;
        va_start(args, format);
        int n = vsnprintf(t->data + t->length, t->capacity - t->length, format, args);
        va_end(args);
        if (n < 0) {
            t->failed = 1;
            return;
        }
        if ((size_t)n < t->capacity - t->length) {
            t->length += (size_t)n;
            return;
        }
        size_t capacity = t->capacity * 2 + (size_t)n;
        char *grown = realloc(t->data, capacity);
        if (grown == NULL) {
            t->failed = 1;
            return;
        }
        t->data = grown;
        t->capacity = capacity;
    }
}

char *metrics_render(metrics *m)
{
    text t = {malloc(8192), 0, 8192, 0};
    if (t.data == NULL)
        return NULL;
    emit(&t, "# HELP bvhd_http_requests_total HTTP requests by route and status.\n"
             "# TYPE bvhd_http_requests_total counter\n");
    for (int r = 0; r < ROUTE_COUNT; r++)
        for (int s = 0; s < METRICS_STATUS_SLOTS; s++) {
            unsigned long v = atomic_load_explicit(&m->requests[r][s], memory_order_relaxed);
            if (v == 0)
                continue;
            if (s < METRICS_STATUS_SLOTS - 1 && m->status_slots[s])
                emit(&t, "bvhd_http_requests_total{route=\"%s\",status=\"%u\"} %lu\n",
                     route_names[r], m->status_slots[s], v);
            else
                emit(&t, "bvhd_http_requests_total{route=\"%s\",status=\"other\"} %lu\n",
                     route_names[r], v);
        }
    emit(&t, "# HELP bvhd_http_request_duration_seconds Time from first byte to response queued.\n"
             "# TYPE bvhd_http_request_duration_seconds histogram\n");
    unsigned long cumulative = 0;
    for (int b = 0; b < METRICS_BUCKETS; b++) {
        cumulative += atomic_load_explicit(&m->latency_buckets[b], memory_order_relaxed);
        if (b < METRICS_BUCKETS - 1)
            emit(&t, "bvhd_http_request_duration_seconds_bucket{le=\"%g\"} %lu\n", bucket_bounds[b],
                 cumulative);
        else
            emit(&t, "bvhd_http_request_duration_seconds_bucket{le=\"+Inf\"} %lu\n", cumulative);
    }
    emit(&t, "bvhd_http_request_duration_seconds_sum %.6f\n",
         atomic_load_explicit(&m->latency_sum_us, memory_order_relaxed) / 1e6);
    emit(&t, "bvhd_http_request_duration_seconds_count %lu\n",
         atomic_load_explicit(&m->latency_count, memory_order_relaxed));
    emit(&t, "# HELP bvhd_http_response_bytes_total Response body bytes sent.\n"
             "# TYPE bvhd_http_response_bytes_total counter\n"
             "bvhd_http_response_bytes_total %lu\n",
         atomic_load_explicit(&m->bytes_served, memory_order_relaxed));
    emit(&t, "# HELP bvhd_clips_loaded Clips in the library.\n"
             "# TYPE bvhd_clips_loaded gauge\nbvhd_clips_loaded %ld\n",
         atomic_load_explicit(&m->clips_loaded, memory_order_relaxed));
    emit(&t, "# HELP bvhd_websocket_clients Open WebSocket stream clients.\n"
             "# TYPE bvhd_websocket_clients gauge\nbvhd_websocket_clients %ld\n",
         atomic_load_explicit(&m->ws_clients, memory_order_relaxed));
    emit(&t, "# HELP bvhd_websocket_frames_sent_total Pose frames sent to stream clients.\n"
             "# TYPE bvhd_websocket_frames_sent_total counter\nbvhd_websocket_frames_sent_total %lu\n",
         atomic_load_explicit(&m->ws_frames_sent, memory_order_relaxed));
    emit(&t, "# HELP bvhd_websocket_frames_dropped_total Frames replaced before a slow client "
             "took them.\n# TYPE bvhd_websocket_frames_dropped_total counter\n"
             "bvhd_websocket_frames_dropped_total %lu\n",
         atomic_load_explicit(&m->ws_frames_dropped, memory_order_relaxed));
    emit(&t, "# HELP bvhd_websocket_io_uring_threads Stream threads that send each batch of "
             "frames in one io_uring system call (the others send each frame by itself).\n"
             "# TYPE bvhd_websocket_io_uring_threads gauge\nbvhd_websocket_io_uring_threads %ld\n",
         atomic_load_explicit(&m->ws_ring_threads, memory_order_relaxed));
    emit(&t, "# HELP bvhd_websocket_short_sends_total Batched frames a client's full socket did "
             "not take whole, or at all (libwebsockets writes the rest before anything else).\n"
             "# TYPE bvhd_websocket_short_sends_total counter\nbvhd_websocket_short_sends_total %lu\n",
         atomic_load_explicit(&m->ws_short_sends, memory_order_relaxed));
    emit(&t, "# HELP bvhd_http_kept_responses Frame responses kept for reuse (at most 512; "
             "a frame's is kept from its second request on).\n"
             "# TYPE bvhd_http_kept_responses gauge\nbvhd_http_kept_responses %ld\n",
         atomic_load_explicit(&m->http_kept_responses, memory_order_relaxed));
    if (t.failed) {
        free(t.data);
        return NULL;
    }
    return t.data;
}

char *metrics_render_clients(const metrics_client *clients, size_t count)
{
    text t = {malloc(1024 + count * 128), 0, 1024 + count * 128, 0};
    if (t.data == NULL)
        return NULL;
    t.data[0] = '\0';
    emit(&t, "# HELP bvhd_websocket_client_frames_dropped Frames replaced or skipped before this "
             "client took them.\n# TYPE bvhd_websocket_client_frames_dropped counter\n");
    for (size_t i = 0; i < count; i++)
        emit(&t, "bvhd_websocket_client_frames_dropped{client=\"%lu\"} %lu\n", clients[i].id,
             clients[i].frames_dropped);
    emit(&t, "# HELP bvhd_websocket_client_frames_sent Frames written to this client.\n"
             "# TYPE bvhd_websocket_client_frames_sent counter\n");
    for (size_t i = 0; i < count; i++)
        emit(&t, "bvhd_websocket_client_frames_sent{client=\"%lu\"} %lu\n", clients[i].id,
             clients[i].frames_sent);
    if (t.failed) {
        free(t.data);
        return NULL;
    }
    return t.data;
}

char *metrics_render_cache(const metrics_cache *c)
{
    text t = {malloc(1024), 0, 1024, 0};
    if (t.data == NULL)
        return NULL;
    t.data[0] = '\0';
    emit(&t, "# HELP bvhd_frame_cache_hits_total Frame texts served from the frame cache.\n"
             "# TYPE bvhd_frame_cache_hits_total counter\nbvhd_frame_cache_hits_total %lu\n",
         c->hits);
    emit(&t, "# HELP bvhd_frame_cache_misses_total Frame texts not in the frame cache, encoded "
             "on demand.\n# TYPE bvhd_frame_cache_misses_total counter\n"
             "bvhd_frame_cache_misses_total %lu\n",
         c->misses);
    emit(&t, "# HELP bvhd_frame_cache_evictions_total Frame texts evicted to stay within "
             "frame_cache_mb.\n# TYPE bvhd_frame_cache_evictions_total counter\n"
             "bvhd_frame_cache_evictions_total %lu\n",
         c->evictions);
    emit(&t, "# HELP bvhd_frame_cache_bytes Bytes of memory the frame cache holds: its text "
             "blocks, each counted whole, and one index node per text.\n"
             "# TYPE bvhd_frame_cache_bytes gauge\nbvhd_frame_cache_bytes %zu\n",
         c->bytes);
    emit(&t, "# HELP bvhd_frame_cache_limit_bytes The frame cache's bound (frame_cache_mb).\n"
             "# TYPE bvhd_frame_cache_limit_bytes gauge\nbvhd_frame_cache_limit_bytes %zu\n",
         c->limit_bytes);
    emit(&t, "# HELP bvhd_frame_cache_texts Frame texts in the frame cache.\n"
             "# TYPE bvhd_frame_cache_texts gauge\nbvhd_frame_cache_texts %zu\n",
         c->texts);
    if (t.failed) {
        free(t.data);
        return NULL;
    }
    return t.data;
}

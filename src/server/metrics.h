/* metrics.h - request counters, a latency histogram and gauges, rendered
 * in the Prometheus text exposition format. Lock-free (atomics): updated
 * from every HTTP worker and the stream thread. */
#ifndef BVHD_SERVER_METRICS_H
#define BVHD_SERVER_METRICS_H

#include <stdatomic.h>
#include <stddef.h>

/* Route labels, in the order of the `route` argument below. */
typedef enum {
    ROUTE_CLIPS = 0, ROUTE_CLIP, ROUTE_FRAMES, ROUTE_FRAME, ROUTE_POSE, ROUTE_REST, ROUTE_BVH,
    ROUTE_IK, ROUTE_RETARGET, ROUTE_HEALTHZ, ROUTE_METRICS, ROUTE_STREAM_INFO, ROUTE_STATIC, ROUTE_OTHER,
    ROUTE_COUNT
} metrics_route;

enum { METRICS_STATUS_SLOTS = 16, METRICS_BUCKETS = 14 };

typedef struct {
    unsigned status_slots[METRICS_STATUS_SLOTS - 1]; /* the statuses counted apart; the
                                                        last slot is "other" */
    atomic_ulong requests[ROUTE_COUNT][METRICS_STATUS_SLOTS];
    atomic_ulong latency_buckets[METRICS_BUCKETS]; /* cumulative when rendered */
    atomic_ulong latency_count;
    atomic_ulong latency_sum_us;
    atomic_ulong bytes_served;
    atomic_long clips_loaded;
    atomic_long ws_clients;
    atomic_ulong ws_frames_sent;
    atomic_ulong ws_frames_dropped;
    atomic_long ws_ring_threads;     /* stream threads sending through io_uring (sendring.h) */
    atomic_ulong ws_short_sends;     /* batched frames a socket took only part of */
    atomic_long http_kept_responses; /* frame responses kept for reuse (http_reply.h) */
} metrics;

void metrics_init(metrics *m);

/* Count one finished request. */
void metrics_request(metrics *m, metrics_route route, unsigned status, double elapsed_us,
                     size_t bytes);

/* The text exposition, a new malloc'd string (caller frees), or NULL. */
char *metrics_render(metrics *m);

/* One stream client's counters, for metrics_render_clients. */
typedef struct {
    unsigned long id, frames_sent, frames_dropped;
} metrics_client;

/* The per-client stream counter families (HELP, TYPE and a line per
 * client) in the text exposition: a new string, or NULL. */
char *metrics_render_clients(const metrics_client *clients, size_t count);

/* The frame cache's counters (server/frame_cache.h), for
 * metrics_render_cache. */
typedef struct {
    unsigned long hits, misses, evictions;
    size_t bytes, limit_bytes, texts;
} metrics_cache;

/* The frame cache families in the text exposition: a new string, or NULL.
 *   bvhd_frame_cache_hits_total, _misses_total, _evictions_total (counters),
 *   bvhd_frame_cache_bytes, _limit_bytes, _texts (gauges). */
char *metrics_render_cache(const metrics_cache *cache);

/* Label value of a route ("clips", "frame", ...). */
const char *metrics_route_name(metrics_route route);

#endif

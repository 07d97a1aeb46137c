/* stream.h - live pose streaming over WebSocket (libwebsockets).
 *
 * The only module that includes libwebsockets.h. ws_threads service
 * threads (config.h) share the connections, each connection owned by one
 * of them; each subscription schedules its own frames on the
 * monotonic clock (frame k is due at start + k / fps), so there is no
 * drift. A client that reads slowly has at most one frame waiting in bvhd
 * plus what libwebsockets holds of a partly sent one: a newer frame
 * replaces a waiting one and counts as dropped.
 *
 * The protocol (subprotocol "bvhd.v1", path /stream) is in docs/STREAM.md.
 */
#ifndef BVHD_SERVER_STREAM_H
#define BVHD_SERVER_STREAM_H

#include "core/error.h"
#include "server/config.h"
#include "server/metrics.h"
#include "server/store.h"

typedef struct stream stream;

/* Listen on cfg->bind, cfg->ws_port and start the service threads. The
 * config, store and metrics must outlive the stream. */
int stream_start(const config *cfg, store *clips, metrics *stats, stream **stream_out,
                 bvhd_error *err);

/* The port actually bound. */
int stream_port(const stream *s);

/* Close every connection and stop the threads. */
void stream_stop(stream *s);

/* Per-client counters in Prometheus text format (a new string; caller
 * frees), for /metrics. */
char *stream_client_metrics(void *s);

#endif

/* http_reply.h - libmicrohttpd responses of handlers' http_responses, and
 * the responses of frame texts kept for reuse.
 *
 * A GET of a cached frame answers the same bytes with the same headers
 * every time until its clip changes (the ETag carries the clip's
 * generation), so its MHD response is built once and queued again: no
 * response object, header list or copies per request. libmicrohttpd counts
 * a response's references (MHD_queue_response takes one), so a reused
 * response stays alive while any connection still sends it.
 */
#ifndef BVHD_SERVER_HTTP_REPLY_H
#define BVHD_SERVER_HTTP_REPLY_H

#include <microhttpd.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stddef.h>

#include "server/handlers.h"

/* The MHD response of an http_response (which gives up what it holds):
 * its body and the headers Content-Type, ETag and out->headers. NULL when
 * out of memory. *length_out: the body's size. An error code (>=
 * API_FIRST_ERROR) is encoded as {"error":{...}} first. */
struct MHD_Response *http_reply_new(http_response *out, size_t *length_out);

/* Frame responses kept for reuse: a fixed table of HTTP_REPLY_SLOTS slots
 * in sets of 4 (a response's set comes from its ETag; the least recently
 * queued slot of the set gives way), each holding one response and the
 * reference to its text that the response holds. A text is kept from its
 * second answer on (within its set's recent answers), so a walk that
 * answers each text once keeps none. Up to HTTP_REPLY_SLOTS texts of at
 * most HTTP_REPLY_MAX_BYTES (4 MB) stay alive after the frame cache drops
 * them, until their slot is taken by another text or the table is freed.
 * Safe to use from several threads at once. */
enum { HTTP_REPLY_SLOTS = 512, HTTP_REPLY_MAX_BYTES = 8 * 1024 };
typedef struct http_reply_cache http_reply_cache;

/* A new, empty table; NULL when out of memory. `headers` (name, value,
 * name, value, ..., NULL; static strings, at most 4 pairs) are added to
 * every kept response after Content-Type and ETag. `kept` (optional: NULL)
 * follows the number of slots holding a response (/metrics). */
http_reply_cache *http_reply_cache_new(const char *const *headers, atomic_long *kept);

/* Destroys the kept responses (those still being sent live on until sent)
 * and the table. NULL is a no-op. */
void http_reply_cache_free(http_reply_cache *cache);

/* Whether `out` is a reusable answer: 200 with a shared text (a frame
 * text) of at most HTTP_REPLY_MAX_BYTES, its ETag, and no other header. */
bool http_reply_reusable(const http_response *out);

/* Queue the response of a reusable `out` (http_reply_reusable) with status
 * 200 on `connection`: the kept one when it is of the same text, ETag and
 * Content-Type, else a new one, which is kept; `out` then gives up its
 * text reference. Returns false, having queued nothing and taken nothing
 * from `out`, when the text is not to be kept yet (its first answer), its
 * set is busy with another thread, or memory is short: the caller sends
 * `out` itself. Otherwise *result is MHD_queue_response's and *length_out
 * the body's size. */
bool http_reply_queue_kept(http_reply_cache *cache, struct MHD_Connection *connection,
                           http_response *out, enum MHD_Result *result, size_t *length_out);

#endif

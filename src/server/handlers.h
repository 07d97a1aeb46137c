/* handlers.h - the HTTP API's handlers: (request, clip store) → response.
 *
 * Handlers know nothing of libmicrohttpd: http.c turns a connection into
 * an http_request (method, route captures, decoded query, the few headers
 * the API reads, the body), calls the route's handler and sends the
 * http_response it fills. Every outcome is an api_code (api/errors.h);
 * its row gives the HTTP status. tests/api/test_handlers.c calls these
 * functions on in-memory requests and a real store.
 */
#ifndef BVHD_SERVER_HANDLERS_H
#define BVHD_SERVER_HANDLERS_H

#include <jansson.h>
#include <pthread.h>
#include <stdbool.h>
#include <stddef.h>

#include "api/errors.h"
#include "api/request.h"
#include "server/config.h"
#include "server/metrics.h"
#include "server/store.h"

/* What every handler may use; owned by the caller, outlives the handlers. */
typedef struct {
    const config *cfg;
    store *clips;
    metrics *stats;
    int ws_port;                       /* the stream's port; 0: no stream */
    pthread_mutex_t *upload_lock;      /* one writer of clips_dir at a time */
    char *(*extra_metrics)(void *cls); /* more /metrics text (new string), or NULL */
    void *extra_metrics_cls;
    const char *web_root_real;         /* realpath of the web root, or NULL: no static files */
    /* set by handler_context_init: */
    unsigned long etag_nonce;          /* unique to this run: part of every ETag */
    char *no_memory;                   /* the out-of-memory answer, encoded in advance */
    size_t no_memory_length;
} handler_context;

/* Fill the fields the caller does not (the ETag nonce, the answer sent when
 * memory runs out); 0, or -1 when out of memory. _fini frees them. */
int handler_context_init(handler_context *ctx);
void handler_context_fini(handler_context *ctx);

enum { HTTP_MAX_PARAMS = 2 };

/* One request, as handlers see it. Strings are NUL-terminated and owned by
 * the caller; absent headers are NULL. */
typedef struct {
    const char *method;                   /* "GET" (also for HEAD), "PUT", ... */
    const char *params[HTTP_MAX_PARAMS];  /* route captures, e.g. the clip id */
    api_query query;
    const char *if_none_match;
    const char *accept;
    const char *content_type;
    const char *authorization;
    const char *body;                     /* may be NULL when body_length is 0 */
    size_t body_length;
} http_request;

enum { HTTP_MAX_HEADERS = 4 };

/* One response. Exactly one body form is used: `json` (a new reference,
 * encoded with `json_precision` digits), `bytes` (malloc'd, freed by the
 * sender), `shared` (text owned by `shared_owner`, whose reference the
 * response holds: a frame text, server/frame_cache.h), `fd` (an open file of `length` bytes, closed by the
 * sender; -1 when none: set by http_response_init), or none. For an error, `error` holds code and message
 * and the sender encodes {"error":{"code","message"[,"line"]}}. */
typedef struct {
    api_code code;
    api_error error;
    json_t *json;
    int json_precision;
    char *bytes;
    const char *shared;
    frame_text *shared_owner;
    size_t length;                  /* of bytes or shared */
    const char *content_type;       /* of bytes or shared */
    char etag[64];                  /* "" for none */
    int fd;
    struct {
        const char *name;
        char value[200];
    } headers[HTTP_MAX_HEADERS];    /* more headers: Allow, WWW-Authenticate, ... */
    int header_count;
} http_response;

/* An empty response (no body, no error, fd -1). */
void http_response_init(http_response *response);

/* Add a header (name: a static string; at most HTTP_MAX_HEADERS). */
void http_add_header(http_response *response, const char *name, const char *format, ...)
    __attribute__((format(printf, 3, 4)));

typedef void (*http_handler)(const handler_context *ctx, const http_request *request,
                             http_response *response);

/* The handlers, one per route (see the route table in http.c). */
void h_clips(const handler_context *ctx, const http_request *request, http_response *response);
/* h_clip also answers GET /clips/{stem}.glb (one path segment, and ids may
 * hold '.'): when no clip has the id "{stem}.glb", the clip {stem} as
 * binary glTF (model/gltf-binary, clip units, ETag "...-glb"). */
void h_clip(const handler_context *ctx, const http_request *request, http_response *response);
void h_frames(const handler_context *ctx, const http_request *request, http_response *response);
void h_frame(const handler_context *ctx, const http_request *request, http_response *response);
void h_pose(const handler_context *ctx, const http_request *request, http_response *response);
void h_rest(const handler_context *ctx, const http_request *request, http_response *response);
void h_bvh(const handler_context *ctx, const http_request *request, http_response *response);
void h_retarget(const handler_context *ctx, const http_request *request, http_response *response);
void h_ik(const handler_context *ctx, const http_request *request, http_response *response);
void h_healthz(const handler_context *ctx, const http_request *request, http_response *response);
void h_metrics(const handler_context *ctx, const http_request *request, http_response *response);
void h_stream_info(const handler_context *ctx, const http_request *request,
                   http_response *response);

/* GET and HEAD of any path that is not a route: a file of the web root.
 * `params[0]` is the decoded path. */
void h_static(const handler_context *ctx, const http_request *request, http_response *response);

/* Fill `response` as an error (the first one wins); returns the code. */
api_code http_fail(http_response *response, api_code code, const char *format, ...)
    __attribute__((format(printf, 3, 4)));

/* Let go of whatever the response holds (after sending, or instead). */
void http_response_fini(http_response *response);

/* The stream's address object {"port","path","protocol","url"} (a new
 * reference), shared by /stream-info and GET /clips. "url" is
 * public_url (config public_stream_url: a path on the page's origin or a
 * ws(s):// URL), or null when that is empty: clients then connect to
 * ws://PAGE_HOST:port/stream. */
json_t *http_stream_info_new(int ws_port, const char *public_url);

#endif

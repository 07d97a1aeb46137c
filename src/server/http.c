/* http.c - libmicrohttpd glue: connections, bodies, CORS, the route table.
 * Layers: the route table → per-request bookkeeping (body accumulation with
 * limits, access log and metrics on completion) → sending an http_response
 * (api/errors.h gives its status) → the dispatcher. Handlers: handlers.c;
 * MHD responses, and the frame responses kept for reuse: http_reply.c. */
#include "server/http.h"

#include <errno.h>
#include <microhttpd.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <sys/socket.h>
#include <unistd.h>

#include "api/encode.h"
#include "api/version.h"
#include "server/handlers.h"
#include "server/http_reply.h"
#include "server/listen.h"
#include "server/urls.h"

struct http_server {
    http_context context;
    handler_context handlers;
    struct MHD_Daemon *daemon;
    http_reply_cache *replies; /* frame responses kept for reuse */
    int port;
    atomic_int in_flight;
};

/* ======================================================================
 * the route table
 * ====================================================================== */

enum { M_GET = 1, M_PUT = 2, M_DELETE = 4, M_POST = 8 };

static const struct {
    const char *pattern; /* segments; "*" captures one */
    unsigned methods;
    const char *allow;
    metrics_route route;
    http_handler run;
} routes[] = {
    {"/clips", M_GET, "GET, HEAD", ROUTE_CLIPS, h_clips},
    {"/clips/*", M_GET | M_PUT | M_DELETE, "GET, HEAD, PUT, DELETE", ROUTE_CLIP, h_clip},
    {"/clips/*/frames", M_GET, "GET, HEAD", ROUTE_FRAMES, h_frames},
    {"/clips/*/frames/*", M_GET, "GET, HEAD", ROUTE_FRAME, h_frame},
    {"/clips/*/pose", M_GET, "GET, HEAD", ROUTE_POSE, h_pose},
    {"/clips/*/rest", M_GET, "GET, HEAD", ROUTE_REST, h_rest},
    {"/clips/*/bvh", M_GET, "GET, HEAD", ROUTE_BVH, h_bvh},
    {"/clips/*/retarget", M_POST, "POST", ROUTE_RETARGET, h_retarget},
    {"/ik", M_POST, "POST", ROUTE_IK, h_ik},
    {"/healthz", M_GET, "GET, HEAD", ROUTE_HEALTHZ, h_healthz},
    {"/metrics", M_GET, "GET, HEAD", ROUTE_METRICS, h_metrics},
    {"/stream-info", M_GET, "GET, HEAD", ROUTE_STREAM_INFO, h_stream_info},
};

/* The route of `url`, or -1 (a static file or nothing). Every pattern's
 * first segment is a literal, which url_match compares exactly, so a
 * route whose first segment is not the URL's is passed over unmatched. */
static int find_route(const char *url, char *scratch, size_t size, const char **params)
{
    const char *first = url[0] == '/' ? url + 1 : url;
    size_t first_length = strcspn(first, "/");
    params[0] = params[1] = NULL;
    for (int i = 0; i < (int)(sizeof routes / sizeof routes[0]); i++) {
        const char *pattern = routes[i].pattern + 1;
        if (pattern[0] != '*' && (strncmp(pattern, first, first_length) != 0 ||
                                  (pattern[first_length] != '/' && pattern[first_length] != '\0')))
            continue;
        params[0] = params[1] = NULL;
        if (url_match(routes[i].pattern, url, scratch, size, params, HTTP_MAX_PARAMS))
            return i;
    }
    params[0] = params[1] = NULL; /* no capture of a pattern that did not match */
    return -1;
}

static unsigned method_bit(const char *method)
{
    if (!strcmp(method, "GET") || !strcmp(method, "HEAD")) return M_GET;
    if (!strcmp(method, "PUT")) return M_PUT;
    if (!strcmp(method, "DELETE")) return M_DELETE;
    if (!strcmp(method, "POST")) return M_POST;
    return 0;
}

/* ======================================================================
 * requests
 * ====================================================================== */

enum { MAX_QUERY_PARAMS = 16 };

typedef struct {
    double start_us;
    metrics_route route;
    int route_index;                         /* in routes[], or -1 */
    const char *route_params[HTTP_MAX_PARAMS]; /* its captures, inside scratch */
    char scratch[1024];
    unsigned status;
    size_t bytes;
    bool logged; /* the access log was on at the start: path holds the URL */
    char method[12];
    char path[256];
    char *body;
    size_t body_length, body_capacity, body_limit;
    bool overflow;
    api_param params[MAX_QUERY_PARAMS];
    int param_count;
    bool too_many_params;
} request;

static double now_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e6 + ts.tv_nsec / 1e3;
}

static size_t unescape(void *cls, struct MHD_Connection *connection, char *text)
{
    (void)cls;
    (void)connection;
    return url_unescape(text);
}

static enum MHD_Result collect_param(void *cls, enum MHD_ValueKind kind, const char *key,
                                     const char *value)
{
    (void)kind;
    request *r = cls;
    if (r->param_count == MAX_QUERY_PARAMS) {
        r->too_many_params = true;
        return MHD_NO;
    }
    r->params[r->param_count++] = (api_param){key, value};
    return MHD_YES;
}

static void on_completed(void *cls, struct MHD_Connection *connection, void **con_cls,
                         enum MHD_RequestTerminationCode code)
{
    (void)connection;
    (void)code;
    http_server *server = cls;
    request *r = *con_cls;
    if (r == NULL)
        return;
    double elapsed = now_us() - r->start_us;
    metrics_request(server->context.stats, r->route, r->status, elapsed, r->bytes);
    if (r->logged)
        fprintf(stderr, "%s %s %u %zu %.0fus\n", r->method, r->path, r->status, r->bytes, elapsed);
    free(r->body);
    free(r);
    *con_cls = NULL;
    atomic_fetch_sub(&server->in_flight, 1);
}

/* Append a chunk of the body, up to the route's limit. */
static bool append_body(request *r, const char *data, size_t size)
{
    if (r->overflow || r->body_length + size > r->body_limit) {
        r->overflow = true;
        return true;
    }
    if (r->body_length + size + 1 > r->body_capacity) {
        size_t capacity = r->body_capacity ? r->body_capacity : 4096;
        while (capacity < r->body_length + size + 1)
            capacity *= 2;
        char *grown = realloc(r->body, capacity);
        if (grown == NULL)
            return false;
        r->body = grown;
        r->body_capacity = capacity;
    }
    memcpy(r->body + r->body_length, data, size);
    r->body_length += size;
    r->body[r->body_length] = '\0';
    return true;
}

/* ======================================================================
 * responses
 * ====================================================================== */

static bool origin_allowed(const http_server *s, const char *origin)
{
    const config *cfg = s->context.cfg;
    if (origin == NULL)
        return false;
    for (int i = 0; i < cfg->cors_origin_count; i++)
        if (strcmp(cfg->cors_origins[i], "*") == 0 || strcmp(cfg->cors_origins[i], origin) == 0)
            return true;
    return false;
}

/* Send an MHD response (NULL: out of memory) with the headers every
 * answer carries: Server, and CORS for an allowed Origin. */
static enum MHD_Result queue(http_server *s, struct MHD_Connection *c, request *r, api_code code,
                             struct MHD_Response *response, size_t bytes)
{
    if (response == NULL) { /* out of memory: the answer encoded at start */
        response = MHD_create_response_from_buffer(s->handlers.no_memory_length,
                                                   s->handlers.no_memory, MHD_RESPMEM_PERSISTENT);
        if (response == NULL)
            return MHD_NO;
        MHD_add_response_header(response, "Content-Type", "application/json");
        code = API_E_NO_MEMORY;
        bytes = s->handlers.no_memory_length;
    }
    MHD_add_response_header(response, "Server", "bvhd/" BVHD_VERSION);
    const char *origin = MHD_lookup_connection_value(c, MHD_HEADER_KIND, "Origin");
    if (s->context.cfg->cors_origin_count > 0) /* the answer depends on Origin */
        MHD_add_response_header(response, "Vary", "Origin");
    if (origin_allowed(s, origin))
        MHD_add_response_header(response, "Access-Control-Allow-Origin", origin);
    r->status = (unsigned)api_code_status(code);
    r->bytes = bytes;
    enum MHD_Result result = MHD_queue_response(c, r->status, response);
    MHD_destroy_response(response);
    return result;
}

static enum MHD_Result send_response(http_server *s, struct MHD_Connection *c, request *r,
                            http_response *out)
{
    size_t length;
    enum MHD_Result result;
    /* a frame text's answer without per-request headers: the kept one */
    if (http_reply_reusable(out) &&
        !origin_allowed(s, MHD_lookup_connection_value(c, MHD_HEADER_KIND, "Origin")) &&
        http_reply_queue_kept(s->replies, c, out, &result, &length)) {
        r->status = (unsigned)api_code_status(out->code);
        r->bytes = length;
        http_response_fini(out);
        return result;
    }
    struct MHD_Response *response = http_reply_new(out, &length);
    api_code code = out->code;
    http_response_fini(out);
    return queue(s, c, r, code, response, length);
}

static enum MHD_Result send_error(http_server *s, struct MHD_Connection *c, request *r,
                                  api_code code, const char *header, const char *value,
                                  const char *format, ...) __attribute__((format(printf, 7, 8)));
static enum MHD_Result send_error(http_server *s, struct MHD_Connection *c, request *r,
                                  api_code code, const char *header, const char *value,
                                  const char *format, ...)
{
    http_response out;
    http_response_init(&out);
    va_list args;
    va_start(args, format);
    out.code = api_vfail(&out.error, code, format, args);
    va_end(args);
    if (header)
        http_add_header(&out, header, "%s", value);
    return send_response(s, c, r, &out);
}

/* ======================================================================
 * the dispatcher
 * ====================================================================== */

static long body_limit_for(const http_server *s, int route, const char *method)
{
    if (route >= 0 && routes[route].route == ROUTE_IK)
        return s->context.cfg->max_ik_body_bytes;
    if (route >= 0 && routes[route].route == ROUTE_CLIP && strcmp(method, "PUT") == 0)
        return s->context.cfg->max_upload_bytes;
    return 4096; /* other requests carry no body worth reading */
}

/* The first call of a request: bookkeeping, and too_large at once when the
 * declared Content-Length is over the route's limit. */
static enum MHD_Result begin(http_server *s, struct MHD_Connection *c, const char *url,
                             const char *method, void **con_cls)
{
    /* not calloc: the buffers need no zeroing, the other fields are set here */
    request *r = malloc(sizeof *r);
    if (r == NULL)
        return MHD_NO;
    atomic_fetch_add(&s->in_flight, 1);
    r->start_us = now_us();
    r->status = 0;
    r->bytes = 0;
    r->body = NULL;
    r->body_length = r->body_capacity = 0;
    r->overflow = false;
    r->param_count = 0;
    r->too_many_params = false;
    url_copy_printable(r->method, sizeof r->method, method);
    r->logged = s->context.cfg->access_log;
    if (r->logged)
        url_copy_printable(r->path, sizeof r->path, url);
    *con_cls = r;
    int route = find_route(url, r->scratch, sizeof r->scratch, r->route_params);
    r->route_index = route;
    r->route = route >= 0 ? routes[route].route : ROUTE_STATIC;
    r->body_limit = (size_t)body_limit_for(s, route, method);
    const char *length_text = MHD_lookup_connection_value(c, MHD_HEADER_KIND, "Content-Length");
    char *end;
    errno = 0;
    unsigned long long declared = length_text ? strtoull(length_text, &end, 10) : 0;
    if (length_text && *length_text >= '0' && *length_text <= '9' && *end == '\0' &&
        (errno == ERANGE || declared > r->body_limit))
        return send_error(s, c, r, API_E_TOO_LARGE, NULL, NULL,
                          "the body is %s bytes, over the limit of %zu for this route",
                          errno == ERANGE ? "too many" : length_text, r->body_limit);
    return MHD_YES;
}

/* OPTIONS: the route's methods, and the CORS preflight for an allowed Origin. */
static enum MHD_Result options_answer(http_server *s, struct MHD_Connection *c, request *r,
                                      int route)
{
    const char *allow = route >= 0 ? routes[route].allow : "GET, HEAD";
    http_response out;
    http_response_init(&out);
    out.code = API_NO_CONTENT;
    http_add_header(&out, "Allow", "%s", allow);
    if (origin_allowed(s, MHD_lookup_connection_value(c, MHD_HEADER_KIND, "Origin"))) {
        http_add_header(&out, "Access-Control-Allow-Methods", "%s", allow);
        http_add_header(&out, "Access-Control-Allow-Headers", "Authorization, Content-Type");
        http_add_header(&out, "Access-Control-Max-Age", "600");
    }
    return send_response(s, c, r, &out);
}

static enum MHD_Result on_request(void *cls, struct MHD_Connection *c, const char *url,
                                  const char *method, const char *version,
                                  const char *upload_data, size_t *upload_data_size,
                                  void **con_cls)
{
    (void)version;
    http_server *s = cls;
    request *r = *con_cls;
    if (r == NULL)
        return begin(s, c, url, method, con_cls);
    if (*upload_data_size > 0) {
        if (!append_body(r, upload_data, *upload_data_size))
            return MHD_NO;
        *upload_data_size = 0;
        return MHD_YES;
    }
    if (r->overflow)
        return send_error(s, c, r, API_E_TOO_LARGE, NULL, NULL,
                          "the body is over the limit of %zu bytes", r->body_limit);
    int route = r->route_index; /* matched once, by begin */
    const char **params = r->route_params;
    if (strcmp(method, "OPTIONS") == 0)
        return options_answer(s, c, r, route);
    unsigned bit = method_bit(method);
    http_handler run = route >= 0 && (routes[route].methods & bit) ? routes[route].run : NULL;
    if (route < 0 && bit == M_GET) { /* not a route: a file of the web root */
        run = h_static;
        params[0] = url;
    } else if (route >= 0 && run == NULL) {
        return send_error(s, c, r, API_E_METHOD, "Allow", routes[route].allow,
                          "%.11s is not allowed here; allowed: %s", r->method, routes[route].allow);
    } else if (run == NULL) {
        if (strncmp(url, "/clips", 6) == 0 || strcmp(url, "/") == 0 || bit == 0)
            return send_error(s, c, r, API_E_METHOD, "Allow", "GET, HEAD",
                              "only GET and HEAD are served here");
        return send_error(s, c, r, API_E_NOT_FOUND, NULL, NULL, "nothing at '%.200s'", url);
    }
    MHD_get_connection_values(c, MHD_GET_ARGUMENT_KIND, collect_param, r);
    if (r->too_many_params)
        return send_error(s, c, r, API_E_BAD_ARGUMENT, NULL, NULL,
                          "more than %d query parameters", MAX_QUERY_PARAMS);
    http_request in = {
        .method = bit == M_GET ? "GET" : method,
        .params = {params[0], params[1]},
        .query = {r->params, r->param_count},
        .if_none_match = MHD_lookup_connection_value(c, MHD_HEADER_KIND, MHD_HTTP_HEADER_IF_NONE_MATCH),
        .accept = MHD_lookup_connection_value(c, MHD_HEADER_KIND, "Accept"),
        .content_type = MHD_lookup_connection_value(c, MHD_HEADER_KIND, "Content-Type"),
        .authorization = MHD_lookup_connection_value(c, MHD_HEADER_KIND, "Authorization"),
        .body = r->body,
        .body_length = r->body_length,
    };
    http_response out;
    http_response_init(&out);
    run(&s->handlers, &in, &out);
    return send_response(s, c, r, &out);
}

/* ======================================================================
 * lifetime
 * ====================================================================== */

/* Each connection's request memory (libmicrohttpd's pool): the request
 * line and headers must fit in it (a header or URL of about 7.5 KB still
 * does, like nginx's 8 KB per line; more is 431 or 414). Bodies do not
 * live there: they stream through on_request into request.body. MHD 0.9.75
 * zeroes the whole pool after every keep-alive request, so its size is paid
 * on each one: 8 KB instead of the default 32 KB cut a cached frame from
 * 67.7k to 30.8k instructions. */
enum { REQUEST_MEMORY_BYTES = 8 * 1024 };

/* libmicrohttpd's own messages, marked as such. */
static void log_library(void *cls, const char *format, va_list args)
{
    (void)cls;
    fputs("bvhd: libmicrohttpd: ", stderr);
    vfprintf(stderr, format, args);
}

int http_start(const http_context *context, http_server **server_out, bvhd_error *err)
{
    *server_out = NULL;
    const config *cfg = context->cfg;
    bool ipv6;
    int fd = listen_socket(cfg->bind, cfg->port, &ipv6, err);
    if (fd < 0)
        return fd;
    http_server *s = calloc(1, sizeof *s);
    if (s == NULL) {
        close(fd);
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    }
    s->context = *context;
    s->handlers = (handler_context){
        .cfg = cfg, .clips = context->clips, .stats = context->stats, .ws_port = context->ws_port,
        .upload_lock = context->upload_lock,
        .extra_metrics = context->extra_metrics, .extra_metrics_cls = context->extra_metrics_cls,
        .web_root_real = context->web_root_real,
    };
    /* the headers queue() adds to every answer but the Origin's */
    const char *kept_headers[] = {"Server", "bvhd/" BVHD_VERSION,
                                  cfg->cors_origin_count > 0 ? "Vary" : NULL, "Origin", NULL};
    s->replies = http_reply_cache_new(kept_headers, &context->stats->http_kept_responses);
    if (s->replies == NULL || handler_context_init(&s->handlers)) {
        http_reply_cache_free(s->replies);
        close(fd);
        free(s);
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    }
    unsigned flags = MHD_USE_INTERNAL_POLLING_THREAD | MHD_USE_EPOLL | MHD_USE_ITC |
                     MHD_USE_ERROR_LOG | (ipv6 ? MHD_USE_IPv6 : 0);
    long cores = sysconf(_SC_NPROCESSORS_ONLN);
    unsigned threads = cfg->threads > 0 ? (unsigned)cfg->threads : (unsigned)(cores > 0 ? cores : 1);
    s->daemon = MHD_start_daemon(flags, 0, NULL, NULL, on_request, s,
                                 MHD_OPTION_EXTERNAL_LOGGER, log_library, NULL, /* first */
                                 MHD_OPTION_LISTEN_SOCKET, (MHD_socket)fd,
                                 MHD_OPTION_THREAD_POOL_SIZE, threads,
                                 MHD_OPTION_CONNECTION_TIMEOUT, (unsigned)cfg->connection_timeout_s,
                                 MHD_OPTION_NOTIFY_COMPLETED, on_completed, s,
                                 MHD_OPTION_CONNECTION_LIMIT, 4096U,
                                 MHD_OPTION_CONNECTION_MEMORY_LIMIT, (size_t)REQUEST_MEMORY_BYTES,
                                 MHD_OPTION_UNESCAPE_CALLBACK, unescape, NULL,
                                 MHD_OPTION_END);
    if (s->daemon == NULL) {
        /* not closing fd: MHD 0.9.75 closes it itself when it fails late */
        handler_context_fini(&s->handlers);
        http_reply_cache_free(s->replies);
        free(s);
        return bvhd_error_set(err, BVHD_E_IO, 0, 0, "cannot start the HTTP server on %s:%d",
                              cfg->bind, cfg->port);
    }
    s->port = listen_port(fd);
    *server_out = s;
    return 0;
}

int http_port(const http_server *server)
{
    return server->port;
}

void http_stop(http_server *s)
{
    if (s == NULL)
        return;
    /* refuse new connections now; close only after MHD_stop_daemon (MHD's rule) */
    MHD_socket listener = MHD_quiesce_daemon(s->daemon);
    if (listener != MHD_INVALID_SOCKET)
        shutdown(listener, SHUT_RDWR);
    for (int waited = 0; waited < 1000 && atomic_load(&s->in_flight) > 0; waited++) {
        struct timespec pause = {0, 10 * 1000 * 1000};
        nanosleep(&pause, NULL);
    }
    MHD_stop_daemon(s->daemon);
    if (listener != MHD_INVALID_SOCKET)
        close(listener);
    handler_context_fini(&s->handlers);
    http_reply_cache_free(s->replies);
    free(s);
}

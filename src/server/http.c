/* http.c - libmicrohttpd daemon, route table, handlers.
 *
 * Layers: request bookkeeping (per-connection context, body accumulation
 * with limits, access log and metrics on completion) → responses (JSON,
 * errors, cached frame text, files) → the route table → one handler per
 * route.
 */
#include "server/http.h"

#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <jansson.h>
#include <limits.h>
#include <math.h>
#include <microhttpd.h>
#include <netinet/in.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "api/encode.h"
#include "api/ik_options.h"
#include "api/ik_run.h"
#include "api/le_bytes.h"
#include "core/fk.h"
#include "core/number.h"
#include "core/sample.h"
#include "server/files.h"
#include "server/static_files.h"

struct http_server {
    http_context context;
    struct MHD_Daemon *daemon;
    int port;
    atomic_int in_flight;
    pthread_mutex_t upload_lock; /* one writer of clips_dir at a time */
};

/* ======================================================================
 * requests
 * ====================================================================== */

typedef struct {
    double start_us;
    metrics_route route;
    unsigned status;
    size_t bytes;
    char method[12];
    char path[256];
    char *body;
    size_t body_length, body_capacity, body_limit;
    bool overflow;
} request;

static double now_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e6 + ts.tv_nsec / 1e3;
}

/* Copy for the log, one field: printable ASCII, a space written as %20,
 * anything else as '?', truncated to fit. */
static void copy_printable(char *dst, size_t size, const char *src)
{
    size_t n = 0;
    for (size_t i = 0; src[i] && n + 4 < size; i++) {
        unsigned char c = (unsigned char)src[i];
        if (c == ' ') {
            memcpy(dst + n, "%20", 3);
            n += 3;
        } else {
            dst[n++] = (c > 0x20 && c < 0x7f) ? (char)c : '?';
        }
    }
    dst[n] = '\0';
}

static int hex_value(char c)
{
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

/* Percent-decode a URI or argument in place. An encoded NUL ("%00") must
 * not cut the string short, so it becomes DEL (0x7f), which no clip id or
 * static path accepts: the request then fails instead of meaning a shorter
 * path. */
static size_t unescape(void *cls, struct MHD_Connection *connection, char *text)
{
    (void)cls;
    (void)connection;
    char *out = text;
    for (const char *in = text; *in; in++) {
        int hi, lo;
        if (*in == '%' && (hi = hex_value(in[1])) >= 0 && (lo = hex_value(in[2])) >= 0) {
            int byte = hi * 16 + lo;
            *out++ = byte == 0 ? '\x7f' : (char)byte;
            in += 2;
        } else {
            *out++ = *in;
        }
    }
    *out = '\0';
    return (size_t)(out - text);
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
    if (server->context.cfg->access_log)
        fprintf(stderr, "%s %s %u %zu %.0fus\n", r->method, r->path, r->status, r->bytes, elapsed);
    free(r->body);
    free(r);
    *con_cls = NULL;
    atomic_fetch_sub(&server->in_flight, 1);
}

/* ======================================================================
 * responses
 * ====================================================================== */

static const char *request_origin(struct MHD_Connection *c)
{
    return MHD_lookup_connection_value(c, MHD_HEADER_KIND, "Origin");
}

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

static enum MHD_Result queue(http_server *s, struct MHD_Connection *c, request *r, unsigned status,
                             struct MHD_Response *response, size_t bytes)
{
    if (response == NULL) {
        /* out of memory building the response: the smallest answer */
        static const char text[] = "{\"error\":{\"code\":\"no_memory\",\"message\":\"out of memory\"}}";
        response = MHD_create_response_from_buffer(sizeof text - 1, (void *)text,
                                                   MHD_RESPMEM_PERSISTENT);
        if (response == NULL)
            return MHD_NO;
        MHD_add_response_header(response, "Content-Type", "application/json");
        status = MHD_HTTP_SERVICE_UNAVAILABLE;
        bytes = sizeof text - 1;
    }
    const char *origin = request_origin(c);
    if (s->context.cfg->cors_origin_count > 0) /* the answer depends on Origin */
        MHD_add_response_header(response, "Vary", "Origin");
    if (origin_allowed(s, origin))
        MHD_add_response_header(response, "Access-Control-Allow-Origin", origin);
    r->status = status;
    r->bytes = bytes;
    enum MHD_Result result = MHD_queue_response(c, status, response);
    MHD_destroy_response(response);
    return result;
}

static struct MHD_Response *text_response(char *text, size_t length, const char *content_type)
{
    struct MHD_Response *response =
        MHD_create_response_from_buffer_with_free_callback(length, text, free);
    if (response == NULL) {
        free(text);
        return NULL;
    }
    MHD_add_response_header(response, "Content-Type", content_type);
    return response;
}

/* `value` (whose reference this takes) as compact JSON in a new response,
 * its length in *length_out; NULL when out of memory. */
static struct MHD_Response *json_response(json_t *value, int precision, size_t *length_out)
{
    char *text = value ? json_dumps(value, JSON_COMPACT | JSON_REAL_PRECISION(precision)) : NULL;
    json_decref(value);
    *length_out = text ? strlen(text) : 0;
    return text ? text_response(text, *length_out, "application/json") : NULL;
}

static enum MHD_Result send_json(http_server *s, struct MHD_Connection *c, request *r,
                                 unsigned status, json_t *value, int precision)
{
    size_t length;
    struct MHD_Response *response = json_response(value, precision, &length);
    return queue(s, c, r, status, response, length);
}

/* {"error":{"code","message"[, "line"]}}, with one more header when
 * `header` is not NULL (WWW-Authenticate, Allow). */
static enum MHD_Result send_error_full(http_server *s, struct MHD_Connection *c, request *r,
                                       unsigned status, const char *code, int line,
                                       const char *header, const char *header_value,
                                       const char *format, ...)
    __attribute__((format(printf, 9, 10)));
static enum MHD_Result send_error_full(http_server *s, struct MHD_Connection *c, request *r,
                                       unsigned status, const char *code, int line,
                                       const char *header, const char *header_value,
                                       const char *format, ...)
{
    char message[512];
    va_list args;
    va_start(args, format);
    vsnprintf(message, sizeof message, format, args);
    va_end(args);
    /* messages may quote user input: keep them valid UTF-8 for jansson */
    for (char *p = message; *p; p++)
        if ((unsigned char)*p >= 0x80 || (unsigned char)*p < 0x20)
            *p = '?';
    size_t length;
    struct MHD_Response *response = json_response(api_error_new(code, message, line), 7, &length);
    if (response && header)
        MHD_add_response_header(response, header, header_value);
    return queue(s, c, r, status, response, length);
}

#define send_error_line(s, c, r, status, code, line, ...) \
    send_error_full(s, c, r, status, code, line, NULL, NULL, __VA_ARGS__)

#define send_error(s, c, r, status, code, ...) send_error_line(s, c, r, status, code, 0, __VA_ARGS__)

static enum MHD_Result send_code(http_server *s, struct MHD_Connection *c, request *r,
                                 const bvhd_error *err)
{
    unsigned status = (unsigned)bvhd_code_http_status(err->code);
    return send_error_line(s, c, r, status, bvhd_code_name(err->code), 0, "%s", err->message);
}

/* An empty-bodied response (204, 304). */
static enum MHD_Result send_empty(http_server *s, struct MHD_Connection *c, request *r,
                                  unsigned status, const char *etag)
{
    struct MHD_Response *response = MHD_create_response_from_buffer(0, (void *)"",
                                                                    MHD_RESPMEM_PERSISTENT);
    if (response && etag)
        MHD_add_response_header(response, "ETag", etag);
    return queue(s, c, r, status, response, 0);
}

/* Release the store entry that owns a cached frame text. */
static void release_entry(void *cls)
{
    store_entry_release(cls);
}

/* ======================================================================
 * parameters
 * ====================================================================== */

static const char *query(struct MHD_Connection *c, const char *name)
{
    return MHD_lookup_connection_value(c, MHD_GET_ARGUMENT_KIND, name);
}

static int parse_int_text(const char *text, long long lo, long long hi, long long *value)
{
    if (text == NULL || *text == '\0')
        return -1;
    char *end;
    errno = 0;
    long long v = strtoll(text, &end, 10);
    if (*end || errno || v < lo || v > hi)
        return -1;
    *value = v;
    return 0;
}

static int parse_bool_text(const char *text, bool *value)
{
    if (text == NULL)
        return -1;
    if (!strcmp(text, "1") || !strcmp(text, "true")) *value = true;
    else if (!strcmp(text, "0") || !strcmp(text, "false")) *value = false;
    else return -1;
    return 0;
}

/* "\"c<generation>\"" for everything derived from one published clip. */
/* A number unique to this run of the server, so an ETag from an earlier
 * run never matches a clip that changed meanwhile. */
static unsigned long run_nonce;

static void clip_etag(const store_entry *e, const char *suffix, char out[64])
{
    snprintf(out, 64, "\"%lx-c%lu-%s\"", run_nonce, e->generation, suffix);
}

static bool not_modified(struct MHD_Connection *c, const char *etag)
{
    const char *inm = MHD_lookup_connection_value(c, MHD_HEADER_KIND, MHD_HTTP_HEADER_IF_NONE_MATCH);
    return inm && (strcmp(inm, etag) == 0 || strcmp(inm, "*") == 0);
}

static enum MHD_Result send_json_etag(http_server *s, struct MHD_Connection *c, request *r,
                                      json_t *value, const char *etag)
{
    char *text = value ? json_dumps(value, JSON_COMPACT |
                                               JSON_REAL_PRECISION(s->context.cfg->json_precision))
                       : NULL;
    json_decref(value);
    if (text == NULL)
        return queue(s, c, r, 503, NULL, 0);
    size_t length = strlen(text);
    struct MHD_Response *response = text_response(text, length, "application/json");
    if (response)
        MHD_add_response_header(response, "ETag", etag);
    return queue(s, c, r, MHD_HTTP_OK, response, length);
}

/* ======================================================================
 * handlers
 * ====================================================================== */

/* A route's handler. For routes that name a clip (/clips/{id}/...), `e` is
 * the clip, looked up by the dispatcher (404 when it does not exist) and
 * released after the handler returns; otherwise NULL. */
typedef enum MHD_Result (*handler)(http_server *s, struct MHD_Connection *c, request *r,
                                   const char *method, char **params, store_entry *e);

static store_entry *lookup_clip(http_server *s, const char *id)
{
    return store_valid_id(id) ? store_get(s->context.clips, id) : NULL;
}

static enum MHD_Result unknown_clip(http_server *s, struct MHD_Connection *c, request *r,
                                    const char *id)
{
    return send_error(s, c, r, 404, "not_found", "no clip '%.128s'", id);
}

static enum MHD_Result h_clips(http_server *s, struct MHD_Connection *c, request *r,
                               const char *method, char **params, store_entry *no_clip)
{
    (void)no_clip;
    (void)method;
    (void)params;
    size_t count;
    store_entry **list = store_list(s->context.clips, &count);
    json_t *clips = json_array();
    for (size_t i = 0; i < count; i++) {
        const bvh_clip *clip = list[i]->clip;
        json_array_append_new(
            clips, json_pack("{s:s, s:i, s:f, s:f, s:f, s:i}", "id", list[i]->id, "frames",
                             clip->frame_count, "frame_time", clip->frame_time_s, "fps",
                             1.0 / clip->frame_time_s, "duration", sample_duration(clip), "joints",
                             clip->joint_count));
        store_entry_release(list[i]);
    }
    free(list);
    json_t *body = json_pack("{s:o, s:b}", "clips", clips, "uploads",
                             s->context.cfg->admin_token[0] != '\0');
    if (body && s->context.ws_port > 0)
        json_object_set_new(body, "stream",
                            json_pack("{s:i, s:s, s:s}", "port", s->context.ws_port, "path",
                                      "/stream", "protocol", "bvhd.v1"));
    return send_json(s, c, r, 200, body, s->context.cfg->json_precision);
}

static bool authorized(http_server *s, struct MHD_Connection *c, request *r, enum MHD_Result *out)
{
    const char *token = s->context.cfg->admin_token;
    if (token[0] == '\0') {
        *out = send_error(s, c, r, 403, "forbidden",
                          "uploads and deletes are disabled: no admin_token is configured");
        return false;
    }
    const char *header = MHD_lookup_connection_value(c, MHD_HEADER_KIND, "Authorization");
    size_t want = strlen(token);
    bool ok = false;
    if (header && strncasecmp(header, "Bearer ", 7) == 0) {
        const char *given = header + 7;
        size_t have = strlen(given);
        unsigned char diff = (unsigned char)(have != want);
        for (size_t i = 0; i < want; i++)
            diff |= (unsigned char)(token[i] ^ (i < have ? given[i] : 0));
        ok = diff == 0;
    }
    if (!ok) {
        *out = send_error_full(s, c, r, 401, "unauthorized", 0, "WWW-Authenticate", "Bearer",
                               "%s", header ? "the bearer token is not the admin token"
                                            : "missing 'Authorization: Bearer TOKEN'");
        return false;
    }
    return true;
}

static enum MHD_Result put_clip(http_server *s, struct MHD_Connection *c, request *r,
                                const char *id)
{
    enum MHD_Result out;
    if (!authorized(s, c, r, &out))
        return out;
    if (!store_valid_id(id))
        return send_error(s, c, r, 400, "bad_argument",
                          "clip id '%.128s' must be 1-128 characters of A-Z a-z 0-9 _ - . "
                          "and not start with '.'", id);
    const config *cfg = s->context.cfg;
    bvh_parse_options options = {.max_joints = cfg->max_joints, .max_depth = cfg->max_depth};
    bvh_clip *clip;
    bvhd_error err = {0};
    if (bvh_parse(r->body ? r->body : "", r->body_length, &options, &clip, &err))
        return send_error_line(s, c, r, 422, bvhd_code_name(err.code), err.line, "line %d: %s",
                               err.line, err.message);
    json_t *info = api_info_new(clip, id);
    char path[PATH_MAX];
    snprintf(path, sizeof path, "%s/%s.bvh", cfg->clips_dir, id);
    pthread_mutex_lock(&s->upload_lock);
    int written = files_write_atomic(path, r->body ? r->body : "", r->body_length);
    int saved_errno = errno;
    store_entry *entry = written == 0 ? store_entry_new(id, clip, cfg->json_precision) : NULL;
    if (entry) {
        store_publish(s->context.clips, entry);
        atomic_store(&s->context.stats->clips_loaded, (long)store_count(s->context.clips));
    }
    pthread_mutex_unlock(&s->upload_lock);
    if (written) {
        bvh_clip_free(clip);
        json_decref(info);
        fprintf(stderr, "bvhd: writing %s failed: %s\n", path, strerror(saved_errno));
        return send_error(s, c, r, 500, "io", "could not store the clip: %s", strerror(saved_errno));
    }
    if (entry == NULL) {
        json_decref(info);
        return queue(s, c, r, 503, NULL, 0);
    }
    fprintf(stderr, "bvhd: clip %s uploaded (%d joints, %d frames)\n", id,
            entry->clip->joint_count, entry->clip->frame_count);
    return send_json(s, c, r, 201, info, cfg->json_precision);
}

static enum MHD_Result delete_clip(http_server *s, struct MHD_Connection *c, request *r,
                                   const char *id)
{
    enum MHD_Result out;
    if (!authorized(s, c, r, &out))
        return out;
    if (!store_valid_id(id))
        return unknown_clip(s, c, r, id);
    pthread_mutex_lock(&s->upload_lock);
    int rc = store_remove(s->context.clips, id);
    if (rc == 0) {
        char path[PATH_MAX];
        snprintf(path, sizeof path, "%s/%s.bvh", s->context.cfg->clips_dir, id);
        if (unlink(path) && errno != ENOENT)
            fprintf(stderr, "bvhd: removing %s failed: %s\n", path, strerror(errno));
        atomic_store(&s->context.stats->clips_loaded, (long)store_count(s->context.clips));
    }
    pthread_mutex_unlock(&s->upload_lock);
    if (rc)
        return unknown_clip(s, c, r, id);
    fprintf(stderr, "bvhd: clip %s deleted\n", id);
    return send_empty(s, c, r, 204, NULL);
}

static enum MHD_Result h_clip(http_server *s, struct MHD_Connection *c, request *r,
                              const char *method, char **params, store_entry *e)
{
    if (strcmp(method, "PUT") == 0)
        return put_clip(s, c, r, params[0]);
    if (strcmp(method, "DELETE") == 0)
        return delete_clip(s, c, r, params[0]);
    char etag[64];
    clip_etag(e, "info", etag);
    return not_modified(c, etag) ? send_empty(s, c, r, 304, etag)
                                 : send_json_etag(s, c, r, api_info_new(e->clip, e->id), etag);
}

static enum MHD_Result h_frame(http_server *s, struct MHD_Connection *c, request *r,
                               const char *method, char **params, store_entry *e)
{
    (void)method;
    long long n;
    if (parse_int_text(params[1], 0, INT_MAX, &n) || n >= e->clip->frame_count)
        return send_error(s, c, r, 404, "not_found",
                          "no frame '%.32s' in clip '%s' (it has frames 0 to %d)", params[1], e->id,
                          e->clip->frame_count - 1);
    char etag[64];
    snprintf(etag, sizeof etag, "\"%lx-c%lu-f%lld\"", run_nonce, e->generation, n);
    if (not_modified(c, etag))
        return send_empty(s, c, r, 304, etag);
    size_t length;
    const char *text = store_frame_json(e, (int)n, &length);
    if (text == NULL)
        return queue(s, c, r, 503, NULL, 0);
    /* zero copy: the response holds its own reference to the entry until
     * it is sent */
    store_entry_retain(e);
    struct MHD_Response *response =
        MHD_create_response_from_buffer_with_free_callback_cls(length, (void *)text, release_entry, e);
    if (response == NULL) {
        store_entry_release(e);
        return queue(s, c, r, 503, NULL, 0);
    }
    MHD_add_response_header(response, "Content-Type", "application/json");
    MHD_add_response_header(response, "ETag", etag);
    return queue(s, c, r, 200, response, length);
}

static bool wants_binary(struct MHD_Connection *c)
{
    const char *accept = MHD_lookup_connection_value(c, MHD_HEADER_KIND, "Accept");
    return accept && strstr(accept, "application/octet-stream") != NULL;
}



static enum MHD_Result h_frames(http_server *s, struct MHD_Connection *c, request *r,
                                const char *method, char **params, store_entry *e)
{
    (void)params; /* the clip id is resolved into e */
    (void)method;
    const bvh_clip *clip = e->clip;
    long long from = 0, to = clip->frame_count, step = 1;
    const char *bad = NULL;
    if (query(c, "from") && parse_int_text(query(c, "from"), 0, clip->frame_count, &from))
        bad = "from";
    else if (query(c, "to") && parse_int_text(query(c, "to"), from, clip->frame_count, &to))
        bad = "to";
    else if (query(c, "step") && parse_int_text(query(c, "step"), 1, INT_MAX, &step))
        bad = "step";
    enum MHD_Result out;
    if (bad) {
        out = send_error(s, c, r, 400, "bad_argument",
                         "'%s' must be a whole number with 0 <= from <= to <= %d and step >= 1",
                         bad, clip->frame_count);
        return out;
    }
    long long count = to > from ? (to - from - 1) / step + 1 : 0;
    int limit = s->context.cfg->max_frames_per_request;
    if (count > limit) {
        out = send_error(s, c, r, 400, "limit",
                         "the range holds %lld frames, over the limit of %d per request "
                         "(max_frames_per_request); ask for a smaller range or a larger step",
                         count, limit);
        return out;
    }
    size_t joints = (size_t)clip->joint_count;
    if (wants_binary(c)) {
        /* header: "BVHF", version 1, frames, joints, first, step, frame_time
         * (float32), reserved; then float32 positions frames × joints × 3 */
        size_t length = 32 + (size_t)count * joints * 3 * 4;
        unsigned char *data = malloc(length);
        if (data == NULL) {
            return queue(s, c, r, 503, NULL, 0);
        }
        memcpy(data, "BVHF", 4);
        le_put_u32(data + 4, 1);
        le_put_u32(data + 8, (uint32_t)count);
        le_put_u32(data + 12, (uint32_t)joints);
        le_put_u32(data + 16, (uint32_t)from);
        le_put_u32(data + 20, (uint32_t)step);
        le_put_f32(data + 24, clip->frame_time_s);
        le_put_u32(data + 28, 0);
        unsigned char *p = data + 32;
        for (long long k = 0; k < count; k++) {
            const double *pos = e->positions + (size_t)(from + k * step) * joints * 3;
            for (size_t i = 0; i < joints * 3; i++, p += 4)
                le_put_f32(p, pos[i]);
        }
        return queue(s, c, r, 200, text_response((char *)data, length, "application/octet-stream"),
                     length);
    }
    /* {"frames":[FRAME,...]} from the cached FRAME texts (each encoded by
     * jansson); only the list punctuation is added here */
    size_t total = 16;
    const char **texts = malloc(((size_t)count + 1) * sizeof *texts);
    size_t *lengths = malloc(((size_t)count + 1) * sizeof *lengths);
    for (long long k = 0; texts && lengths && k < count; k++) {
        texts[k] = store_frame_json(e, (int)(from + k * step), &lengths[k]);
        if (texts[k] == NULL) {
            free(texts);
            texts = NULL;
            break;
        }
        total += lengths[k] + 1;
    }
    char *body = texts && lengths ? malloc(total) : NULL;
    if (body == NULL) {
        free(texts);
        free(lengths);
        return queue(s, c, r, 503, NULL, 0);
    }
    size_t at = 0;
    memcpy(body, "{\"frames\":[", 11);
    at = 11;
    for (long long k = 0; k < count; k++) {
        if (k)
            body[at++] = ',';
        memcpy(body + at, texts[k], lengths[k]);
        at += lengths[k];
    }
    memcpy(body + at, "]}", 2);
    at += 2;
    free(texts);
    free(lengths);
    return queue(s, c, r, 200, text_response(body, at, "application/json"), at);
}

static enum MHD_Result h_pose(http_server *s, struct MHD_Connection *c, request *r,
                              const char *method, char **params, store_entry *e)
{
    (void)params; /* the clip id is resolved into e */
    (void)method;
    const char *t_text = query(c, "t");
    double t;
    bool loop = false;
    enum MHD_Result out;
    if (t_text == NULL || number_parse(t_text, t_text + strlen(t_text), &t) != t_text + strlen(t_text) ||
        !isfinite(t) || t_text[0] == '\0') {
        out = send_error(s, c, r, 400, "bad_argument",
                         "'t' must be a finite number of seconds, for example ?t=1.25");
    } else if (query(c, "loop") && parse_bool_text(query(c, "loop"), &loop)) {
        out = send_error(s, c, r, 400, "bad_argument", "'loop' must be 1, 0, true or false");
    } else if (e->clip->frame_count == 0) {
        out = send_error(s, c, r, 404, "not_found", "clip '%s' has no frames", e->id);
    } else {
        size_t joints = (size_t)e->clip->joint_count;
        double *buffer = malloc(joints * 14 * sizeof *buffer);
        if (buffer == NULL) {
            out = queue(s, c, r, 503, NULL, 0);
        } else {
            double position;
            sample_pose(e->clip, t, loop, buffer, buffer + joints * 4, &position);
            fk_pose(e->clip, buffer, buffer + joints * 4, buffer + joints * 7, buffer + joints * 10);
            json_t *frame = api_frame_new(e->clip, (int)floor(position),
                                          position * e->clip->frame_time_s, buffer + joints * 7,
                                          buffer + joints * 10);
            free(buffer);
            out = send_json(s, c, r, 200, frame, s->context.cfg->json_precision);
        }
    }
    return out;
}

static enum MHD_Result h_rest(http_server *s, struct MHD_Connection *c, request *r,
                              const char *method, char **params, store_entry *e)
{
    (void)params; /* the clip id is resolved into e */
    (void)method;
    char etag[64];
    clip_etag(e, "rest", etag);
    enum MHD_Result out =
        not_modified(c, etag)
            ? send_empty(s, c, r, 304, etag)
            : send_json_etag(s, c, r,
                             api_frame_new(e->clip, -1, 0.0, e->rest_positions, e->rest_orientations),
                             etag);
    return out;
}

static enum MHD_Result h_bvh(http_server *s, struct MHD_Connection *c, request *r,
                             const char *method, char **params, store_entry *e)
{
    (void)params; /* the clip id is resolved into e */
    (void)method;
    char *text;
    size_t length;
    bvhd_error err = {0};
    int rc = bvh_write(e->clip, &text, &length, &err);
    char disposition[200];
    snprintf(disposition, sizeof disposition, "attachment; filename=\"%s.bvh\"", e->id);
    if (rc)
        return send_code(s, c, r, &err);
    struct MHD_Response *response = text_response(text, length, "text/plain; charset=utf-8");
    if (response)
        MHD_add_response_header(response, "Content-Disposition", disposition);
    return queue(s, c, r, 200, response, length);
}

/* ---- POST /ik --------------------------------------------------------- */


enum { IK_MAX_LIMITS = 64 };

static enum MHD_Result h_ik(http_server *s, struct MHD_Connection *c, request *r,
                            const char *method, char **params, store_entry *no_clip)
{
    (void)no_clip;
    (void)method;
    (void)params;
    const char *type = MHD_lookup_connection_value(c, MHD_HEADER_KIND, "Content-Type");
    if (type == NULL || strncmp(type, "application/json", 16) != 0 ||
        (type[16] != '\0' && type[16] != ';' && type[16] != ' '))
        return send_error(s, c, r, 415, "unsupported_media_type",
                          "POST /ik takes 'Content-Type: application/json'");
    json_error_t jerr;
    json_t *body = json_loadb(r->body ? r->body : "", r->body_length, JSON_REJECT_DUPLICATES, &jerr);
    if (body == NULL)
        return send_error_line(s, c, r, 400, "bad_json", jerr.line,
                               "malformed JSON at line %d, column %d: %s", jerr.line, jerr.column,
                               jerr.text);
    enum MHD_Result out;
    static const char *const known[] = {"clip", "frame", "t", "loop", "rest", "channels", "start",
                                        "end", "target", "solver", "iterations", "tolerance",
                                        "damping", "pole", "limits"};
    const char *key;
    json_t *value;
    json_object_foreach(body, key, value) {
        bool ok = false;
        for (size_t i = 0; i < sizeof known / sizeof known[0]; i++)
            ok |= strcmp(key, known[i]) == 0;
        if (!ok) {
            out = send_error(s, c, r, 400, "bad_argument", "unknown field '%.64s'", key);
            json_decref(body);
            return out;
        }
    }
    if (!json_is_object(body)) {
        json_decref(body);
        return send_error(s, c, r, 400, "bad_argument", "the body must be a JSON object");
    }
#define FAIL(...)                                                         \
    do {                                                                  \
        out = send_error(s, c, r, 400, "bad_argument", __VA_ARGS__);      \
        goto done;                                                        \
    } while (0)
    store_entry *e = NULL;
    double *channels = NULL;
    ik_limit limits[IK_MAX_LIMITS];
    ik_request req = {0};
    json_t *clip_id = json_object_get(body, "clip");
    if (!json_is_string(clip_id))
        FAIL("'clip' must be a clip id string");
    e = lookup_clip(s, json_string_value(clip_id));
    if (e == NULL) {
        out = unknown_clip(s, c, r, json_string_value(clip_id));
        goto done;
    }
    const bvh_clip *clip = e->clip;
    json_t *frame = json_object_get(body, "frame"), *t = json_object_get(body, "t"),
           *rest = json_object_get(body, "rest"), *ch = json_object_get(body, "channels");
    int sources = (frame != NULL) + (t != NULL) + (rest != NULL) + (ch != NULL);
    if (sources > 1)
        FAIL("give at most one of 'frame', 't', 'rest' and 'channels'");
    if (frame) {
        if (!json_is_integer(frame))
            FAIL("'frame' must be an integer");
        json_int_t n = json_integer_value(frame);
        if (n < 0 || n >= clip->frame_count) {
            out = send_error(s, c, r, 404, "not_found", "no frame %lld in clip '%s' (frames 0 to %d)",
                             (long long)n, e->id, clip->frame_count - 1);
            goto done;
        }
        req.source = IK_POSE_FRAME;
        req.frame = (int)n;
    } else if (t) {
        if (!json_is_number(t) || !isfinite(json_number_value(t)))
            FAIL("'t' must be a number of seconds");
        req.source = IK_POSE_TIME;
        req.time_s = json_number_value(t);
        json_t *loop = json_object_get(body, "loop");
        if (loop && !json_is_boolean(loop))
            FAIL("'loop' must be true or false");
        req.loop = json_is_true(loop);
    } else if (rest) {
        if (!json_is_true(rest))
            FAIL("'rest' must be true when given");
        req.source = IK_POSE_REST;
    } else if (ch) {
        if (!json_is_array(ch) || json_array_size(ch) != (size_t)clip->channel_count)
            FAIL("'channels' must be an array of %d numbers (one MOTION row of clip '%s')",
                 clip->channel_count, e->id);
        channels = malloc(((size_t)clip->channel_count + 1) * sizeof *channels);
        if (channels == NULL) {
            out = queue(s, c, r, 503, NULL, 0);
            goto done;
        }
        for (int i = 0; i < clip->channel_count; i++) {
            json_t *v = json_array_get(ch, (size_t)i);
            if (!json_is_number(v) || !isfinite(json_number_value(v)))
                FAIL("'channels'[%d] must be a finite number", i);
            channels[i] = json_number_value(v);
        }
        req.source = IK_POSE_CHANNELS;
        req.channels = channels;
    } else {
        req.source = clip->frame_count > 0 ? IK_POSE_FRAME : IK_POSE_REST;
        req.frame = 0;
    }
    json_t *start = json_object_get(body, "start"), *end = json_object_get(body, "end");
    if (!json_is_string(start) || !json_is_string(end))
        FAIL("'start' and 'end' must be joint names");
    req.start = json_string_value(start);
    req.end = json_string_value(end);
    if (api_json_point(json_object_get(body, "target"), req.target))
        FAIL("'target' must be [x, y, z] of finite numbers");
    char problem[160];
    if (api_ik_options_read(body, &req.options, problem, sizeof problem))
        FAIL("%s", problem);
    json_t *limit_list = json_object_get(body, "limits");
    if (limit_list) {
        if (!json_is_array(limit_list) || json_array_size(limit_list) > IK_MAX_LIMITS)
            FAIL("'limits' must be an array of at most %d objects", IK_MAX_LIMITS);
        size_t i;
        json_t *item;
        json_array_foreach(limit_list, i, item) {
            ik_limit *l = &limits[i];
            memset(l, 0, sizeof *l);
            json_t *joint = json_object_get(item, "joint");
            l->joint = json_is_string(joint) ? bvh_find_joint(clip, json_string_value(joint)) : -1;
            if (l->joint < 0)
                FAIL("'limits'[%zu].joint must name a joint of the clip", i);
            json_t *max_angle = json_object_get(item, "max_angle");
            if (max_angle) {
                if (!json_is_number(max_angle) || !(json_number_value(max_angle) > 0))
                    FAIL("'limits'[%zu].max_angle must be a positive number of degrees", i);
                l->max_angle_deg = json_number_value(max_angle);
            }
            json_t *lo = json_object_get(item, "euler_min"), *hi = json_object_get(item, "euler_max");
            if (lo || hi) {
                if (api_json_point(lo, l->euler_min_deg) || api_json_point(hi, l->euler_max_deg))
                    FAIL("'limits'[%zu] needs both euler_min and euler_max as [a, b, c] degrees", i);
                l->has_euler_range = true;
            }
        }
        req.options.limits = limits;
        req.options.limit_count = (int)json_array_size(limit_list);
    }
    json_t *result;
    bvhd_error err = {0};
    if (ik_run(clip, &req, &result, NULL, &err)) {
        unsigned status = err.code == BVHD_E_NOT_FOUND ? 400 : (unsigned)bvhd_code_http_status(err.code);
        if (err.code == BVHD_E_RANGE)
            status = 404;
        out = send_error(s, c, r, status, bvhd_code_name(err.code), "%s", err.message);
        goto done;
    }
    json_object_set_new(result, "clip", json_string(e->id));
    out = send_json(s, c, r, 200, result, 12);
#undef FAIL
done:
    free(channels);
    store_entry_release(e);
    json_decref(body);
    return out;
}

/* ---- health, metrics, stream info ----------------------------------- */

static enum MHD_Result h_healthz(http_server *s, struct MHD_Connection *c, request *r,
                                 const char *method, char **params, store_entry *no_clip)
{
    (void)no_clip;
    (void)method;
    (void)params;
    return send_json(s, c, r, 200,
                     json_pack("{s:s, s:I}", "status", "ok",
                               "clips", (json_int_t)store_count(s->context.clips)),
                     7);
}

static enum MHD_Result h_metrics(http_server *s, struct MHD_Connection *c, request *r,
                                 const char *method, char **params, store_entry *no_clip)
{
    (void)no_clip;
    (void)method;
    (void)params;
    char *text = metrics_render(s->context.stats);
    if (text == NULL)
        return queue(s, c, r, 503, NULL, 0);
    size_t length = strlen(text);
    char *extra = s->context.extra_metrics ? s->context.extra_metrics(s->context.extra_metrics_cls)
                                           : NULL;
    if (extra) {
        size_t extra_length = strlen(extra);
        char *joined = realloc(text, length + extra_length + 1);
        if (joined) {
            memcpy(joined + length, extra, extra_length + 1);
            text = joined;
            length += extra_length;
        }
        free(extra);
    }
    return queue(s, c, r, 200, text_response(text, length, "text/plain; version=0.0.4; charset=utf-8"),
                 length);
}

static enum MHD_Result h_stream_info(http_server *s, struct MHD_Connection *c, request *r,
                                     const char *method, char **params, store_entry *no_clip)
{
    (void)no_clip;
    (void)method;
    (void)params;
    if (s->context.ws_port <= 0)
        return send_error(s, c, r, 404, "not_found", "this server has no stream");
    return send_json(s, c, r, 200,
                     json_pack("{s:i, s:s, s:s}", "port", s->context.ws_port, "path", "/stream",
                               "protocol", "bvhd.v1"),
                     7);
}

static enum MHD_Result h_static(http_server *s, struct MHD_Connection *c, request *r,
                                const char *url)
{
    static_file file;
    if (s->context.web_root_real == NULL || static_open(s->context.web_root_real, url, &file))
        return send_error(s, c, r, 404, "not_found", "nothing at '%.200s'", url);
    char last_modified[64];
    struct tm tm;
    gmtime_r(&file.mtime, &tm);
    strftime(last_modified, sizeof last_modified, "%a, %d %b %Y %H:%M:%S GMT", &tm);
    if (not_modified(c, file.etag)) {
        close(file.fd);
        return send_empty(s, c, r, 304, file.etag);
    }
    struct MHD_Response *response = MHD_create_response_from_fd((size_t)file.size, file.fd);
    if (response == NULL) {
        close(file.fd);
        return queue(s, c, r, 503, NULL, 0);
    }
    MHD_add_response_header(response, "Content-Type", file.mime_type);
    MHD_add_response_header(response, "ETag", file.etag);
    MHD_add_response_header(response, "Last-Modified", last_modified);
    MHD_add_response_header(response, "Cache-Control", "no-cache");
    MHD_add_response_header(response, "X-Content-Type-Options", "nosniff");
    return queue(s, c, r, 200, response, (size_t)file.size);
}

/* ======================================================================
 * the route table
 * ====================================================================== */

enum { M_GET = 1, M_PUT = 2, M_DELETE = 4, M_POST = 8 };

static const struct {
    const char *pattern; /* segments; "*" captures one */
    unsigned methods;
    const char *allow;
    metrics_route route;
    handler run;
    bool names_clip;     /* GET: the first capture is a clip id the handler reads */
} routes[] = {
    {"/clips", M_GET, "GET, HEAD", ROUTE_CLIPS, h_clips, false},
    {"/clips/*", M_GET | M_PUT | M_DELETE, "GET, HEAD, PUT, DELETE", ROUTE_CLIP, h_clip, true},
    {"/clips/*/frames", M_GET, "GET, HEAD", ROUTE_FRAMES, h_frames, true},
    {"/clips/*/frames/*", M_GET, "GET, HEAD", ROUTE_FRAME, h_frame, true},
    {"/clips/*/pose", M_GET, "GET, HEAD", ROUTE_POSE, h_pose, true},
    {"/clips/*/rest", M_GET, "GET, HEAD", ROUTE_REST, h_rest, true},
    {"/clips/*/bvh", M_GET, "GET, HEAD", ROUTE_BVH, h_bvh, true},
    {"/ik", M_POST, "POST", ROUTE_IK, h_ik, false},
    {"/healthz", M_GET, "GET, HEAD", ROUTE_HEALTHZ, h_healthz, false},
    {"/metrics", M_GET, "GET, HEAD", ROUTE_METRICS, h_metrics, false},
    {"/stream-info", M_GET, "GET, HEAD", ROUTE_STREAM_INFO, h_stream_info, false},
};

enum { MAX_SEGMENTS = 8, MAX_PARAMS = 2 };

/* Split "/a/b/c" in place into segments; -1 for empty segments or too many. */
static int split_path(char *path, char **segments, int max)
{
    if (path[0] != '/')
        return -1;
    char *p = path + 1;
    int n = 0;
    if (*p == '\0')
        return 0;
    for (;;) {
        if (n == max)
            return -1;
        segments[n++] = p;
        char *slash = strchr(p, '/');
        if (slash == NULL)
            break;
        *slash = '\0';
        p = slash + 1;
    }
    for (int i = 0; i < n; i++)
        if (segments[i][0] == '\0')
            return -1;
    return n;
}

/* Does a pattern such as "/clips/{*}/frames" (written with a bare star) match these segments? Captures each star. */
static bool match(const char *pattern, char **segments, int count, char **params)
{
    const char *p = pattern + 1;
    int captured = 0;
    for (int i = 0; i < count; i++) {
        if (*p == '\0')
            return false;
        const char *end = strchr(p, '/');
        size_t length = end ? (size_t)(end - p) : strlen(p);
        if (length == 1 && *p == '*') {
            if (captured < MAX_PARAMS)
                params[captured++] = segments[i];
        } else if (strlen(segments[i]) != length || strncmp(segments[i], p, length) != 0) {
            return false;
        }
        p += length;
        if (*p == '/')
            p++;
    }
    return *p == '\0';
}

static unsigned method_bit(const char *method)
{
    if (!strcmp(method, "GET") || !strcmp(method, "HEAD")) return M_GET;
    if (!strcmp(method, "PUT")) return M_PUT;
    if (!strcmp(method, "DELETE")) return M_DELETE;
    if (!strcmp(method, "POST")) return M_POST;
    return 0;
}

/* Route a request: returns the route index or -1 (static / not found);
 * params point into `scratch`. */
static int find_route(const char *url, char *scratch, size_t size, char **params)
{
    if (strlen(url) >= size)
        return -1;
    strcpy(scratch, url);
    char *segments[MAX_SEGMENTS];
    int count = split_path(scratch, segments, MAX_SEGMENTS);
    if (count < 0)
        return -1;
    for (size_t i = 0; i < sizeof routes / sizeof routes[0]; i++) {
        params[0] = params[1] = NULL;
        if (match(routes[i].pattern, segments, count, params))
            return (int)i;
    }
    return -1;
}

static long body_limit_for(const http_server *s, int route, const char *method)
{
    if (route >= 0 && routes[route].route == ROUTE_IK)
        return s->context.cfg->max_ik_body_bytes;
    if (route >= 0 && routes[route].route == ROUTE_CLIP && strcmp(method, "PUT") == 0)
        return s->context.cfg->max_upload_bytes;
    return 4096; /* other requests carry no body worth reading */
}

static enum MHD_Result on_request(void *cls, struct MHD_Connection *c, const char *url,
                                  const char *method, const char *version,
                                  const char *upload_data, size_t *upload_data_size,
                                  void **con_cls)
{
    (void)version;
    http_server *s = cls;
    char scratch[1024];
    char *params[MAX_PARAMS] = {NULL, NULL};
    request *r = *con_cls;
    if (r == NULL) {
        r = calloc(1, sizeof *r);
        if (r == NULL)
            return MHD_NO;
        atomic_fetch_add(&s->in_flight, 1);
        r->start_us = now_us();
        r->route = ROUTE_OTHER;
        copy_printable(r->method, sizeof r->method, method);
        copy_printable(r->path, sizeof r->path, url);
        *con_cls = r;
        int route = find_route(url, scratch, sizeof scratch, params);
        r->route = route >= 0 ? routes[route].route : ROUTE_STATIC;
        r->body_limit = (size_t)body_limit_for(s, route, method);
        const char *length_text = MHD_lookup_connection_value(c, MHD_HEADER_KIND, "Content-Length");
        long long declared;
        if (length_text && parse_int_text(length_text, 0, LLONG_MAX, &declared) == 0 &&
            (unsigned long long)declared > r->body_limit) {
            return send_error(s, c, r, 413, "too_large",
                              "the body is %lld bytes, over the limit of %zu for this route",
                              declared, r->body_limit);
        }
        return MHD_YES;
    }
    if (*upload_data_size > 0) {
        if (!r->overflow) {
            if (r->body_length + *upload_data_size > r->body_limit) {
                r->overflow = true;
            } else {
                if (r->body_length + *upload_data_size + 1 > r->body_capacity) {
                    size_t capacity = r->body_capacity ? r->body_capacity : 4096;
                    while (capacity < r->body_length + *upload_data_size + 1)
                        capacity *= 2;
                    char *grown = realloc(r->body, capacity);
                    if (grown == NULL)
                        return MHD_NO;
                    r->body = grown;
                    r->body_capacity = capacity;
                }
                memcpy(r->body + r->body_length, upload_data, *upload_data_size);
                r->body_length += *upload_data_size;
                r->body[r->body_length] = '\0';
            }
        }
        *upload_data_size = 0;
        return MHD_YES;
    }
    if (r->overflow)
        return send_error(s, c, r, 413, "too_large", "the body is over the limit of %zu bytes",
                          r->body_limit);
    int route = find_route(url, scratch, sizeof scratch, params);
    if (strcmp(method, "OPTIONS") == 0) {
        struct MHD_Response *response =
            MHD_create_response_from_buffer(0, (void *)"", MHD_RESPMEM_PERSISTENT);
        if (response) {
            MHD_add_response_header(response, "Allow",
                                    route >= 0 ? routes[route].allow : "GET, HEAD");
            if (origin_allowed(s, request_origin(c))) {
                MHD_add_response_header(response, "Access-Control-Allow-Methods",
                                        route >= 0 ? routes[route].allow : "GET, HEAD");
                MHD_add_response_header(response, "Access-Control-Allow-Headers",
                                        "Authorization, Content-Type");
                MHD_add_response_header(response, "Access-Control-Max-Age", "600");
            }
        }
        return queue(s, c, r, 204, response, 0);
    }
    unsigned bit = method_bit(method);
    if (route < 0) {
        if (bit == M_GET)
            return h_static(s, c, r, url);
        if (strncmp(url, "/clips", 6) == 0 || strcmp(url, "/") == 0 || bit == 0)
            return send_error_full(s, c, r, 405, "method_not_allowed", 0, "Allow", "GET, HEAD",
                                   "only GET and HEAD are served here");
        return send_error(s, c, r, 404, "not_found", "nothing at '%.200s'", url);
    }
    if (!(routes[route].methods & bit))
        return send_error_full(s, c, r, 405, "method_not_allowed", 0, "Allow",
                               routes[route].allow, "%.11s is not allowed here; allowed: %s",
                               method, routes[route].allow);
    store_entry *e = NULL;
    if (routes[route].names_clip && bit == M_GET) {
        e = lookup_clip(s, params[0]);
        if (e == NULL)
            return unknown_clip(s, c, r, params[0]);
    }
    enum MHD_Result out = routes[route].run(s, c, r, method, params, e);
    store_entry_release(e);
    return out;
}

/* ======================================================================
 * lifetime
 * ====================================================================== */

int http_start(const http_context *context, http_server **server_out, bvhd_error *err)
{
    *server_out = NULL;
    http_server *s = calloc(1, sizeof *s);
    if (s == NULL)
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    s->context = *context;
    pthread_mutex_init(&s->upload_lock, NULL);
    if (run_nonce == 0) {
        struct timespec ts;
        clock_gettime(CLOCK_REALTIME, &ts);
        run_nonce = ((unsigned long)ts.tv_sec * 1000003UL) ^ (unsigned long)ts.tv_nsec ^
                    ((unsigned long)getpid() << 16);
    }
    const config *cfg = context->cfg;
    struct sockaddr_storage address;
    memset(&address, 0, sizeof address);
    unsigned flags = MHD_USE_INTERNAL_POLLING_THREAD | MHD_USE_EPOLL | MHD_USE_ITC |
                     MHD_USE_ERROR_LOG;
    struct sockaddr_in *v4 = (struct sockaddr_in *)&address;
    struct sockaddr_in6 *v6 = (struct sockaddr_in6 *)&address;
    const char *bind_address = strcmp(cfg->bind, "localhost") == 0 ? "127.0.0.1" : cfg->bind;
    if (inet_pton(AF_INET, bind_address, &v4->sin_addr) == 1) {
        v4->sin_family = AF_INET;
        v4->sin_port = htons((uint16_t)cfg->port);
    } else if (inet_pton(AF_INET6, bind_address, &v6->sin6_addr) == 1) {
        v6->sin6_family = AF_INET6;
        v6->sin6_port = htons((uint16_t)cfg->port);
        flags |= MHD_USE_IPv6;
    } else {
        free(s);
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0,
                              "config key 'bind': '%s' is not an IPv4 or IPv6 address (or localhost)",
                              cfg->bind);
    }
    long cores = sysconf(_SC_NPROCESSORS_ONLN);
    unsigned threads = cfg->threads > 0 ? (unsigned)cfg->threads : (unsigned)(cores > 0 ? cores : 1);
    s->daemon = MHD_start_daemon(flags, (uint16_t)cfg->port, NULL, NULL, on_request, s,
                                 MHD_OPTION_SOCK_ADDR, (struct sockaddr *)&address,
                                 MHD_OPTION_THREAD_POOL_SIZE, threads,
                                 MHD_OPTION_CONNECTION_TIMEOUT, (unsigned)cfg->connection_timeout_s,
                                 MHD_OPTION_NOTIFY_COMPLETED, on_completed, s,
                                 MHD_OPTION_CONNECTION_LIMIT, 4096U,
                                 MHD_OPTION_UNESCAPE_CALLBACK, unescape, NULL,
                                 MHD_OPTION_END);
    if (s->daemon == NULL) {
        pthread_mutex_destroy(&s->upload_lock);
        free(s);
        return bvhd_error_set(err, BVHD_E_IO, 0, 0, "cannot listen on %s port %d (in use?)",
                              cfg->bind, cfg->port);
    }
    const union MHD_DaemonInfo *info = MHD_get_daemon_info(s->daemon, MHD_DAEMON_INFO_BIND_PORT);
    s->port = info ? info->port : cfg->port;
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
    MHD_socket listener = MHD_quiesce_daemon(s->daemon);
    if (listener != MHD_INVALID_SOCKET)
        close(listener);
    for (int waited = 0; waited < 1000 && atomic_load(&s->in_flight) > 0; waited++) {
        struct timespec pause = {0, 10 * 1000 * 1000};
        nanosleep(&pause, NULL);
    }
    MHD_stop_daemon(s->daemon);
    pthread_mutex_destroy(&s->upload_lock);
    free(s);
}

/* handlers.c - the HTTP API's handlers, free of any HTTP library.
 *
 * Layers: responses (errors, JSON, ETags) → the clip a route names →
 * one handler per route, in the order of the route table.
 */
#include "server/handlers.h"

#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <time.h>
#include <unistd.h>

#include "api/encode.h"
#include "api/gltf.h"
#include "api/ik_run.h"
#include "api/jsonw.h"
#include "api/le_bytes.h"
#include "api/wire.h"
#include "core/fk.h"
#include "core/retarget.h"
#include "core/sample.h"
#include "server/files.h"
#include "server/static_files.h"

/* ======================================================================
 * responses
 * ====================================================================== */

int handler_context_init(handler_context *ctx)
{
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    /* unique to this run, so an ETag of an earlier run never matches */
    ctx->etag_nonce = ((unsigned long)ts.tv_sec * 1000003UL) ^ (unsigned long)ts.tv_nsec ^
                      ((unsigned long)getpid() << 16);
    json_t *no_memory = api_error_new(api_code_name(API_E_NO_MEMORY), "out of memory", 0);
    ctx->no_memory = no_memory ? json_dumps(no_memory, JSON_COMPACT) : NULL;
    json_decref(no_memory);
    ctx->no_memory_length = ctx->no_memory ? strlen(ctx->no_memory) : 0;
    return ctx->no_memory ? 0 : -1;
}

void handler_context_fini(handler_context *ctx)
{
    free(ctx->no_memory);
    ctx->no_memory = NULL;
}

api_code http_fail(http_response *response, api_code code, const char *format, ...)
{
    va_list args;
    va_start(args, format);
    api_vfail(&response->error, code, format, args);
    va_end(args);
    response->code = response->error.code;
    return code;
}

static void fail_core(http_response *response, const bvhd_error *err)
{
    response->code = api_fail_core(&response->error, err);
}

void http_response_init(http_response *response)
{
    memset(response, 0, sizeof *response);
    response->fd = -1;
}

void http_add_header(http_response *response, const char *name, const char *format, ...)
{
    if (response->header_count == HTTP_MAX_HEADERS)
        return;
    response->headers[response->header_count].name = name;
    va_list args;
    va_start(args, format);
    vsnprintf(response->headers[response->header_count].value,
              sizeof response->headers[0].value, format, args);
    va_end(args);
    response->header_count++;
}

void http_response_fini(http_response *response)
{
    if (response->fd >= 0)
        close(response->fd);
    response->fd = -1;
    json_decref(response->json);
    response->json = NULL;
    free(response->bytes);
    response->bytes = NULL;
    frame_text_release(response->shared_owner);
    response->shared_owner = NULL;
    response->shared = NULL;
}

static void reply_json(const handler_context *ctx, http_response *response, api_code code,
                       json_t *value)
{
    if (value == NULL) {
        http_fail(response, API_E_NO_MEMORY, "out of memory");
        return;
    }
    response->code = code;
    response->json = value;
    response->json_precision = ctx->cfg->json_precision;
}

static void reply_bytes(http_response *response, char *bytes, size_t length,
                        const char *content_type)
{
    if (bytes == NULL) {
        http_fail(response, API_E_NO_MEMORY, "out of memory");
        return;
    }
    response->code = API_OK;
    response->bytes = bytes;
    response->length = length;
    response->content_type = content_type;
}

/* `"<nonce>-c<generation>-<suffix>"`: the ETag of everything derived from
 * one published clip. True (and the response set to not_modified) when the
 * request's If-None-Match already names it. */
/* Digits of `value` in `base` (10 or 16, lower case) at `at`; returns the end. */
static char *put_digits(char *at, unsigned long value, unsigned base)
{
    char digits[24];
    int count = 0;
    do {
        digits[count++] = "0123456789abcdef"[value % base];
        value /= base;
    } while (value);
    while (count)
        *at++ = digits[--count];
    return at;
}

/* The ETag "NONCE-cGENERATION-SUFFIX" (what "\"%lx-c%lu-%s\"" prints, for
 * a suffix of up to 20 bytes: longer ones are cut) into response->etag. */
static void put_etag(const handler_context *ctx, const store_entry *e, const char *suffix,
                     http_response *response)
{
    char *at = response->etag; /* 64 bytes: 1 + 16 + 2 + 20 + 1 + 20 + 2 fit */
    *at++ = '"';
    at = put_digits(at, ctx->etag_nonce, 16);
    *at++ = '-';
    *at++ = 'c';
    at = put_digits(at, e->generation, 10);
    *at++ = '-';
    for (int i = 0; suffix[i] && i < 20; i++)
        *at++ = suffix[i];
    *at++ = '"';
    *at = '\0';
}

static bool etag_matches(const handler_context *ctx, const http_request *request,
                         const store_entry *e, const char *suffix, http_response *response)
{
    put_etag(ctx, e, suffix, response);
    const char *inm = request->if_none_match;
    if (inm && (strcmp(inm, response->etag) == 0 || strcmp(inm, "*") == 0)) {
        response->code = API_NOT_MODIFIED;
        return true;
    }
    return false;
}

/* Routes that take no query parameters refuse any (the decoder's error). */
static bool no_params(const http_request *request, http_response *response)
{
    if (api_decode_no_params(&request->query, &response->error) == API_OK)
        return true;
    response->code = response->error.code;
    return false;
}

/* ======================================================================
 * the clip a route names
 * ====================================================================== */

/* A new reference to the clip `id`, or NULL with not_found in response. */
static store_entry *named_clip(const handler_context *ctx, const char *id,
                               http_response *response)
{
    store_entry *e = id && store_valid_id(id) ? store_get(ctx->clips, id) : NULL;
    if (e == NULL)
        http_fail(response, API_E_NOT_FOUND, "no clip '%.128s'", id ? id : "");
    return e;
}

/* After a query decoder ran (`decoded`: its result, err its error): the
 * clip the route names, or NULL with the error in response. */
static store_entry *decoded_clip(const handler_context *ctx, const http_request *request,
                                 int decoded, const api_error *err, http_response *response)
{
    if (decoded) {
        http_fail(response, err->code, "%s", err->message);
        return NULL;
    }
    return named_clip(ctx, request->params[0], response);
}

/* ======================================================================
 * handlers
 * ====================================================================== */

json_t *http_stream_info_new(int ws_port, const char *public_url)
{
    return json_pack("{s:i, s:s, s:s, s:o}", "port", ws_port, "path", "/stream", "protocol", "bvhd.v1",
                     "url", public_url && public_url[0] ? json_string(public_url) : json_null());
}

void h_clips(const handler_context *ctx, const http_request *request, http_response *response)
{
    if (!no_params(request, response))
        return;
    size_t count;
    store_entry **list = store_list(ctx->clips, &count);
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
    json_t *body = json_pack("{s:o, s:b}", "clips", clips, "uploads", ctx->cfg->admin_token[0] != '\0');
    if (body && ctx->ws_port > 0)
        json_object_set_new(body, "stream",
                            http_stream_info_new(ctx->ws_port, ctx->cfg->public_stream_url));
    reply_json(ctx, response, API_OK, body);
}

/* True when the request carries the admin token; else unauthorized or forbidden. */
static bool authorized(const handler_context *ctx, const http_request *request,
                       http_response *response)
{
    const char *token = ctx->cfg->admin_token;
    if (token[0] == '\0') {
        http_fail(response, API_E_FORBIDDEN,
                  "uploads and deletes are disabled: no admin_token is configured");
        return false;
    }
    const char *header = request->authorization;
    size_t want = strlen(token);
    bool ok = false;
    if (header && strncasecmp(header, "Bearer ", 7) == 0) {
        const char *given = header + 7;
        size_t have = strlen(given);
        /* every byte of the token's buffer, whatever the token's length or
         * the guess: the time tells neither how much of the guess matched
         * nor how long the token is; no early exit (volatile) */
        volatile unsigned char diff = (unsigned char)(have != want);
        for (size_t i = 0; i < sizeof ctx->cfg->admin_token; i++)
            diff |= (unsigned char)((i < want ? token[i] : 0) ^ (i < have ? given[i] : 0));
        ok = diff == 0;
    }
    if (!ok) {
        http_fail(response, API_E_UNAUTHORIZED, "%s",
                  header ? "the bearer token is not the admin token"
                         : "missing 'Authorization: Bearer TOKEN'");
        http_add_header(response, "WWW-Authenticate", "Bearer");
        return false;
    }
    return true;
}

/* A new clip's id is valid, else bad_argument in response. */
static bool valid_new_id(const char *id, http_response *response)
{
    if (store_valid_id(id))
        return true;
    http_fail(response, API_E_BAD_ARGUMENT,
              "clip id '%.128s' must be 1-128 characters of A-Z a-z 0-9 _ - . and not "
              "start with '.'", id);
    return false;
}

/* Store a new clip under `id`: `text` (its BVH, `length` bytes) written to
 * clips_dir atomically, then the clip (taken: freed here on failure)
 * published, replacing any clip of that id; answers created with its info
 * object, or insufficient_storage / io / no_memory. `how` names the act in the log ("uploaded"). */
static void store_clip(const handler_context *ctx, const char *id, bvh_clip *clip,
                       const char *text, size_t length, const char *how,
                       http_response *response)
{
    const config *cfg = ctx->cfg;
    json_t *info = api_info_new(clip, id);
    store_entry *entry = store_entry_new(id, clip, cfg->json_precision); /* takes the clip */
    if (entry == NULL || info == NULL) {
        store_entry_release(entry);
        json_decref(info);
        http_fail(response, API_E_NO_MEMORY, "out of memory storing the clip");
        return;
    }
    /* once published, the entry is the store's: another request may
     * replace or delete it at once, so nothing reads it after that */
    int joints = entry->clip->joint_count, frames = entry->clip->frame_count;
    char path[PATH_MAX];
    snprintf(path, sizeof path, "%s/%s.bvh", cfg->clips_dir, id);
    /* the lock orders this upload with the clips watcher's publishing
     * (server/library.h); the entry carries the identity of the file it
     * wrote, so the watcher does not load it again */
    pthread_mutex_lock(ctx->upload_lock);
    int written = files_write_atomic_identity(path, text, length, &entry->source);
    int saved_errno = errno;
    int published = written == 0 ? store_publish(ctx->clips, entry) : -1;
    if (published == 0)
        atomic_store(&ctx->stats->clips_loaded, (long)store_count(ctx->clips));
    pthread_mutex_unlock(ctx->upload_lock);
    if (written) {
        store_entry_release(entry);
        json_decref(info);
        fprintf(stderr, "bvhd: writing %s failed: %s\n", path, strerror(saved_errno));
        bool full = saved_errno == ENOSPC || saved_errno == EDQUOT || saved_errno == EFBIG;
        http_fail(response, full ? API_E_NO_SPACE : API_E_IO,
                  "could not store the clip: %s (the clip served under this id, if any, stays)",
                  strerror(saved_errno));
        return;
    }
    if (published) {
        /* the file is written but the server does not serve it: say so;
         * the clips watcher's next look serves it */
        store_entry_release(entry);
        json_decref(info);
        http_fail(response, API_E_NO_MEMORY,
                  "out of memory publishing clip '%s': it is saved in clips_dir but not served "
                  "until the clips watcher loads it (its next look or rescan)", id);
        return;
    }
    fprintf(stderr, "bvhd: clip %s %s (%d joints, %d frames)\n", id, how, joints, frames);
    reply_json(ctx, response, API_CREATED, info);
}

static void put_clip(const handler_context *ctx, const http_request *request,
                     http_response *response)
{
    const char *id = request->params[0];
    if (!valid_new_id(id, response))
        return;
    const config *cfg = ctx->cfg;
    bvh_parse_options options = {.max_joints = cfg->max_joints, .max_depth = cfg->max_depth};
    bvh_clip *clip;
    bvhd_error err = {0};
    const char *body = request->body ? request->body : "";
    if (bvh_parse(body, request->body_length, &options, &clip, &err)) {
        http_fail(response, api_code_from_core(err.code), "line %d: %s", err.line, err.message);
        response->error.line = err.line;
        return;
    }
    store_clip(ctx, id, clip, body, request->body_length, "uploaded", response);
}

static void delete_clip(const handler_context *ctx, const http_request *request,
                        http_response *response)
{
    const char *id = request->params[0];
    if (!store_valid_id(id)) {
        http_fail(response, API_E_NOT_FOUND, "no clip '%.128s'", id);
        return;
    }
    pthread_mutex_lock(ctx->upload_lock);
    int rc = store_remove(ctx->clips, id);
    if (rc == 0) {
        char path[PATH_MAX];
        snprintf(path, sizeof path, "%s/%s.bvh", ctx->cfg->clips_dir, id);
        if (unlink(path) && errno != ENOENT)
            fprintf(stderr, "bvhd: removing %s failed: %s\n", path, strerror(errno));
        atomic_store(&ctx->stats->clips_loaded, (long)store_count(ctx->clips));
    }
    pthread_mutex_unlock(ctx->upload_lock);
    if (rc) {
        http_fail(response, API_E_NOT_FOUND, "no clip '%.128s'", id);
        return;
    }
    fprintf(stderr, "bvhd: clip %s deleted\n", id);
    response->code = API_NO_CONTENT;
}

/* For an id "S.glb" (a valid id, so S is one too): true, with S in stem. */
static bool glb_stem(const char *id, char *stem, size_t size)
{
    size_t length = id && store_valid_id(id) ? strlen(id) : 0;
    if (length <= 4 || length - 4 >= size || strcmp(id + length - 4, ".glb") != 0)
        return false;
    memcpy(stem, id, length - 4);
    stem[length - 4] = '\0';
    return true;
}

/* GET /clips/{stem}.glb when no clip has the id "{stem}.glb": the clip
 * `stem` as binary glTF in clip units (api/gltf.h), built per request. */
static void clip_glb(const handler_context *ctx, const http_request *request, const char *stem,
                     http_response *response)
{
    store_entry *e = store_get(ctx->clips, stem);
    if (e == NULL) {
        http_fail(response, API_E_NOT_FOUND, "no clip '%.128s.glb' nor '%.128s' to export",
                  stem, stem);
        return;
    }
    if (!etag_matches(ctx, request, e, "glb", response)) {
        gltf_options options = {.container = GLTF_BINARY, .units = GLTF_UNITS_CLIP,
                                .name = e->id};
        unsigned char *data;
        size_t length;
        bvhd_error core = {0};
        if (gltf_write(e->clip, &options, &data, &length, &core)) {
            fail_core(response, &core);
        } else {
            reply_bytes(response, (char *)data, length, "model/gltf-binary");
            http_add_header(response, "Content-Disposition", "attachment; filename=\"%s.glb\"",
                            e->id);
        }
    }
    store_entry_release(e);
}

void h_clip(const handler_context *ctx, const http_request *request, http_response *response)
{
    bool writes = strcmp(request->method, "PUT") == 0 || strcmp(request->method, "DELETE") == 0;
    /* who may write is checked before anything else about a write */
    if ((writes && !authorized(ctx, request, response)) || !no_params(request, response))
        return;
    if (strcmp(request->method, "PUT") == 0) {
        put_clip(ctx, request, response);
        return;
    }
    if (strcmp(request->method, "DELETE") == 0) {
        delete_clip(ctx, request, response);
        return;
    }
    const char *id = request->params[0];
    char stem[160];
    if (glb_stem(id, stem, sizeof stem)) {
        store_entry *clip = store_get(ctx->clips, id);
        if (clip == NULL) { /* GET /clips/{stem}.glb */
            clip_glb(ctx, request, stem, response);
            return;
        }
        store_entry_release(clip);
    }
    store_entry *e = named_clip(ctx, id, response);
    if (e == NULL)
        return;
    if (!etag_matches(ctx, request, e, "info", response))
        reply_json(ctx, response, API_OK, api_info_new(e->clip, e->id));
    store_entry_release(e);
}

void h_frame(const handler_context *ctx, const http_request *request, http_response *response)
{
    if (!no_params(request, response))
        return;
    store_entry *e = named_clip(ctx, request->params[0], response);
    if (e == NULL)
        return;
    const char *text = request->params[1];
    char *end;
    errno = 0;
    long n = text && *text >= '0' && *text <= '9' ? strtol(text, &end, 10) : -1;
    if (n < 0 || *end || errno || n >= e->clip->frame_count) {
        http_fail(response, API_E_NOT_FOUND, "no frame '%.32s' in clip '%s' (it has frames 0 to %d)",
                  text ? text : "", e->id, e->clip->frame_count - 1);
        store_entry_release(e);
        return;
    }
    char suffix[24] = "f";
    *put_digits(suffix + 1, (unsigned long)n, 10) = '\0';
    if (etag_matches(ctx, request, e, suffix, response)) {
        store_entry_release(e);
        return;
    }
    frame_text *frame = store_frame_text(e, (int)n);
    store_entry_release(e);
    if (frame == NULL) {
        http_fail(response, API_E_NO_MEMORY, "out of memory");
        return;
    }
    /* zero copy: the response holds a reference to the text, which the
     * frame cache may evict meanwhile */
    response->code = API_OK;
    response->shared = frame->data;
    response->shared_owner = frame;
    response->length = frame->length;
    response->content_type = "application/json";
}

static bool wants_binary(const http_request *request)
{
    return request->accept && strstr(request->accept, "application/octet-stream") != NULL;
}

/* The BVHF body (api/wire.h) of `count` frames from, from + step, ...
 * (inside the clip), FK computed one frame at a time into a small buffer:
 * the header as wire_bvhf writes it, the positions as wire_f32 writes
 * them. A new buffer of *length_out bytes, or NULL when out of memory. */
static char *bvhf_body(const store_entry *e, int from, int step, int count, size_t *length_out)
{
    const bvh_clip *clip = e->clip;
    size_t joints = (size_t)clip->joint_count;
    size_t length = wire_bvhf_size((size_t)count, joints);
    unsigned char *data = length ? malloc(length) : NULL;
    double *pose = malloc((joints ? joints : 1) * 7 * sizeof *pose);
    bool ok = data && pose;
    /* the header of an empty range, then its frame count: the layout is
     * wire.h's (u32 frames at byte 8) */
    ok = ok && wire_bvhf(clip, NULL, from, step, 0, data, WIRE_HEADER_BYTES) == WIRE_HEADER_BYTES;
    if (ok)
        le_put_u32(data + 8, (uint32_t)count);
    /* float32 FK of the whole range (what `bvhd fk --format f32` writes),
     * else the double FK one frame at a time, rounded */
    float *fast = ok && count > 0 ? malloc((size_t)count * joints * 3 * sizeof *fast) : NULL;
    int end = from + (count - 1) * step + 1;
    if (fast && fk_frames_f32(clip, from, end, step, fast, NULL) == count) {
        unsigned char *at = data + WIRE_HEADER_BYTES;
        for (size_t i = 0; i < (size_t)count * joints * 3; i++)
            le_put_f32(at + 4 * i, fast[i]);
    } else {
        for (int k = 0; ok && k < count; k++) {
            ok = store_entry_pose(e, from + k * step, pose, pose + joints * 3) == 0;
            unsigned char *at = data + WIRE_HEADER_BYTES + (size_t)k * joints * 12;
            ok = ok && wire_f32(pose, joints * 3, at, joints * 12) == joints * 12;
        }
    }
    free(fast);
    free(pose);
    if (!ok) {
        free(data);
        return NULL;
    }
    *length_out = length;
    return (char *)data;
}

void h_frames(const handler_context *ctx, const http_request *request, http_response *response)
{
    frames_request range;
    api_error err = {0};
    store_entry *e = decoded_clip(ctx, request, api_decode_frames(&request->query, &range, &err),
                                  &err, response);
    if (e == NULL)
        return;
    const bvh_clip *clip = e->clip;
    long long to = range.to < 0 ? clip->frame_count : range.to;
    if (range.from > clip->frame_count || to > clip->frame_count) {
        http_fail(response, API_E_BAD_ARGUMENT,
                  "?%s: past the end of clip '%s': it has %d frames, so 0 <= from <= to <= %d",
                  range.from > clip->frame_count ? "from" : "to", e->id, clip->frame_count,
                  clip->frame_count);
        store_entry_release(e);
        return;
    }
    long long count = to > range.from ? (to - range.from - 1) / range.step + 1 : 0;
    int limit = ctx->cfg->max_frames_per_request;
    if (count > limit) {
        http_fail(response, API_E_LIMIT,
                  "the range holds %lld frames, over the limit of %d per request "
                  "(max_frames_per_request); ask for a smaller range or a larger step",
                  count, limit);
        store_entry_release(e);
        return;
    }
    size_t length = 0;
    if (wants_binary(request)) {
        char *body = bvhf_body(e, (int)range.from, (int)range.step, (int)count, &length);
        reply_bytes(response, body, length, "application/octet-stream");
    } else {
        char *body = store_frames_json(e, (int)range.from, (int)range.step, (int)count, &length);
        reply_bytes(response, body, length, "application/json");
    }
    store_entry_release(e);
}

void h_pose(const handler_context *ctx, const http_request *request, http_response *response)
{
    pose_request pose;
    api_error err = {0};
    store_entry *e = decoded_clip(ctx, request, api_decode_pose(&request->query, &pose, &err),
                                  &err, response);
    if (e == NULL)
        return;
    const bvh_clip *clip = e->clip;
    if (clip->frame_count == 0) {
        http_fail(response, API_E_OUT_OF_RANGE, "clip '%s' has no frames", e->id);
        store_entry_release(e);
        return;
    }
    size_t joints = (size_t)clip->joint_count;
    double *buffer = malloc(joints * 14 * sizeof *buffer);
    if (buffer == NULL) {
        http_fail(response, API_E_NO_MEMORY, "out of memory");
    } else {
        double position;
        sample_pose(clip, pose.t, pose.loop, buffer, buffer + joints * 4, &position);
        fk_pose(clip, buffer, buffer + joints * 4, buffer + joints * 7, buffer + joints * 10);
        reply_json(ctx, response, API_OK,
                   api_frame_new(clip, (int)floor(position), position * clip->frame_time_s,
                                 buffer + joints * 7, buffer + joints * 10));
        free(buffer);
    }
    store_entry_release(e);
}

void h_rest(const handler_context *ctx, const http_request *request, http_response *response)
{
    if (!no_params(request, response))
        return;
    store_entry *e = named_clip(ctx, request->params[0], response);
    if (e == NULL)
        return;
    if (!etag_matches(ctx, request, e, "rest", response))
        reply_json(ctx, response, API_OK,
                   api_frame_new(e->clip, -1, 0.0, e->rest_positions, e->rest_orientations));
    store_entry_release(e);
}

void h_bvh(const handler_context *ctx, const http_request *request, http_response *response)
{
    (void)ctx;
    if (!no_params(request, response))
        return;
    store_entry *e = named_clip(ctx, request->params[0], response);
    if (e == NULL)
        return;
    char *text;
    size_t length;
    bvhd_error core = {0};
    if (bvh_write(e->clip, &text, &length, &core)) {
        fail_core(response, &core);
    } else {
        reply_bytes(response, text, length, "text/plain; charset=utf-8");
        http_add_header(response, "Content-Disposition", "attachment; filename=\"%s.bvh\"", e->id);
    }
    store_entry_release(e);
}

/* Content-Type: application/json, with or without parameters. */
static bool is_json_type(const char *type)
{
    return type && strncasecmp(type, "application/json", 16) == 0 &&
           (type[16] == '\0' || type[16] == ';' || type[16] == ' ');
}

void h_retarget(const handler_context *ctx, const http_request *request, http_response *response)
{
    /* who may write is checked before anything else about a write */
    if (!authorized(ctx, request, response) || !no_params(request, response))
        return;
    if (!is_json_type(request->content_type)) {
        http_fail(response, API_E_MEDIA_TYPE,
                  "POST /clips/{id}/retarget takes 'Content-Type: application/json'");
        return;
    }
    retarget_request wanted;
    if (api_decode_retarget(request->body, request->body_length, &wanted, &response->error)) {
        response->code = response->error.code;
        return;
    }
    if (!valid_new_id(wanted.id, response))
        return;
    store_entry *source = named_clip(ctx, request->params[0], response);
    store_entry *target = source ? named_clip(ctx, wanted.onto, response) : NULL;
    if (target) {
        bvh_clip *result = NULL;
        bvhd_error core = {0};
        char *text = NULL;
        size_t length = 0;
        int rc = retarget_new(source->clip, NULL, 0, target->clip, NULL, 0, &result, NULL, &core);
        if (!rc)
            rc = bvh_write(result, &text, &length, &core);
        if (rc) {
            bvh_clip_free(result);
            if (rc == BVHD_E_NOMEM)
                fail_core(response, &core);
            else /* not humanoid, no facing, no frames: the request's clips */
                http_fail(response, API_E_BAD_ARGUMENT, "retargeting '%s' onto '%s': %s",
                          source->id, target->id, core.message);
        } else {
            store_clip(ctx, wanted.id, result, text, length, "retargeted", response);
        }
        free(text);
    }
    store_entry_release(target);
    store_entry_release(source);
}

void h_ik(const handler_context *ctx, const http_request *request, http_response *response)
{
    if (!no_params(request, response))
        return;
    if (!is_json_type(request->content_type)) {
        http_fail(response, API_E_MEDIA_TYPE, "POST /ik takes 'Content-Type: application/json'");
        return;
    }
    ik_http_request ik;
    if (api_decode_ik(request->body, request->body_length, &ik, &response->error)) {
        response->code = response->error.code;
        return;
    }
    store_entry *e = named_clip(ctx, ik.clip, response);
    if (e == NULL) {
        api_ik_http_request_fini(&ik);
        return;
    }
    const bvh_clip *clip = e->clip;
    if (ik.ik.source == IK_POSE_FRAME && ik.ik.frame < 0) { /* no pose given */
        ik.ik.source = clip->frame_count > 0 ? IK_POSE_FRAME : IK_POSE_REST;
        ik.ik.frame = 0;
    }
    ik_solution solution;
    bvhd_error core = {0};
    if (ik.ik.source == IK_POSE_CHANNELS && ik.channel_count != clip->channel_count) {
        http_fail(response, API_E_BAD_ARGUMENT,
                  "$.channels: must be %d numbers (one MOTION row of clip '%s'), not %d",
                  clip->channel_count, e->id, ik.channel_count);
    } else {
        /* most numbers are the starting frame's: their values and texts
         * come from the entry's IK cache when that frame was asked for
         * recently (the channel row and the result's text) */
        ik_frame_texts *texts = ik.ik.source == IK_POSE_FRAME
                                    ? ik_clip_cache_frame_texts(e->ik, ik.ik.frame, 12)
                                    : NULL;
        if (ik_run_solve_cached_from(e->ik, &ik.ik, texts, &solution, &core)) {
            fail_core(response, &core);
        } else {
            /* the result object written straight to text, 12 digits (the
             * bytes json_dumps of ik_run's object with "clip" appended gave) */
            jsonw w;
            jsonw_init_growing(&w, 1024 + (size_t)clip->joint_count * 160, 12);
            api_ik_result_write_pose(&w, &solution, e->id, ik_frame_texts_get(texts));
            ik_solution_fini(&solution);
            size_t length = 0;
            char *text = jsonw_take(&w, &length);
            reply_bytes(response, text, length, "application/json");
        }
        ik_frame_texts_release(texts);
    }
    api_ik_http_request_fini(&ik);
    store_entry_release(e);
}

void h_healthz(const handler_context *ctx, const http_request *request, http_response *response)
{
    if (!no_params(request, response))
        return;
    reply_json(ctx, response, API_OK,
               json_pack("{s:s, s:I}", "status", "ok", "clips",
                         (json_int_t)store_count(ctx->clips)));
}

void h_metrics(const handler_context *ctx, const http_request *request, http_response *response)
{
    if (!no_params(request, response))
        return;
    char *text = metrics_render(ctx->stats);
    if (text == NULL) {
        http_fail(response, API_E_NO_MEMORY, "out of memory");
        return;
    }
    size_t length = strlen(text);
    frame_cache_stats cache;
    store_frame_cache_stats(ctx->clips, &cache);
    metrics_cache counters = {cache.hits, cache.misses, cache.evictions, cache.bytes,
                              cache.limit_bytes, cache.texts};
    char *parts[2] = {metrics_render_cache(&counters),
                      ctx->extra_metrics ? ctx->extra_metrics(ctx->extra_metrics_cls) : NULL};
    for (int i = 0; i < 2; i++) {
        char *extra = parts[i];
        if (extra == NULL)
            continue;
        size_t extra_length = strlen(extra);
        char *joined = realloc(text, length + extra_length + 1);
        if (joined) {
            memcpy(joined + length, extra, extra_length + 1);
            text = joined;
            length += extra_length;
        }
        free(extra);
    }
    reply_bytes(response, text, length, "text/plain; version=0.0.4; charset=utf-8");
}

void h_stream_info(const handler_context *ctx, const http_request *request,
                   http_response *response)
{
    if (!no_params(request, response))
        return;
    if (ctx->ws_port <= 0) {
        http_fail(response, API_E_NOT_FOUND, "this server has no stream");
        return;
    }
    reply_json(ctx, response, API_OK, http_stream_info_new(ctx->ws_port, ctx->cfg->public_stream_url));
}

void h_static(const handler_context *ctx, const http_request *request, http_response *response)
{
    const char *path = request->params[0];
    static_file file;
    if (ctx->web_root_real == NULL || static_open(ctx->web_root_real, path, &file)) {
        http_fail(response, API_E_NOT_FOUND, "nothing at '%.200s'", path);
        return;
    }
    snprintf(response->etag, sizeof response->etag, "%s", file.etag);
    const char *inm = request->if_none_match;
    if (inm && (strcmp(inm, file.etag) == 0 || strcmp(inm, "*") == 0)) {
        close(file.fd);
        response->code = API_NOT_MODIFIED;
        return;
    }
    char last_modified[64];
    struct tm tm;
    gmtime_r(&file.mtime, &tm);
    strftime(last_modified, sizeof last_modified, "%a, %d %b %Y %H:%M:%S GMT", &tm);
    response->code = API_OK;
    response->fd = file.fd;
    response->length = (size_t)file.size;
    response->content_type = file.mime_type;
    http_add_header(response, "Last-Modified", "%s", last_modified);
    http_add_header(response, "Cache-Control", "no-cache");
    http_add_header(response, "X-Content-Type-Options", "nosniff");
}

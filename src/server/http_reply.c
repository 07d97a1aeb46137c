/* http_reply.c - MHD responses of http_responses; frame responses kept for
 * reuse (http_reply.h). */
#include "server/http_reply.h"

#include <pthread.h>
#include <stdatomic.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "api/encode.h"

/* ======================================================================
 * one response
 * ====================================================================== */

static void release_shared(void *cls)
{
    frame_text_release(cls);
}

struct MHD_Response *http_reply_new(http_response *out, size_t *length_out)
{
    struct MHD_Response *response = NULL;
    const char *content_type = out->content_type;
    *length_out = 0;
    if (out->code >= API_FIRST_ERROR) {
        json_decref(out->json);
        out->json = api_error_new(api_code_name(out->code), out->error.message, out->error.line);
        out->json_precision = 7;
    }
    if (out->json) {
        char *text = json_dumps(out->json, JSON_COMPACT | JSON_REAL_PRECISION(out->json_precision));
        if (text) {
            *length_out = strlen(text);
            response = MHD_create_response_from_buffer_with_free_callback(*length_out, text, free);
            if (response == NULL)
                free(text);
        }
        content_type = "application/json";
    } else if (out->bytes) {
        response = MHD_create_response_from_buffer_with_free_callback(out->length, out->bytes, free);
        if (response)
            out->bytes = NULL;
        *length_out = out->length;
    } else if (out->shared) {
        response = MHD_create_response_from_buffer_with_free_callback_cls(
            out->length, (void *)out->shared, release_shared, out->shared_owner);
        if (response)
            out->shared_owner = NULL; /* the response holds the reference now */
        *length_out = out->length;
    } else if (out->fd >= 0) {
        response = MHD_create_response_from_fd(out->length, out->fd);
        if (response)
            out->fd = -1; /* closed by libmicrohttpd */
        *length_out = out->length;
    } else {
        response = MHD_create_response_from_buffer(0, (void *)"", MHD_RESPMEM_PERSISTENT);
    }
    if (response && content_type)
        MHD_add_response_header(response, "Content-Type", content_type);
    if (response && out->etag[0])
        MHD_add_response_header(response, "ETag", out->etag);
    for (int i = 0; response && i < out->header_count; i++)
        MHD_add_response_header(response, out->headers[i].name, out->headers[i].value);
    return response;
}

/* ======================================================================
 * kept frame responses
 * ====================================================================== */

enum { MAX_KEPT_HEADERS = 4, WAYS = 4, SETS = HTTP_REPLY_SLOTS / WAYS };

typedef struct {
    const frame_text *text;   /* the kept response's text, or NULL */
    const char *content_type; /* compared by address: handlers pass literals */
    char etag[64];
    size_t length;
    unsigned long used;            /* the set's clock when last queued */
    struct MHD_Response *response; /* one reference, the slot's */
} slot;

/* A text goes to one set (from its address) and to any of its ways: the
 * least recently used one gives way. */
typedef struct {
    pthread_mutex_t lock;
    unsigned long clock;
    slot ways[WAYS];
    /* responses answered once, not kept yet: the keys of their ETags (an
     * address would not do: a text freed by the frame cache's evictions
     * leaves its address to the next one, which then looked answered) */
    uint64_t seen[WAYS];
    int seen_next;
} set;

struct http_reply_cache {
    atomic_long *kept; /* the slots holding a response, or NULL */
    const char *headers[2 * MAX_KEPT_HEADERS + 1];
    set sets[SETS];
};

http_reply_cache *http_reply_cache_new(const char *const *headers, atomic_long *kept)
{
    http_reply_cache *cache = calloc(1, sizeof *cache);
    if (cache == NULL)
        return NULL;
    cache->kept = kept;
    for (int i = 0; headers[i] && headers[i + 1] && i < 2 * MAX_KEPT_HEADERS; i += 2) {
        cache->headers[i] = headers[i];
        cache->headers[i + 1] = headers[i + 1];
    }
    for (int i = 0; i < SETS; i++)
        pthread_mutex_init(&cache->sets[i].lock, NULL);
    return cache;
}

void http_reply_cache_free(http_reply_cache *cache)
{
    if (cache == NULL)
        return;
    for (int i = 0; i < SETS; i++) {
        for (int w = 0; w < WAYS; w++)
            if (cache->sets[i].ways[w].response) {
                MHD_destroy_response(cache->sets[i].ways[w].response);
                if (cache->kept)
                    atomic_fetch_sub_explicit(cache->kept, 1, memory_order_relaxed);
            }
        pthread_mutex_destroy(&cache->sets[i].lock);
    }
    free(cache);
}

bool http_reply_reusable(const http_response *out)
{
    return out->code == API_OK && out->shared && out->shared_owner && !out->json &&
           !out->bytes && out->fd < 0 && out->header_count == 0 && out->etag[0] &&
           out->length <= HTTP_REPLY_MAX_BYTES;
}

/* A response's key: FNV-1a of its ETag (unique per frame of a clip's
 * generation) and content type, never 0. */
static uint64_t key_of(const http_response *out)
{
    uint64_t key = 0xcbf29ce484222325ull;
    for (const char *c = out->etag; *c; c++)
        key = (key ^ (unsigned char)*c) * 0x100000001b3ull;
    key ^= (uint64_t)(uintptr_t)out->content_type;
    key *= 0x9E3779B97F4A7C15ull;
    return key ? key : 1;
}

bool http_reply_queue_kept(http_reply_cache *cache, struct MHD_Connection *connection,
                           http_response *out, enum MHD_Result *result, size_t *length_out)
{
    frame_text *text = out->shared_owner;
    uint64_t key = key_of(out);
    set *group = &cache->sets[(key >> 40) % SETS];
    if (pthread_mutex_trylock(&group->lock))
        return false;
    slot *s = NULL, *oldest = &group->ways[0];
    for (int w = 0; w < WAYS && s == NULL; w++) {
        slot *way = &group->ways[w];
        if (way->response && way->text == text && way->content_type == out->content_type &&
            strcmp(way->etag, out->etag) == 0)
            s = way;
        else if (way->used < oldest->used)
            oldest = way;
    }
    bool kept = s != NULL;
    if (!kept) {
        /* kept from its second answer on: a walk over many texts, each
         * answered once, pins none of them */
        bool again = false;
        for (int w = 0; w < WAYS; w++)
            if (group->seen[w] == key) {
                group->seen[w] = 0;
                again = true;
            }
        if (!again) {
            group->seen[group->seen_next] = key;
            group->seen_next = (group->seen_next + 1) % WAYS;
            pthread_mutex_unlock(&group->lock);
            return false;
        }
        /* a new response, which takes out's reference to the text */
        size_t length;
        struct MHD_Response *built = http_reply_new(out, &length);
        if (built == NULL) {
            pthread_mutex_unlock(&group->lock);
            return false;
        }
        for (int i = 0; cache->headers[i]; i += 2)
            MHD_add_response_header(built, cache->headers[i], cache->headers[i + 1]);
        s = oldest;
        if (s->response)
            MHD_destroy_response(s->response); /* alive while still being sent */
        else if (cache->kept)
            atomic_fetch_add_explicit(cache->kept, 1, memory_order_relaxed);
        s->text = text;
        s->content_type = out->content_type;
        memcpy(s->etag, out->etag, sizeof s->etag);
        s->length = length;
        s->response = built;
    }
    s->used = ++group->clock;
    /* queued under the lock: the slot's reference keeps it alive until
     * MHD_queue_response has taken the connection's */
    *result = MHD_queue_response(connection, MHD_HTTP_OK, s->response);
    *length_out = s->length;
    pthread_mutex_unlock(&group->lock);
    if (kept) { /* the kept response holds its own reference */
        frame_text_release(out->shared_owner);
        out->shared_owner = NULL;
    }
    return true;
}

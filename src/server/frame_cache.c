/* frame_cache.c - a byte-bounded LRU of frame texts (see frame_cache.h).
 *
 * A chained hash table on (owner, generation, frame) and a doubly linked
 * list from most to least recently used, both under one mutex.
 *
 * Evicted texts go back to malloc, but the holes they leave among live
 * texts of other sizes (clips differ in joints, the HTTP threads allocate
 * from their own arenas) stay resident. So each time half the limit's
 * worth of texts has been evicted, the cache asks glibc to give the free
 * pages back (malloc_trim, outside the lock): a walk over every frame of the
 * 23 shared clips at frame_cache_mb 2 ends about 0.27 MB lower (2.43-2.55
 * MB above the loaded daemon instead of 2.74-2.78, three runs each).
 */
#include "server/frame_cache.h"

#include <pthread.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#ifdef __GLIBC__ /* defined by the headers above */
#include <malloc.h>
#endif

/* ---- texts ------------------------------------------------------------- */

frame_text *frame_text_new(size_t length)
{
    if (length > SIZE_MAX - sizeof(frame_text) - 1)
        return NULL;
    frame_text *text = malloc(sizeof *text + length + 1);
    if (text == NULL)
        return NULL;
    atomic_init(&text->references, 1);
    text->length = length;
    text->data[length] = '\0';
    return text;
}

frame_text *frame_text_resize(frame_text *text, size_t length)
{
    if (length > SIZE_MAX - sizeof(frame_text) - 1) {
        free(text);
        return NULL;
    }
    frame_text *resized = realloc(text, sizeof *text + length + 1);
    if (resized == NULL) {
        free(text);
        return NULL;
    }
    resized->length = length;
    resized->data[length] = '\0';
    return resized;
}

void frame_text_retain(frame_text *text)
{
    atomic_fetch_add_explicit(&text->references, 1, memory_order_relaxed);
}

void frame_text_release(frame_text *text)
{
    if (text && atomic_fetch_sub_explicit(&text->references, 1, memory_order_acq_rel) == 1)
        free(text);
}

/* ---- the cache ------------------------------------------------------------ */

typedef struct node {
    const void *owner;
    unsigned long generation;
    int frame;
    size_t hash;
    size_t cost;
    frame_text *text;
    struct node *chain;              /* next in the bucket */
    struct node *newer, *older;      /* the LRU list */
} node;

struct frame_cache {
    atomic_int references;
    pthread_mutex_t lock;
    node **buckets;
    size_t bucket_count;             /* a power of two, or 0 */
    node *newest, *oldest;
    frame_cache_stats stats;
    size_t evicted_since_trim;       /* bytes (cost) evicted since the last malloc_trim */
};

size_t frame_cache_cost(size_t length)
{
    return sizeof(node) + sizeof(frame_text) + length + 1;
}

static size_t key_hash(const void *owner, unsigned long generation, int frame)
{
    uint64_t h = (uint64_t)(uintptr_t)owner * 0x9e3779b97f4a7c15ULL;
    h ^= ((uint64_t)generation << 32) ^ (uint32_t)frame;
    h *= 0xbf58476d1ce4e5b9ULL;
    return (size_t)(h ^ (h >> 31));
}

frame_cache *frame_cache_new(size_t limit_bytes)
{
    frame_cache *cache = calloc(1, sizeof *cache);
    if (cache == NULL)
        return NULL;
    atomic_init(&cache->references, 1);
    pthread_mutex_init(&cache->lock, NULL);
    cache->stats.limit_bytes = limit_bytes;
    return cache;
}

void frame_cache_retain(frame_cache *cache)
{
    atomic_fetch_add_explicit(&cache->references, 1, memory_order_relaxed);
}

void frame_cache_release(frame_cache *cache)
{
    if (cache == NULL ||
        atomic_fetch_sub_explicit(&cache->references, 1, memory_order_acq_rel) != 1)
        return;
    for (node *n = cache->newest, *next; n; n = next) {
        next = n->older;
        frame_text_release(n->text);
        free(n);
    }
    free(cache->buckets);
    pthread_mutex_destroy(&cache->lock);
    free(cache);
}

static node **slot_of(frame_cache *cache, const void *owner, unsigned long generation, int frame,
                      size_t hash)
{
    node **at = &cache->buckets[hash & (cache->bucket_count - 1)];
    while (*at && !((*at)->owner == owner && (*at)->generation == generation &&
                    (*at)->frame == frame))
        at = &(*at)->chain;
    return at;
}

static void lru_unlink(frame_cache *cache, node *n)
{
    if (n->newer)
        n->newer->older = n->older;
    else
        cache->newest = n->older;
    if (n->older)
        n->older->newer = n->newer;
    else
        cache->oldest = n->newer;
    n->newer = n->older = NULL;
}

static void lru_push_newest(frame_cache *cache, node *n)
{
    n->older = cache->newest;
    n->newer = NULL;
    if (cache->newest)
        cache->newest->newer = n;
    else
        cache->oldest = n;
    cache->newest = n;
}

/* Take n out of the table and the list, and free it (under the lock). */
static void remove_node(frame_cache *cache, node *n)
{
    node **at = slot_of(cache, n->owner, n->generation, n->frame, n->hash);
    *at = n->chain;
    lru_unlink(cache, n);
    cache->stats.bytes -= n->cost;
    cache->stats.texts--;
    frame_text_release(n->text);
    free(n);
}

static void evict_to(frame_cache *cache, size_t limit)
{
    while (cache->oldest && cache->stats.bytes > limit) {
        cache->evicted_since_trim += cache->oldest->cost;
        remove_node(cache, cache->oldest);
        cache->stats.evictions++;
    }
}

/* Double the buckets when the table is fuller than one text per bucket;
 * on failure the table stays as it is (longer chains, still correct). */
static void maybe_grow(frame_cache *cache)
{
    if (cache->stats.texts < cache->bucket_count)
        return;
    size_t count = cache->bucket_count ? cache->bucket_count * 2 : 256;
    node **buckets = calloc(count, sizeof *buckets);
    if (buckets == NULL)
        return;
    for (size_t b = 0; b < cache->bucket_count; b++)
        for (node *n = cache->buckets[b], *next; n; n = next) {
            next = n->chain;
            n->chain = buckets[n->hash & (count - 1)];
            buckets[n->hash & (count - 1)] = n;
        }
    free(cache->buckets);
    cache->buckets = buckets;
    cache->bucket_count = count;
}

void frame_cache_set_limit(frame_cache *cache, size_t limit_bytes)
{
    pthread_mutex_lock(&cache->lock);
    cache->stats.limit_bytes = limit_bytes;
    evict_to(cache, limit_bytes);
    pthread_mutex_unlock(&cache->lock);
}

frame_text *frame_cache_get(frame_cache *cache, const void *owner, unsigned long generation,
                            int frame)
{
    frame_text *text = NULL;
    size_t hash = key_hash(owner, generation, frame);
    pthread_mutex_lock(&cache->lock);
    node *n = cache->bucket_count ? *slot_of(cache, owner, generation, frame, hash) : NULL;
    if (n) {
        lru_unlink(cache, n);
        lru_push_newest(cache, n);
        text = n->text;
        frame_text_retain(text);
        cache->stats.hits++;
    } else {
        cache->stats.misses++;
    }
    pthread_mutex_unlock(&cache->lock);
    return text;
}

frame_text *frame_cache_put(frame_cache *cache, const void *owner, unsigned long generation,
                            int frame, frame_text *text)
{
    size_t hash = key_hash(owner, generation, frame);
    size_t cost = frame_cache_cost(text->length);
    node *fresh = malloc(sizeof *fresh);
    pthread_mutex_lock(&cache->lock);
    node *present = cache->bucket_count ? *slot_of(cache, owner, generation, frame, hash) : NULL;
    frame_text *result = text;
    if (present) {
        result = present->text;     /* another thread put it first */
    } else if (fresh && cost <= cache->stats.limit_bytes) {
        evict_to(cache, cache->stats.limit_bytes - cost);
        maybe_grow(cache);
        if (cache->bucket_count) {
            *fresh = (node){.owner = owner, .generation = generation, .frame = frame,
                            .hash = hash, .cost = cost, .text = text};
            frame_text_retain(text);
            node **at = &cache->buckets[hash & (cache->bucket_count - 1)];
            fresh->chain = *at;
            *at = fresh;
            lru_push_newest(cache, fresh);
            cache->stats.bytes += cost;
            cache->stats.texts++;
            fresh = NULL;
        }
    }
    frame_text_retain(result);
    bool trim = cache->evicted_since_trim >= cache->stats.limit_bytes / 2;
    if (trim)
        cache->evicted_since_trim = 0;
    pthread_mutex_unlock(&cache->lock);
    free(fresh);
#ifdef __GLIBC__
    if (trim)
        malloc_trim(0); /* the holes evictions left (see the top of the file) */
#else
    (void)trim;
#endif
    return result;
}

void frame_cache_drop_owner(frame_cache *cache, const void *owner)
{
    pthread_mutex_lock(&cache->lock);
    for (node *n = cache->newest, *next; n; n = next) {
        next = n->older;
        if (n->owner == owner)
            remove_node(cache, n);
    }
    pthread_mutex_unlock(&cache->lock);
}

void frame_cache_stats_get(frame_cache *cache, frame_cache_stats *out)
{
    pthread_mutex_lock(&cache->lock);
    *out = cache->stats;
    pthread_mutex_unlock(&cache->lock);
}

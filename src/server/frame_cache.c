/* frame_cache.c - a byte-bounded LRU of frame texts (see frame_cache.h).
 *
 * A chained hash table on (owner, generation, frame) and a doubly linked
 * list from most to least recently used, both under one mutex.
 *
 * The texts live in blocks of one size (64 KiB, mapped on their own: a
 * block the cache lets go of goes back to the system whole), filled one
 * after the other (bump allocated); a text larger than a block gets a block
 * of its own. The cache charges whole blocks (and a node per text) against
 * its limit, so the limit bounds the memory it really holds. Malloc'd texts
 * of sizes varying with the clips left sub-page holes among the live ones
 * instead: a walk over every frame of the 23 shared clips at frame_cache_mb
 * 2 raised the RSS 2.51-2.67 MB for 2.10 MB accounted, and malloc_trim got
 * little of it back; in blocks it raises it 2.32-2.33 MB (2.05 MB of them
 * the cache's, the rest the walk's own, 0.22-0.40 MB at frame_cache_mb 0).
 *
 * Eviction stays in exact LRU order: it takes the least recently used text
 * out of its block (the block's live bytes drop; an empty block is freed).
 * A block left less than half live (its other texts evicted, its survivors
 * used again since) has its live texts copied into the newest block when
 * that has room, and is freed: blocks stay at least half full, and each
 * byte copied stands for at least one byte evicted before it.
 *
 * A text the cache handed out pins its block: the block has one reference
 * for the cache and one per text of it with references out of the cache,
 * so a block that HTTP responses still send from outlives its eviction.
 * When the cache lets go of a block so pinned, it gives the pages of its
 * unreferenced texts back (madvise), so a pinned text keeps its own pages
 * only, as a malloc'd one did.
 */
#include "server/frame_cache.h"

#include <pthread.h>
#include <stdalign.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <unistd.h>

#include "server/dlist.h"

/* Under AddressSanitizer blocks are malloc'd, so it sees every use after a
 * block's end as one. */
#if defined(__SANITIZE_ADDRESS__)
#define BLOCKS_MAPPED 0
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define BLOCKS_MAPPED 0
#endif
#endif
#ifndef BLOCKS_MAPPED
#define BLOCKS_MAPPED 1
#endif

enum {
    BLOCK_BYTES = 64 * 1024, /* a shared block, header included */
    BLOCKS_MIN = 16,         /* a limit below 16 shared blocks has smaller ones */
};

/* ---- texts ------------------------------------------------------------- */

typedef struct frame_block {
    atomic_int references;   /* the cache's (while it holds it) + one per text referenced */
    bool mapped;             /* mmap'd (else malloc'd) */
    bool own;                /* one text larger than a shared block */
    bool sparse;             /* on the cache's list of blocks to empty */
    size_t bytes;            /* allocated, header included: what the cache charges */
    size_t capacity;         /* bytes of data */
    size_t used;             /* bump offset into data */
    size_t live;             /* bytes of entries the cache still holds */
    dlist_link all;          /* every block of the cache */
    dlist_link sparse_link;  /* the blocks to empty */
    alignas(max_align_t) unsigned char data[];
} frame_block;

frame_text *frame_text_new(size_t length)
{
    if (length > SIZE_MAX - sizeof(frame_text) - 1)
        return NULL;
    frame_text *text = malloc(sizeof *text + length + 1);
    if (text == NULL)
        return NULL;
    atomic_init(&text->references, 1);
    text->block = NULL;
    text->length = length;
    text->data[length] = '\0';
    return text;
}

static void block_free(frame_block *block)
{
    if (block->mapped)
        munmap(block, block->bytes);
    else
        free(block);
}

static void block_release(frame_block *block)
{
    if (atomic_fetch_sub_explicit(&block->references, 1, memory_order_acq_rel) == 1)
        block_free(block);
}

void frame_text_retain(frame_text *text)
{
    /* a text in a block gets its first reference from the cache, under its
     * lock, while the cache holds the block */
    if (atomic_fetch_add_explicit(&text->references, 1, memory_order_relaxed) == 0 && text->block)
        atomic_fetch_add_explicit(&text->block->references, 1, memory_order_relaxed);
}

void frame_text_release(frame_text *text)
{
    if (text == NULL ||
        atomic_fetch_sub_explicit(&text->references, 1, memory_order_acq_rel) != 1)
        return;
    if (text->block)
        block_release(text->block);
    else
        free(text);
}

/* ---- the cache ------------------------------------------------------------ */

typedef struct node {
    const void *owner;
    unsigned long generation;
    int frame;
    size_t hash;
    frame_text *text;                /* in one of the cache's blocks */
    struct node *chain;              /* next in the bucket */
    dlist_link lru;                  /* the LRU list: prev newer, next older */
} node;

struct frame_cache {
    atomic_int references;
    pthread_mutex_t lock;
    node **buckets;
    size_t bucket_count;             /* a power of two, or 0 */
    dlist lru;                       /* first the most recently used */
    frame_cache_stats stats;
    size_t block_bytes;              /* of a new shared block (0: none, every text its own) */
    size_t page;
    frame_block *open;               /* the shared block new texts go to, or NULL */
    dlist blocks;                    /* every block the cache holds */
    dlist sparse;                    /* closed blocks under half live, to empty */
};

/* An entry of a block: the node holding it (NULL once it left the cache),
 * then the text. */
enum { ENTRY_HEAD = sizeof(node *) };

static size_t entry_size(size_t length)
{
    size_t size = ENTRY_HEAD + sizeof(frame_text) + length + 1;
    return (size + alignof(frame_text) - 1) & ~(alignof(frame_text) - 1);
}

static node **entry_node(frame_block *block, size_t offset)
{
    return (node **)(void *)(block->data + offset);
}

static frame_text *entry_text(frame_block *block, size_t offset)
{
    return (frame_text *)(void *)(block->data + offset + ENTRY_HEAD);
}

size_t frame_cache_cost(size_t length)
{
    return sizeof(node) + sizeof(frame_block) + entry_size(length);
}

static size_t key_hash(const void *owner, unsigned long generation, int frame)
{
    uint64_t h = (uint64_t)(uintptr_t)owner * 0x9e3779b97f4a7c15ULL;
    h ^= ((uint64_t)generation << 32) ^ (uint32_t)frame;
    h *= 0xbf58476d1ce4e5b9ULL;
    return (size_t)(h ^ (h >> 31));
}

/* ---- blocks (under the lock) ---------------------------------------------- */

/* The bytes a block of `bytes` (header included) really takes. */
static size_t block_footprint(const frame_cache *cache, size_t bytes)
{
    if (BLOCKS_MAPPED && bytes >= BLOCK_BYTES)
        return (bytes + cache->page - 1) & ~(cache->page - 1);
    return bytes;
}

static size_t shared_capacity(const frame_cache *cache)
{
    return cache->block_bytes > sizeof(frame_block) ? cache->block_bytes - sizeof(frame_block) : 0;
}

/* A new block of `bytes` (header included), held and charged by the cache;
 * NULL when out of memory. */
static frame_block *block_new(frame_cache *cache, size_t bytes, bool own)
{
    size_t footprint = block_footprint(cache, bytes);
    bool mapped = BLOCKS_MAPPED && bytes >= BLOCK_BYTES;
    frame_block *block;
    if (mapped) {
        void *at = mmap(NULL, footprint, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
        block = at == MAP_FAILED ? NULL : at;
    } else {
        block = malloc(footprint);
    }
    if (block == NULL)
        return NULL;
    atomic_init(&block->references, 1);
    block->mapped = mapped;
    block->own = own;
    block->sparse = false;
    block->bytes = footprint;
    block->capacity = footprint - sizeof(frame_block);
    block->used = block->live = 0;
    dlist_push_front(&cache->blocks, &block->all);
    block->sparse_link = (dlist_link){NULL, NULL};
    cache->stats.bytes += footprint;
    cache->stats.blocks++;
    return block;
}

static void sparse_unlink(frame_cache *cache, frame_block *block)
{
    if (!block->sparse)
        return;
    dlist_unlink(&cache->sparse, &block->sparse_link);
    block->sparse = false;
}

static void sparse_push(frame_cache *cache, frame_block *block)
{
    if (block->sparse)
        return;
    block->sparse = true;
    dlist_push_front(&cache->sparse, &block->sparse_link);
}

/* Give the system back the pages of a mapped block that no referenced text
 * of it touches (the header's page stays). */
static void give_back_pages(const frame_cache *cache, frame_block *block)
{
    uintptr_t base = (uintptr_t)block, page = cache->page;
    uintptr_t from = ((uintptr_t)block->data + page - 1) & ~(page - 1); /* first free page */
    for (size_t offset = 0; offset < block->used;) {
        frame_text *text = entry_text(block, offset);
        size_t size = entry_size(text->length);
        if (atomic_load_explicit(&text->references, memory_order_relaxed) > 0) {
            uintptr_t start = (uintptr_t)(block->data + offset) & ~(page - 1);
            if (start > from)
                madvise((void *)from, start - from, MADV_DONTNEED);
            uintptr_t end = ((uintptr_t)(block->data + offset + size) + page - 1) & ~(page - 1);
            if (end > from)
                from = end;
        }
        offset += size;
    }
    if (base + block->bytes > from)
        madvise((void *)from, base + block->bytes - from, MADV_DONTNEED);
}

/* The cache lets go of `block` (its entries have left already): freed now,
 * or once the last text of it referenced is released. */
static void block_drop(frame_cache *cache, frame_block *block)
{
    dlist_unlink(&cache->blocks, &block->all);
    sparse_unlink(cache, block);
    if (cache->open == block)
        cache->open = NULL;
    cache->stats.bytes -= block->bytes;
    cache->stats.blocks--;
    /* more references than the cache's can only drop meanwhile */
    if (block->mapped && atomic_load_explicit(&block->references, memory_order_acquire) > 1)
        give_back_pages(cache, block);
    block_release(block);
}

/* Copy `text` into `block` for node n (there is room); the copy. */
static frame_text *block_place(frame_block *block, node *n, const frame_text *text)
{
    size_t offset = block->used, size = entry_size(text->length);
    *entry_node(block, offset) = n;
    frame_text *copy = entry_text(block, offset);
    atomic_init(&copy->references, 0);
    copy->block = block;
    copy->length = text->length;
    memcpy(copy->data, text->data, text->length);
    copy->data[text->length] = '\0';
    block->used += size;
    block->live += size;
    return copy;
}

static size_t room(const frame_block *block)
{
    return block ? block->capacity - block->used : 0;
}

/* Move the live texts of `block` into the open block (which has room for
 * them: same contents, same LRU places) and let go of it. */
static void evacuate(frame_cache *cache, frame_block *block)
{
    for (size_t offset = 0; offset < block->used;) {
        frame_text *text = entry_text(block, offset);
        node *n = *entry_node(block, offset);
        if (n) {
            n->text = block_place(cache->open, n, text);
            *entry_node(block, offset) = NULL;
            cache->stats.moved++;
        }
        offset += entry_size(text->length);
    }
    block->live = 0;
    block_drop(cache, block);
}

/* After `block` lost an entry: an empty block goes (the open one, when no
 * text of it is referenced, is filled again from its start instead); a
 * closed one under half live is emptied into the open block when that has
 * room, else listed to be when a new block opens. */
static void block_settle(frame_cache *cache, frame_block *block)
{
    if (block->live == 0) {
        if (block == cache->open &&
            atomic_load_explicit(&block->references, memory_order_acquire) == 1)
            block->used = 0;
        else
            block_drop(cache, block);
    } else if (!block->own && block != cache->open && block->live < block->capacity / 2) {
        if (block->live <= room(cache->open))
            evacuate(cache, block);
        else
            sparse_push(cache, block);
    }
}

/* Empty the listed sparse blocks that the open block has room for. */
static void evacuate_sparse(frame_cache *cache)
{
    for (frame_block *block = DLIST_ENTRY(cache->sparse.first, frame_block, sparse_link), *next;
         block && cache->open; block = next) {
        next = DLIST_ENTRY(block->sparse_link.next, frame_block, sparse_link);
        if (block->live <= room(cache->open))
            evacuate(cache, block);
    }
}

/* ---- the cache ------------------------------------------------------------ */

static void shared_block_size(frame_cache *cache, size_t limit_bytes)
{
    size_t bytes = limit_bytes / BLOCKS_MIN;
    cache->block_bytes = bytes < BLOCK_BYTES ? bytes : BLOCK_BYTES;
}

frame_cache *frame_cache_new(size_t limit_bytes)
{
    frame_cache *cache = calloc(1, sizeof *cache);
    if (cache == NULL)
        return NULL;
    atomic_init(&cache->references, 1);
    pthread_mutex_init(&cache->lock, NULL);
    cache->stats.limit_bytes = limit_bytes;
    long page = sysconf(_SC_PAGESIZE);
    cache->page = page > 0 ? (size_t)page : 4096;
    shared_block_size(cache, limit_bytes);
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
    for (node *n = DLIST_ENTRY(cache->lru.first, node, lru), *next; n; n = next) {
        next = DLIST_ENTRY(n->lru.next, node, lru);
        free(n);
    }
    while (cache->blocks.first)
        block_drop(cache, DLIST_ENTRY(cache->blocks.first, frame_block, all));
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

/* Take n out of the table, the list and its block, and free it (under the
 * lock). */
static void remove_node(frame_cache *cache, node *n)
{
    node **at = slot_of(cache, n->owner, n->generation, n->frame, n->hash);
    *at = n->chain;
    dlist_unlink(&cache->lru, &n->lru);
    cache->stats.bytes -= sizeof(node);
    cache->stats.texts--;
    frame_block *block = n->text->block;
    size_t offset = (size_t)((unsigned char *)n->text - ENTRY_HEAD - block->data);
    *entry_node(block, offset) = NULL;
    block->live -= entry_size(n->text->length);
    free(n);
    block_settle(cache, block);
}

/* Evict the least recently used text, or with no text left the open
 * block; false when there is nothing to let go of. */
static bool evict_one(frame_cache *cache)
{
    if (cache->lru.last) {
        remove_node(cache, DLIST_ENTRY(cache->lru.last, node, lru));
        cache->stats.evictions++;
        return true;
    }
    if (cache->blocks.first) {
        block_drop(cache, DLIST_ENTRY(cache->blocks.first, frame_block, all));
        return true;
    }
    return false;
}

static void evict_to(frame_cache *cache, size_t limit)
{
    while (cache->stats.bytes > limit && evict_one(cache)) {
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
    shared_block_size(cache, limit_bytes);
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
        dlist_unlink(&cache->lru, &n->lru);
        dlist_push_front(&cache->lru, &n->lru);
        text = n->text;
        frame_text_retain(text);
        cache->stats.hits++;
    } else {
        cache->stats.misses++;
    }
    pthread_mutex_unlock(&cache->lock);
    return text;
}

/* Make room for an entry of `size` bytes and a node within the limit,
 * evicting least recently used texts; the block to place it in (a new one
 * when the open block has no room), or NULL when it cannot be kept. */
static frame_block *room_for(frame_cache *cache, size_t size)
{
    size_t limit = cache->stats.limit_bytes;
    for (;;) {
        bool shared = size <= shared_capacity(cache);
        bool fits = shared && size <= room(cache->open);
        size_t block = fits ? 0 : block_footprint(cache, shared ? cache->block_bytes
                                                               : sizeof(frame_block) + size);
        size_t need = sizeof(node) + block;
        if (need > limit)
            return NULL;
        if (cache->stats.bytes <= limit - need) {
            if (fits)
                return cache->open;
            if (!shared)
                return block_new(cache, sizeof(frame_block) + size, true);
            frame_block *closed = cache->open, *opened = block_new(cache, cache->block_bytes, false);
            if (opened == NULL)
                return NULL;
            cache->open = opened;
            if (closed && closed->live < closed->capacity / 2)
                sparse_push(cache, closed);
            return opened;
        }
        if (!evict_one(cache))
            return NULL;
    }
}

frame_text *frame_cache_put(frame_cache *cache, const void *owner, unsigned long generation,
                            int frame, frame_text *text)
{
    size_t hash = key_hash(owner, generation, frame);
    size_t size = entry_size(text->length);
    node *fresh = malloc(sizeof *fresh);
    pthread_mutex_lock(&cache->lock);
    node *present = cache->bucket_count ? *slot_of(cache, owner, generation, frame, hash) : NULL;
    frame_text *result = text;
    if (present) {
        result = present->text;     /* another thread put it first */
    } else if (fresh) {
        frame_block *was_open = cache->open;
        frame_block *block = room_for(cache, size);
        maybe_grow(cache);
        if (block && cache->bucket_count) {
            *fresh = (node){.owner = owner, .generation = generation, .frame = frame,
                            .hash = hash};
            fresh->text = block_place(block, fresh, text);
            node **at = &cache->buckets[hash & (cache->bucket_count - 1)];
            fresh->chain = *at;
            *at = fresh;
            dlist_push_front(&cache->lru, &fresh->lru);
            cache->stats.bytes += sizeof(node);
            cache->stats.texts++;
            fresh = NULL;
            if (cache->open != was_open)
                evacuate_sparse(cache);
        } else if (block && block->live == 0) {
            block_drop(cache, block); /* a block of its own, or a new open one, unused */
        }
    }
    frame_text_retain(result);
    pthread_mutex_unlock(&cache->lock);
    free(fresh);
    return result;
}

void frame_cache_drop_owner(frame_cache *cache, const void *owner)
{
    pthread_mutex_lock(&cache->lock);
    for (node *n = DLIST_ENTRY(cache->lru.first, node, lru), *next; n; n = next) {
        next = DLIST_ENTRY(n->lru.next, node, lru);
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

/* frame_cache.h - encoded frame texts, one LRU bounded in bytes across
 * every clip.
 *
 * A text is refcounted and immutable: whoever holds a reference may read
 * it while the cache evicts it meanwhile. A key is (owner, generation,
 * frame): the owner is the store entry the text was encoded from, and the
 * generation the entry's publish number, so a replaced clip (a new entry,
 * a new generation) never finds the old entry's texts; the owner drops its
 * texts (frame_cache_drop_owner) before it is freed, so an address reused
 * later finds nothing either. The cache keeps its own copies of the texts
 * in blocks it charges whole, so its limit bounds the memory it holds.
 * Thread-safe: one mutex, held for the lookup or insertion only (never
 * while encoding). The cache itself is
 * refcounted, so entries that outlive the store keep it alive.
 */
#ifndef BVHD_SERVER_FRAME_CACHE_H
#define BVHD_SERVER_FRAME_CACHE_H

#include <stdatomic.h>
#include <stddef.h>

struct frame_block;

/* A text of its own (frame_text_new: block is NULL, freed with its last
 * reference) or one the cache copied into one of its blocks (the block is
 * freed once the cache has let go of it and no text in it is referenced;
 * a text in a block counts only the references handed out of the cache). */
typedef struct frame_text {
    atomic_int references;
    struct frame_block *block;
    size_t length;       /* of data, without the NUL that follows it */
    char data[];
} frame_text;

/* A text of `length` bytes (data[length] = '\0', the rest for the caller to
 * fill), one reference; NULL when out of memory. */
frame_text *frame_text_new(size_t length);
void frame_text_retain(frame_text *text);
void frame_text_release(frame_text *text); /* NULL is fine */

typedef struct frame_cache frame_cache;

typedef struct {
    unsigned long hits, misses, evictions;
    size_t bytes;        /* the memory held: whole blocks + one node per text */
    size_t limit_bytes;
    size_t texts;
    size_t blocks;       /* the blocks holding them */
    unsigned long moved; /* texts copied out of blocks under half live */
} frame_cache_stats;

/* A new cache holding at most limit_bytes (0: holds nothing, every lookup
 * misses), one reference; NULL when out of memory. */
frame_cache *frame_cache_new(size_t limit_bytes);
void frame_cache_retain(frame_cache *cache);
void frame_cache_release(frame_cache *cache); /* NULL is fine */

/* A new limit; evicts least recently used texts down to it. */
void frame_cache_set_limit(frame_cache *cache, size_t limit_bytes);

/* A new reference to the text under the key (and it becomes the most
 * recently used: a hit), or NULL (a miss). */
frame_text *frame_cache_get(frame_cache *cache, const void *owner, unsigned long generation,
                            int frame);

/* Offer `text` for the key: the cache keeps a copy of it. Returns a new
 * reference to `text`, or to the text another thread put first (same
 * content). Evicts least recently used texts to stay within the limit; a
 * text the limit has no room for is returned but not kept. The caller's
 * own reference to `text` stays the caller's. */
frame_text *frame_cache_put(frame_cache *cache, const void *owner, unsigned long generation,
                            int frame, frame_text *text);

/* Remove every text of `owner` (not counted as evictions). */
void frame_cache_drop_owner(frame_cache *cache, const void *owner);

void frame_cache_stats_get(frame_cache *cache, frame_cache_stats *out);

/* Bytes the cache charges for a text of `length` bytes in a block of its
 * own (its node, the block's header, the text): what it charges for each
 * text larger than a shared block (a 16th of the limit, at most 64 KiB).
 * Smaller texts share blocks, each charged whole, plus a node each. */
size_t frame_cache_cost(size_t length);

#endif

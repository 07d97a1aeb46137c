/* store.h - the clip library shared by HTTP and streaming threads.
 *
 * A published entry is immutable: its clip and rest pose never change.
 * Replacing a clip publishes a new entry; readers holding the old one keep
 * it alive through its reference count and it is freed when the last one
 * lets go. The id → entry map is guarded by a read-write lock held only for
 * the lookup.
 *
 * Memory: an entry keeps the clip (its motion) and the rest pose, not the
 * FK of every frame: a frame's FK is computed when asked for
 * (store_entry_pose). Encoded FRAME texts live in one LRU shared by every
 * entry of the store (server/frame_cache.h), bounded in bytes
 * (config frame_cache_mb); a text belongs to one entry and its generation,
 * so a replaced clip's texts are never served.
 */
#ifndef BVHD_SERVER_STORE_H
#define BVHD_SERVER_STORE_H

#include <stdatomic.h>
#include <stddef.h>

#include "api/ik_run.h"
#include "core/bvh.h"
#include "server/files.h"
#include "server/frame_cache.h"

/* The frame cache's size when nothing sets it (config frame_cache_mb). */
enum { STORE_FRAME_CACHE_DEFAULT_MB = 64 };

typedef struct store_entry {
    atomic_int references;
    char *id;
    bvh_clip *clip;
    double *rest_positions;   /* joint_count × 3 */
    double *rest_orientations;/* joint_count × 4 */
    double height;
    unsigned long generation; /* increases with every publish: part of ETags */
    int json_precision;       /* of its FRAME texts */
    /* the store's frame cache, set (and retained) when first published;
     * NULL before: texts are then encoded and not kept */
    frame_cache *cache;
    /* what every IK plan of this clip shares (humanoid map, rest, idle
     * plans: api/ik_run.h), built with the entry; it belongs to this entry
     * and clip only, so a replaced clip never solves with the old one's */
    ik_clip_cache *ik;
    /* the clips_dir file this entry was read from or written to, set before
     * publishing (all zero: none): the clips watcher skips a file whose
     * identity is the served entry's (see server/library.h) */
    files_identity source;
} store_entry;

typedef struct store store;

/* A new empty store; JSON it caches uses `json_precision` digits; its
 * frame cache holds STORE_FRAME_CACHE_DEFAULT_MB MiB. */
store *store_new(int json_precision);
/* Frees the store (entries still referenced elsewhere live on), and lets go
 * of the text store_frame_json pinned for the calling thread. */
void store_free(store *s);

/* Bound the frame cache to `bytes` (0: cache nothing); evicts down to it. */
void store_set_frame_cache_bytes(store *s, size_t bytes);

/* The frame cache's counters (hits, misses, evictions, bytes, limit). */
void store_frame_cache_stats(store *s, frame_cache_stats *out);

/* Make an entry of a parsed clip (takes ownership of clip): computes the
 * rest pose and the clip's IK cache (entry->ik). Returns NULL when out of memory (the clip is freed then). */
store_entry *store_entry_new(const char *id, bvh_clip *clip, int json_precision);

/* Publish entry under its id, replacing any previous one (which is
 * released). Takes over the caller's reference on success; returns 0, or
 * BVHD_E_NOMEM (nothing published, the caller keeps its reference). */
int store_publish(store *s, store_entry *entry);

/* Remove the entry with this id; returns 0 or BVHD_E_NOT_FOUND. */
int store_remove(store *s, const char *id);

/* A new reference to the entry with this id, or NULL. */
store_entry *store_get(store *s, const char *id);

/* Take another reference / let one go (frees the entry at zero). */
void store_entry_retain(store_entry *entry);
void store_entry_release(store_entry *entry);

/* New references to every entry, sorted by id; *count_out entries in a new
 * array (free it, and release each entry). */
store_entry **store_list(store *s, size_t *count_out);

/* Number of clips. */
size_t store_count(store *s);

/* A number that changes with every publish and remove, read without the
 * lock: while it stays the same, every id still names the entry it named
 * (a stream checks it each frame instead of looking its clip up). */
unsigned long store_generation(const store *s);

/* Global positions (joint_count × 3) and orientations (joint_count × 4) of
 * clip frame n (0 <= n < frame_count) into caller buffers: FK computed now
 * (fk_frame, no allocation). This is the one way code outside the store
 * reads an entry's FK. Returns 0 or BVHD_E_RANGE (nothing written). */
int store_entry_pose(const store_entry *entry, int frame, double *positions,
                     double *orientations);

/* The FRAME JSON text of frame n (0 <= n < frame_count): a new reference
 * (frame_text_release it), from the frame cache or encoded now (and
 * offered to the cache). NULL when out of memory. */
frame_text *store_frame_text(store_entry *entry, int frame);

/* The same text as a pointer and length. The text stays valid until the
 * calling thread calls store_frame_json again, or store_free, or ends (the
 * store pins the last text it returned to each thread), whatever the cache
 * evicts meanwhile: read or copy it right away. NULL when out of memory. */
const char *store_frame_json(store_entry *entry, int frame, size_t *length_out);

/* {"frames":[FRAME,...]} of frames from, from + step, ... (count of them,
 * all inside the clip): cached FRAME texts where the cache has them, the
 * others encoded into the body (not added to the cache, so one long range
 * does not flush it): a new string (caller frees) of *length_out bytes, or
 * NULL when out of memory. */
char *store_frames_json(store_entry *entry, int from, int step, int count, size_t *length_out);

/* A clip id is 1..128 bytes of [A-Za-z0-9_.-], not starting with '.'. */
int store_valid_id(const char *id);

#endif

/* store.h - the clip library shared by HTTP and streaming threads.
 *
 * A published entry is immutable: its clip, its precomputed FK of every
 * frame and its encoded info never change. Replacing a clip publishes a new
 * entry; readers holding the old one keep it alive through its reference
 * count and it is freed when the last one lets go. The id → entry map is
 * guarded by a read-write lock held only for the lookup.
 */
#ifndef BVHD_SERVER_STORE_H
#define BVHD_SERVER_STORE_H

#include <stdatomic.h>
#include <stddef.h>

#include "core/bvh.h"
#include "server/files.h"

typedef struct store_entry {
    atomic_int references;
    char *id;
    bvh_clip *clip;
    double *positions;        /* frame_count × joint_count × 3, global */
    double *orientations;     /* frame_count × joint_count × 4, global */
    double *rest_positions;   /* joint_count × 3 */
    double *rest_orientations;/* joint_count × 4 */
    double height;
    unsigned long generation; /* increases with every publish: part of ETags */
    /* encoded FRAME JSON of each frame, filled on first use (lock-free) */
    _Atomic(char *) *frame_json;
    _Atomic(size_t) *frame_json_length;
    int json_precision;
    /* the clips_dir file this entry was read from or written to, set before
     * publishing (all zero: none): the clips watcher skips a file whose
     * identity is the served entry's (see server/library.h) */
    files_identity source;
} store_entry;

typedef struct store store;

/* A new empty store; JSON it caches uses `json_precision` digits. */
store *store_new(int json_precision);
void store_free(store *s);

/* Make an entry of a parsed clip (takes ownership of clip): precomputes FK.
 * Returns NULL when out of memory (the clip is freed then). */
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

/* Global positions (joint_count × 3) and orientations (joint_count × 4) of
 * clip frame n (0 <= n < frame_count) into caller buffers. This is the one
 * way code outside the store reads an entry's FK, so the store may keep it
 * or compute it on demand. Returns 0 or BVHD_E_RANGE (nothing written). */
int store_entry_pose(const store_entry *entry, int frame, double *positions,
                     double *orientations);

/* The cached FRAME JSON of frame n (0 <= n < frame_count), encoding it on
 * first use. The text lives as long as the entry. NULL when out of memory. */
const char *store_frame_json(store_entry *entry, int frame, size_t *length_out);

/* {"frames":[FRAME,...]} of frames from, from + step, ... (count of them,
 * all inside the clip) from the cached FRAME texts: a new string (caller
 * frees) of *length_out bytes, or NULL when out of memory. */
char *store_frames_json(store_entry *entry, int from, int step, int count, size_t *length_out);

/* A clip id is 1..128 bytes of [A-Za-z0-9_.-], not starting with '.'. */
int store_valid_id(const char *id);

#endif

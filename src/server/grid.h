/* grid.h - encoded stream frames shared by every subscriber of one frame
 * grid, built once and cached.
 *
 * A player shows only grid points (core/player.h, THE FRAME GRID), so every
 * subscription without IK of the same clip entry, grid step, loop flag,
 * format and live flag sends the same bytes at the same grid point k: the
 * whole message, head included (its "clip" is the entry's id, its "t" the
 * grid time, its "live" the key's). A grid holds those messages, encoded on
 * first use. The cache bounds the bytes of all grids together (least
 * recently used frames go first).
 *
 * Lifetime: a grid holds a reference to its entry and is keyed by it, so a
 * replaced clip (a new entry) never finds the old entry's frames; a grid is
 * freed when its last subscriber lets go (grid_release), and its entry with
 * it. Frames are reference-counted: one a connection still has to write
 * outlives its eviction and its grid.
 *
 * Frames keep GRID_HEADROOM bytes in front of the message, where a
 * WebSocket writer puts its header (libwebsockets' LWS_PRE, checked in
 * stream.c). One thread uses a cache and its grids and frames: the stream
 * gives each service thread a cache of its own (a frame never reaches a
 * connection of another thread), so nothing here locks and the reference
 * counts are plain ints.
 */
#ifndef BVHD_SERVER_GRID_H
#define BVHD_SERVER_GRID_H

#include <stdbool.h>
#include <stddef.h>

#include "core/player.h"
#include "server/dlist.h"
#include "server/store.h"

enum { GRID_HEADROOM = 16 };

/* One encoded message with headroom. bytes = storage + GRID_HEADROOM. */
typedef struct grid_frame {
    int references;
    bool binary;
    size_t length;               /* bytes of the message */
    size_t capacity;             /* bytes after the headroom */
    unsigned char *bytes;
    /* the cache's bookkeeping while cached */
    struct grid *owner;
    long long slot;
    dlist_link lru;              /* the cache's LRU list: prev newer, next older */
    unsigned char storage[];
} grid_frame;

/* A new frame of `capacity` bytes (one reference, length 0), or NULL. */
grid_frame *grid_frame_new(size_t capacity);
void grid_frame_retain(grid_frame *f);
/* Let one reference go; frees the frame at zero. NULL is ignored. */
void grid_frame_release(grid_frame *f);

/* What a grid is for: its subscribers share these. */
typedef struct {
    store_entry *entry;          /* borrowed for the call; the grid retains it */
    double step_s;               /* player.grid_s */
    bool loop, live;
    int format;                  /* 0: JSON; 1 or 2: binary (BVHS) version */
} grid_key;

typedef struct grid_cache grid_cache;
typedef struct grid grid;

/* Counters of a cache (for tests and /metrics-like reports). */
typedef struct {
    unsigned long long hits, misses, evictions;
    size_t bytes;                /* held by cached frames, headroom included */
    size_t grids;
} grid_stats;

/* A cache holding at most max_bytes of frames (at least one frame is kept
 * whatever the bound) encoding JSON numbers with json_precision digits. */
grid_cache *grid_cache_new(size_t max_bytes, int json_precision);
/* Free the cache; every grid must have been released. */
void grid_cache_free(grid_cache *c);
grid_stats grid_cache_stats(const grid_cache *c);

/* The grid of `key`, shared with its other subscribers (a new one when
 * none): a reference the caller lets go with grid_release. NULL when out of
 * memory or for a key without a positive finite step. */
grid *grid_acquire(grid_cache *c, const grid_key *key);
void grid_release(grid *g);

/* Whether g is the grid of `key` (a subscription checks its grid still fits
 * after a speed change or a rebind). */
bool grid_is(const grid *g, const grid_key *key);

/* The message of the player's frame f (f->grid is the slot) on the grid,
 * encoded on first use: borrowed (retain it to keep it beyond the next call
 * into the cache). NULL when out of memory, or for a frame whose grid point
 * lies outside the clip. */
grid_frame *grid_frame_at(grid *g, const player_frame *f);

#endif

/* grid.c - the shared frame-grid cache of the stream (see grid.h).
 *
 * Layers: frames (refcounted buffers with headroom) → the LRU list of
 * cached frames over all grids → grids (a key, a binding for the poses, a
 * slot per grid point) → the cache (the grids, found by key).
 */
#include "server/grid.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "api/wire.h"
#include "server/binding.h"

/* Grid points a grid may have: a slower grid (a very small |speed| / fps)
 * gets no grid, and its subscribers encode their own frames. */
enum { GRID_MAX_SLOTS = 1 << 16 };

struct grid {
    grid_cache *cache;
    int references;
    grid_key key;                /* key.entry: a reference of the grid's */
    binding poses;               /* the entry's poses, no IK */
    long long slot_count;
    grid_frame **slots;          /* slot_count; NULL: not encoded (yet) */
    grid *next;                  /* the cache's list */
};

struct grid_cache {
    size_t max_bytes;
    int json_precision;
    grid *grids;
    dlist lru;                   /* every cached frame, most recently used first */
    grid_stats stats;
};

/* ======================================================================
 * frames
 * ====================================================================== */

grid_frame *grid_frame_new(size_t capacity)
{
    grid_frame *f = malloc(sizeof *f + GRID_HEADROOM + capacity + 1);
    if (f == NULL)
        return NULL;
    memset(f, 0, sizeof *f);
    f->references = 1;
    f->capacity = capacity;
    f->bytes = f->storage + GRID_HEADROOM;
    f->slot = -1;
    return f;
}

void grid_frame_retain(grid_frame *f)
{
    f->references++;
}

void grid_frame_release(grid_frame *f)
{
    if (f && --f->references == 0)
        free(f);
}

static size_t frame_bytes(const grid_frame *f)
{
    return sizeof *f + GRID_HEADROOM + f->capacity;
}

/* Take a cached frame out of its grid and the list; the cache's reference
 * goes (a connection's keeps it alive until written). */
static void uncache(grid_cache *c, grid_frame *f)
{
    dlist_unlink(&c->lru, &f->lru);
    f->owner->slots[f->slot] = NULL;
    f->owner = NULL;
    f->slot = -1;
    c->stats.bytes -= frame_bytes(f);
    grid_frame_release(f);
}

/* Evict the least recently used frames while over the bound, keeping
 * `keep` (the frame just made). */
static void enforce_bound(grid_cache *c, const grid_frame *keep)
{
    grid_frame *oldest;
    while (c->stats.bytes > c->max_bytes &&
           (oldest = DLIST_ENTRY(c->lru.last, grid_frame, lru)) != NULL && oldest != keep) {
        uncache(c, oldest);
        c->stats.evictions++;
    }
}

/* ======================================================================
 * grids
 * ====================================================================== */

static bool same_key(const grid_key *a, const grid_key *b)
{
    return a->entry == b->entry && a->step_s == b->step_s && a->loop == b->loop &&
           a->live == b->live && a->format == b->format;
}

bool grid_is(const grid *g, const grid_key *key)
{
    return same_key(&g->key, key);
}

grid *grid_acquire(grid_cache *c, const grid_key *key)
{
    if (!(isfinite(key->step_s) && key->step_s > 0.0) || key->entry == NULL ||
        key->format < 0 || key->format > 2)
        return NULL;
    for (grid *g = c->grids; g; g = g->next)
        if (same_key(&g->key, key)) {
            g->references++;
            return g;
        }
    const bvh_clip *clip = key->entry->clip;
    double points = ceil(clip->frame_count * clip->frame_time_s / key->step_s) + 2.0;
    if (!(points <= GRID_MAX_SLOTS))
        return NULL;
    grid *g = calloc(1, sizeof *g);
    grid_frame **slots = calloc((size_t)points, sizeof *slots);
    if (g == NULL || slots == NULL) {
        free(g);
        free(slots);
        return NULL;
    }
    store_entry_retain(key->entry);
    if (binding_rebind(&g->poses, key->entry, NULL, NULL)) { /* it took the reference */
        free(g);
        free(slots);
        return NULL;
    }
    store_entry_retain(key->entry);
    g->cache = c;
    g->references = 1;
    g->key = *key;
    g->slot_count = (long long)points;
    g->slots = slots;
    g->next = c->grids;
    c->grids = g;
    c->stats.grids++;
    return g;
}

void grid_release(grid *g)
{
    if (g == NULL || --g->references > 0)
        return;
    grid_cache *c = g->cache;
    for (long long k = 0; k < g->slot_count; k++)
        if (g->slots[k])
            uncache(c, g->slots[k]);
    for (grid **at = &c->grids; *at; at = &(*at)->next)
        if (*at == g) {
            *at = g->next;
            break;
        }
    c->stats.grids--;
    binding_fini(&g->poses);
    store_entry_release(g->key.entry);
    free(g->slots);
    free(g);
}

/* Encode the message of f into a new frame. */
static grid_frame *encode(grid *g, const player_frame *f)
{
    const bvh_clip *clip = g->key.entry->clip;
    const double *positions, *orientations;
    if (binding_pose(&g->poses, f, &positions, &orientations, NULL, NULL))
        return NULL;
    wire_stream_head head = {.clip_id = g->key.entry->id, .t = f->t, .live = g->key.live};
    wire_pose pose = {clip, f->frame, f->t, positions, orientations};
    int precision = g->cache->json_precision;
    size_t joints = (size_t)clip->joint_count;
    int digits = precision > 0 && precision < 17 ? precision : 17;
    size_t guess = g->key.format ? wire_bvhs_size(g->key.format, joints)
                                 : 160 + strlen(head.clip_id) + joints * 7 * ((size_t)digits + 10);
    for (int attempt = 0; attempt < 2; attempt++) {
        grid_frame *out = grid_frame_new(guess);
        if (out == NULL)
            return NULL;
        size_t length = g->key.format
                            ? wire_bvhs(g->key.format, &head, &pose, out->bytes, out->capacity)
                            : wire_stream_json(&head, NULL, 0, &pose, precision,
                                               (char *)out->bytes, out->capacity);
        if (length && length <= out->capacity) {
            out->length = length;
            out->binary = g->key.format != 0;
            return out;
        }
        grid_frame_release(out);
        if (length == 0)
            return NULL;
        guess = length; /* short: once more with the size measured */
    }
    return NULL;
}

grid_frame *grid_frame_at(grid *g, const player_frame *f)
{
    grid_cache *c = g->cache;
    if (f->grid < 0 || f->grid >= g->slot_count || f->live != g->key.live)
        return NULL;
    grid_frame *cached = g->slots[f->grid];
    if (cached) {
        c->stats.hits++;
        dlist_unlink(&c->lru, &cached->lru);
        dlist_push_front(&c->lru, &cached->lru);
        return cached;
    }
    c->stats.misses++;
    grid_frame *made = encode(g, f);
    if (made == NULL)
        return NULL;
    made->owner = g;
    made->slot = f->grid;
    g->slots[f->grid] = made;
    dlist_push_front(&c->lru, &made->lru);
    c->stats.bytes += frame_bytes(made);
    enforce_bound(c, made);
    return made;
}

/* ======================================================================
 * the cache
 * ====================================================================== */

grid_cache *grid_cache_new(size_t max_bytes, int json_precision)
{
    grid_cache *c = calloc(1, sizeof *c);
    if (c == NULL)
        return NULL;
    c->max_bytes = max_bytes;
    c->json_precision = json_precision;
    return c;
}

void grid_cache_free(grid_cache *c)
{
    free(c);
}

grid_stats grid_cache_stats(const grid_cache *c)
{
    return c->stats;
}

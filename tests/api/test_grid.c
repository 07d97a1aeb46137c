/* test_grid.c - the shared frame-grid cache (server/grid.c): one encoded
 * message per grid point for every subscriber of a key, the same bytes a
 * session would encode for itself, a replaced clip on a grid of its own,
 * the bound, and frames that outlive their eviction and their grid. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include <string.h>

#include "api/wire.h"
#include "server/binding.h"
#include "server/grid.h"
#include "support.h"

/* The frame a player of (fps, loop) shows at grid point k. */
static player_frame frame_at(const store_entry *e, double fps, int k)
{
    player_options o = player_options_default();
    o.fps = fps;
    o.from_t = k / fps;
    player p;
    assert_int_equal(player_init(&p, e->clip->frame_time_s, e->clip->frame_count, &o, 0.0, NULL),
                     0);
    player_frame f;
    player_tick(&p, 0.0, 0.0, &f);
    assert_true(f.grid == k);
    return f;
}

/* What a session without a grid sends for that frame. */
static size_t own_json(store_entry *e, const player_frame *f, char *buf, size_t capacity)
{
    binding b = {0};
    store_entry_retain(e);
    assert_int_equal(binding_rebind(&b, e, NULL, NULL), 0);
    const double *positions, *orientations;
    assert_int_equal(binding_pose(&b, f, &positions, &orientations, NULL, NULL), 0);
    wire_stream_head head = {.clip_id = e->id, .t = f->t};
    wire_pose pose = {e->clip, f->frame, f->t, positions, orientations};
    size_t length = wire_stream_json(&head, NULL, 0, &pose, 7, buf, capacity);
    binding_fini(&b);
    return length;
}

static void test_shared_frames(void **state)
{
    (void)state;
    store *clips = store_new(7);
    store_entry *e = support_publish(clips, "reach", support_reach_bvh);
    grid_cache *cache = grid_cache_new(1 << 20, 7);
    double fps = 8.0; /* grid 1/8 s on a clip of 0.25 s frames: every other point interpolated */
    grid_key key = {e, 1.0 / fps, true, false, 0};
    grid *a = grid_acquire(cache, &key), *b = grid_acquire(cache, &key);
    assert_non_null(a);
    assert_ptr_equal(a, b); /* one grid for both subscribers */
    assert_true(grid_is(a, &key));
    for (int k = 0; k < 8; k++) {
        player_frame f = frame_at(e, fps, k);
        grid_frame *first = grid_frame_at(a, &f), *again = grid_frame_at(b, &f);
        assert_ptr_equal(first, again); /* encoded once */
        char own[8192];
        size_t length = own_json(e, &f, own, sizeof own);
        assert_int_equal(first->length, length);
        assert_memory_equal(first->bytes, own, length);
        assert_false(first->binary);
    }
    grid_stats stats = grid_cache_stats(cache);
    assert_int_equal(stats.misses, 8);
    assert_int_equal(stats.hits, 8);
    assert_int_equal(stats.grids, 1);
    /* another format, fps or loop is another grid */
    grid_key binary = key, slower = key, once = key;
    binary.format = 2;
    slower.step_s = 1.0 / 4.0;
    once.loop = false;
    grid *gb = grid_acquire(cache, &binary), *gs = grid_acquire(cache, &slower),
         *go = grid_acquire(cache, &once);
    assert_true(gb != a && gs != a && go != a && gb != gs && gs != go);
    player_frame f = frame_at(e, fps, 3);
    grid_frame *bin = grid_frame_at(gb, &f);
    assert_true(bin->binary && bin->length == wire_bvhs_size(2, (size_t)e->clip->joint_count));
    assert_memory_equal(bin->bytes, "BVHS", 4);
    double t;
    memcpy(&t, bin->bytes + 16, sizeof t);
    assert_true(t == f.t);
    assert_int_equal(grid_cache_stats(cache).grids, 4);
    grid_release(gb);
    grid_release(gs);
    grid_release(go);
    grid_release(a);
    grid_release(b);
    assert_int_equal(grid_cache_stats(cache).grids, 0);
    assert_int_equal(grid_cache_stats(cache).bytes, 0);
    grid_cache_free(cache);
    store_entry_release(e);
    store_free(clips);
}

/* A re-upload is a new entry: its subscribers get a new grid with the new
 * content, the old grid keeps the old entry alive until its last
 * subscriber lets go, and a frame a connection still holds outlives both. */
static void test_replaced_clip(void **state)
{
    (void)state;
    store *clips = store_new(7);
    store_entry *old = support_publish(clips, "c", support_reach_bvh);
    grid_cache *cache = grid_cache_new(1 << 20, 7);
    grid_key key = {old, 0.25, true, false, 0};
    grid *g_old = grid_acquire(cache, &key);
    player_frame f = frame_at(old, 4.0, 1);
    grid_frame *held = grid_frame_at(g_old, &f);
    grid_frame_retain(held); /* a connection's waiting frame */
    int before = atomic_load(&old->references);
    store_entry *fresh = support_publish(clips, "c", support_tiny_bvh);
    key.entry = fresh;
    assert_false(grid_is(g_old, &key));
    grid *g_new = grid_acquire(cache, &key);
    assert_true(g_new != g_old);
    grid_frame *now = grid_frame_at(g_new, &f);
    assert_true(now != held);
    assert_true(now->length != held->length); /* another skeleton */
    char own[8192];
    size_t length = own_json(fresh, &f, own, sizeof own);
    assert_int_equal(now->length, length);
    assert_memory_equal(now->bytes, own, length);
    /* the grid holds the old entry: releasing it gives those references back */
    store_entry_release(old); /* the test's own: the grid's remain */
    assert_int_equal(atomic_load(&old->references), before - 2); /* the store's and ours gone */
    grid_release(g_old); /* frees the old entry (ASan checks nothing reads it after) */
    assert_memory_equal(held->bytes, "{\"type\":\"frame\",\"clip\":\"c\"", 26);
    grid_frame_release(held);
    grid_release(g_new);
    grid_cache_free(cache);
    store_entry_release(fresh);
    store_free(clips);
}

/* The bound: least recently used frames go, one kept whatever the bound;
 * an evicted frame still held stays valid; it is encoded again on demand. */
static void test_bound(void **state)
{
    (void)state;
    store *clips = store_new(7);
    store_entry *e = support_publish(clips, "reach", support_reach_bvh);
    grid_cache *cache = grid_cache_new(1, 7); /* smaller than any frame */
    grid_key key = {e, 1.0 / 8.0, true, false, 0};
    grid *g = grid_acquire(cache, &key);
    player_frame f0 = frame_at(e, 8.0, 0), f1 = frame_at(e, 8.0, 1);
    grid_frame *a = grid_frame_at(g, &f0);
    grid_frame_retain(a);
    grid_frame *b = grid_frame_at(g, &f1); /* evicts a */
    assert_non_null(b);
    grid_stats stats = grid_cache_stats(cache);
    assert_int_equal(stats.evictions, 1);
    assert_true(stats.bytes > 0 && stats.bytes < 2 * sizeof(grid_frame) + 2 * b->capacity);
    assert_true(a->owner == NULL && a->length > 0);
    grid_frame *a2 = grid_frame_at(g, &f0); /* encoded again, same bytes */
    assert_true(a2 != a && a2->length == a->length);
    assert_memory_equal(a2->bytes, a->bytes, a->length);
    assert_int_equal(grid_cache_stats(cache).misses, 3);
    grid_frame_release(a);
    /* a grid point outside the clip, and a key without a step, give nothing */
    player_frame outside = f0;
    outside.grid = 1000;
    assert_null(grid_frame_at(g, &outside));
    grid_key bad = key;
    bad.step_s = 0;
    assert_null(grid_acquire(cache, &bad));
    grid_release(g);
    grid_cache_free(cache);
    store_entry_release(e);
    store_free(clips);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_shared_frames),
        cmocka_unit_test(test_replaced_clip),
        cmocka_unit_test(test_bound),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}

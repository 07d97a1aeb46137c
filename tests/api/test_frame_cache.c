/* test_frame_cache.c - the byte-bounded LRU of frame texts
 * (src/server/frame_cache.{h,c}) and the store's use of it.
 *
 * Eviction order, the bytes bound, texts that outlive their eviction,
 * limit 0, and through the store: FK on demand, a replaced clip never
 * served from its old entry's texts, texts dropped with their entry,
 * and several threads at once.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include <jansson.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#include "api/encode.h"
#include "core/fk.h"
#include "server/frame_cache.h"
#include "server/store.h"
#include "support.h"

static frame_text *text_of(const char *content)
{
    frame_text *text = frame_text_new(strlen(content));
    assert_non_null(text);
    memcpy(text->data, content, text->length);
    return text;
}

/* Put `content` under (owner, 1, frame); the caller keeps nothing. */
static void put(frame_cache *cache, const void *owner, int frame, const char *content)
{
    frame_text *text = text_of(content);
    frame_text *kept = frame_cache_put(cache, owner, 1, frame, text);
    assert_ptr_equal(kept, text);
    frame_text_release(kept);
    frame_text_release(text);
}

static bool holds(frame_cache *cache, const void *owner, int frame)
{
    frame_text *text = frame_cache_get(cache, owner, 1, frame);
    frame_text_release(text);
    return text != NULL;
}

static void test_least_recently_used_goes_first(void **state)
{
    (void)state;
    static const int owner;
    size_t cost = frame_cache_cost(4);
    frame_cache *cache = frame_cache_new(3 * cost); /* room for three texts */
    put(cache, &owner, 0, "zero");
    put(cache, &owner, 1, "one.");
    put(cache, &owner, 2, "two.");
    assert_true(holds(cache, &owner, 0)); /* 0 is now the most recent: 1 is the oldest */
    put(cache, &owner, 3, "thre");
    assert_false(holds(cache, &owner, 1));
    assert_true(holds(cache, &owner, 0));
    assert_true(holds(cache, &owner, 2));
    assert_true(holds(cache, &owner, 3));
    frame_cache_stats stats;
    frame_cache_stats_get(cache, &stats);
    assert_int_equal(stats.evictions, 1);
    assert_int_equal(stats.texts, 3);
    assert_int_equal(stats.bytes, 3 * cost);
    assert_int_equal(stats.hits, 4);
    assert_int_equal(stats.misses, 1);
    /* a lower limit evicts the oldest down to it: 0 then 2 go, 3 stays */
    frame_cache_set_limit(cache, cost);
    assert_true(holds(cache, &owner, 3));
    assert_false(holds(cache, &owner, 0));
    assert_false(holds(cache, &owner, 2));
    frame_cache_release(cache);
}

static void test_bytes_stay_bounded(void **state)
{
    (void)state;
    static const int owner;
    size_t limit = 10000;
    frame_cache *cache = frame_cache_new(limit);
    char content[600];
    for (int frame = 0; frame < 2000; frame++) {
        size_t length = (size_t)(frame * 37 % 500) + 1;
        memset(content, 'a' + frame % 26, length);
        content[length] = '\0';
        put(cache, &owner, frame, content);
        frame_cache_stats stats;
        frame_cache_stats_get(cache, &stats);
        assert_true(stats.bytes <= limit);
        assert_true(stats.bytes > 0);
    }
    /* a text larger than the whole limit is handed back, not kept */
    char big[1 << 14];
    memset(big, 'b', sizeof big - 1);
    big[sizeof big - 1] = '\0';
    frame_text *text = text_of(big);
    frame_text *kept = frame_cache_put(cache, &owner, 1, 99999, text);
    assert_ptr_equal(kept, text);
    frame_text_release(kept);
    frame_text_release(text);
    assert_false(holds(cache, &owner, 99999));
    frame_cache_release(cache);
}

static void test_text_outlives_eviction(void **state)
{
    (void)state;
    static const int owner;
    frame_cache *cache = frame_cache_new(frame_cache_cost(5));
    put(cache, &owner, 0, "first");
    frame_text *held = frame_cache_get(cache, &owner, 1, 0);
    assert_non_null(held);
    put(cache, &owner, 1, "other"); /* evicts frame 0 */
    assert_false(holds(cache, &owner, 0));
    assert_memory_equal(held->data, "first", 5); /* still readable (ASan would say) */
    frame_text_release(held);
    /* limit 0 keeps nothing */
    frame_cache_set_limit(cache, 0);
    put(cache, &owner, 2, "none.");
    assert_false(holds(cache, &owner, 2));
    frame_cache_stats stats;
    frame_cache_stats_get(cache, &stats);
    assert_int_equal(stats.bytes, 0);
    frame_cache_release(cache);
}

static void test_keys_and_owners(void **state)
{
    (void)state;
    static const int a, b;
    frame_cache *cache = frame_cache_new(1 << 20);
    put(cache, &a, 0, "a0");
    put(cache, &b, 0, "b0");
    frame_text *other_generation = frame_cache_get(cache, &a, 2, 0);
    assert_null(other_generation); /* same owner and frame, another generation */
    /* a second put of a present key returns the text already there */
    frame_text *late = text_of("a0 again");
    frame_text *kept = frame_cache_put(cache, &a, 1, 0, late);
    assert_memory_equal(kept->data, "a0", 2);
    frame_text_release(kept);
    frame_text_release(late);
    frame_cache_drop_owner(cache, &a);
    assert_false(holds(cache, &a, 0));
    assert_true(holds(cache, &b, 0));
    frame_cache_release(cache);
}

/* ---- through the store ----------------------------------------------------- */

/* support_tiny_bvh with its Hips X position moved: another clip, same shape */
static char *moved_clip(void)
{
    const char *from = strstr(support_tiny_bvh, "MOTION");
    assert_non_null(from);
    size_t length = strlen(support_tiny_bvh);
    char *text = malloc(length + 32);
    memcpy(text, support_tiny_bvh, length + 1);
    char *row = strstr(text + (from - support_tiny_bvh), "Frame Time:");
    row = strchr(row, '\n') + 1;
    /* prefix every frame's first value with a 7: the positions move */
    size_t at = (size_t)(row - text);
    memmove(text + at + 1, text + at, length + 1 - at);
    text[at] = '7';
    return text;
}

static void test_store_serves_replaced_clip_fresh(void **state)
{
    (void)state;
    store *clips = store_new(7);
    store_entry *old = support_publish(clips, "tiny", support_tiny_bvh);
    size_t old_length;
    const char *old_text = store_frame_json(old, 0, &old_length);
    assert_non_null(old_text);
    char *old_copy = strndup(old_text, old_length);
    /* the text is what the encoder writes of FK of the frame now */
    size_t joints = (size_t)old->clip->joint_count;
    double pose[64 * 7];
    assert_int_equal(store_entry_pose(old, 0, pose, pose + joints * 3), 0);
    json_t *frame = api_frame_new(old->clip, 0, 0.0, pose, pose + joints * 3);
    char *expected = json_dumps(frame, JSON_COMPACT | JSON_REAL_PRECISION(7));
    assert_string_equal(old_copy, expected);
    free(expected);
    json_decref(frame);
    assert_int_equal(store_entry_pose(old, old->clip->frame_count, pose, pose), BVHD_E_RANGE);

    char *moved = moved_clip();
    store_entry *fresh = support_publish(clips, "tiny", moved);
    free(moved);
    store_entry *served = store_get(clips, "tiny");
    assert_ptr_equal(served, fresh);
    size_t fresh_length;
    const char *fresh_text = store_frame_json(served, 0, &fresh_length);
    assert_true(fresh_length != old_length || memcmp(fresh_text, old_copy, old_length) != 0);
    frame_cache_stats stats;
    store_frame_cache_stats(clips, &stats);
    assert_int_equal(stats.texts, 2);
    assert_int_equal(stats.misses, 2);
    /* the old entry's text goes with the old entry */
    store_entry_release(old);
    store_frame_cache_stats(clips, &stats);
    assert_int_equal(stats.texts, 1);
    /* and a second read of the served clip is a hit */
    frame_text *again = store_frame_text(served, 0);
    assert_memory_equal(again->data, fresh_text, fresh_length);
    frame_text_release(again);
    store_frame_cache_stats(clips, &stats);
    assert_int_equal(stats.hits, 1);
    free(old_copy);
    store_entry_release(served);
    store_entry_release(fresh);
    store_free(clips);
}

typedef struct {
    store *clips;
    int rounds;
} hammer_arg;

static void *hammer(void *p)
{
    hammer_arg *arg = p;
    for (int i = 0; i < arg->rounds; i++) {
        store_entry *e = store_get(arg->clips, i % 3 ? "reach" : "tiny");
        if (e == NULL)
            continue;
        frame_text *text = store_frame_text(e, i % e->clip->frame_count);
        if (text == NULL || text->data[0] != '{' || text->data[text->length - 1] != '}')
            abort();
        frame_text_release(text);
        size_t length;
        char *body = store_frames_json(e, 0, 1, e->clip->frame_count, &length);
        free(body);
        store_entry_release(e);
    }
    return NULL;
}

static void test_store_threads(void **state)
{
    (void)state;
    store *clips = store_new(7);
    store_set_frame_cache_bytes(clips, 3000); /* a couple of texts: constant eviction */
    store_entry_release(support_publish(clips, "tiny", support_tiny_bvh));
    store_entry_release(support_publish(clips, "reach", support_reach_bvh));
    pthread_t threads[3];
    hammer_arg arg = {clips, 3000};
    for (int t = 0; t < 3; t++)
        assert_int_equal(pthread_create(&threads[t], NULL, hammer, &arg), 0);
    for (int i = 0; i < 200; i++) /* replace a clip meanwhile */
        store_entry_release(support_publish(clips, "tiny", support_tiny_bvh));
    for (int t = 0; t < 3; t++)
        pthread_join(threads[t], NULL);
    frame_cache_stats stats;
    store_frame_cache_stats(clips, &stats);
    assert_true(stats.bytes <= 3000);
    assert_true(stats.evictions > 0);
    store_free(clips);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_least_recently_used_goes_first),
        cmocka_unit_test(test_bytes_stay_bounded),
        cmocka_unit_test(test_text_outlives_eviction),
        cmocka_unit_test(test_keys_and_owners),
        cmocka_unit_test(test_store_serves_replaced_clip_fresh),
        cmocka_unit_test(test_store_threads),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}

/* test_frame_cache.c - the byte-bounded LRU of frame texts
 * (src/server/frame_cache.{h,c}) and the store's use of it.
 *
 * Eviction order, the bytes bound, texts that outlive their eviction,
 * limit 0, the blocks the texts live in (a held text pins its block past
 * its eviction, emptying sparse blocks keeps contents and LRU order, the
 * charge stays within the limit, texts larger than a block), and through
 * the store: FK on demand, a replaced clip never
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
#include <stdio.h>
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

/* ---- the blocks ------------------------------------------------------------ */

enum { MIB = 1 << 20 };

/* The content of (frame, length): the frame's number, then a letter of it. */
static void content_of(int frame, size_t length, char *out)
{
    memset(out, 'a' + frame % 26, length);
    char number[16];
    int n = snprintf(number, sizeof number, "%d;", frame);
    memcpy(out, number, (size_t)n < length ? (size_t)n : length);
    out[length] = '\0';
}

static void put_sized(frame_cache *cache, const void *owner, int frame, size_t length)
{
    char *content = malloc(length + 1);
    content_of(frame, length, content);
    put(cache, owner, frame, content);
    free(content);
}

/* The text of (owner, 1, frame) is there with its content (a hit). */
static bool holds_content(frame_cache *cache, const void *owner, int frame, size_t length)
{
    frame_text *text = frame_cache_get(cache, owner, 1, frame);
    if (text == NULL)
        return false;
    char *content = malloc(length + 1);
    content_of(frame, length, content);
    assert_int_equal(text->length, length);
    assert_memory_equal(text->data, content, length + 1); /* with its NUL */
    free(content);
    frame_text_release(text);
    return true;
}

static frame_cache_stats stats_of(frame_cache *cache)
{
    frame_cache_stats stats;
    frame_cache_stats_get(cache, &stats);
    return stats;
}

static void test_held_text_pins_its_block(void **state)
{
    (void)state;
    static const int owner;
    frame_cache *cache = frame_cache_new(MIB); /* 16 blocks of 64 KiB */
    for (int frame = 0; frame < 100; frame++)
        put_sized(cache, &owner, frame, 1000);
    assert_int_equal(stats_of(cache).blocks, 2); /* about 60 texts a block */
    frame_text *held = frame_cache_get(cache, &owner, 1, 3);
    assert_non_null(held);
    frame_text *twice = frame_cache_get(cache, &owner, 1, 3); /* the same text, again */
    assert_ptr_equal(twice, held);
    char expected[1001];
    content_of(3, 1000, expected);
    /* 2 MB more: every text of the first blocks is evicted, frame 3 too */
    for (int frame = 100; frame < 2200; frame++)
        put_sized(cache, &owner, frame, 1000);
    assert_false(holds(cache, &owner, 3));
    assert_false(holds(cache, &owner, 4));
    assert_memory_equal(held->data, expected, 1001); /* ASan: its block is alive */
    frame_text_release(twice);
    assert_memory_equal(held->data, expected, 1001);
    frame_text_release(held); /* the block goes now (LSan: or it leaks) */
    /* a text held while the cache is freed outlives the cache too */
    held = frame_cache_get(cache, &owner, 1, 2199);
    assert_non_null(held);
    frame_cache_release(cache);
    content_of(2199, 1000, expected);
    assert_memory_equal(held->data, expected, 1001);
    frame_text_release(held);
}

/* The model of an LRU: keys[0] the least recently used. */
typedef struct {
    int keys[4096];
    int count;
} lru_model;

static void model_use(lru_model *m, int frame)
{
    int at = 0;
    while (at < m->count && m->keys[at] != frame)
        at++;
    if (at < m->count)
        memmove(&m->keys[at], &m->keys[at + 1], (size_t)(m->count - at - 1) * sizeof(int));
    else
        m->count++;
    m->keys[m->count - 1] = frame;
}

static size_t length_of(int frame)
{
    return 300 + (size_t)(frame * 7919 % 2700); /* 300 to 3000 bytes, as the clips' texts */
}

/* The cache holds exactly the model's `texts` most recent keys with their
 * contents: read from the oldest to the newest, which keeps their order. */
static void assert_model(frame_cache *cache, const void *owner, lru_model *m)
{
    size_t texts = stats_of(cache).texts;
    assert_true(texts <= (size_t)m->count);
    int first = m->count - (int)texts;
    for (int i = 0; i < m->count; i++)
        assert_int_equal(holds_content(cache, owner, m->keys[i], length_of(m->keys[i])),
                         i >= first);
    /* the ones missed are gone from the model (the cache evicted them) */
    memmove(m->keys, m->keys + first, texts * sizeof(int));
    m->count = (int)texts;
}

static void test_emptying_sparse_blocks_keeps_texts_and_order(void **state)
{
    (void)state;
    static const int owner;
    size_t limit = MIB;
    frame_cache *cache = frame_cache_new(limit);
    lru_model model = {.count = 0};
    int next = 0;
    for (int round = 0; round < 40; round++) {
        /* new texts, and one in every 8 of those already held used again:
         * the survivors of each evicted block are scattered among blocks */
        for (int k = 0; k < 60; k++, next++) {
            put_sized(cache, &owner, next, length_of(next));
            model_use(&model, next);
            frame_cache_stats stats = stats_of(cache);
            assert_true(stats.bytes <= limit);
        }
        for (int i = 0; i < model.count; i += 8) {
            int frame = model.keys[i];
            if (holds_content(cache, &owner, frame, length_of(frame)))
                model_use(&model, frame);
        }
        assert_model(cache, &owner, &model);
    }
    frame_cache_stats stats = stats_of(cache);
    assert_true(stats.moved > 0); /* blocks were emptied into the newest */
    assert_true(stats.bytes <= limit);
    /* the blocks are dense: their live texts fill more than half of all
     * but the newest two of them (the open one, one listed to be emptied) */
    size_t live = 0;
    for (int i = 0; i < model.count; i++)
        live += length_of(model.keys[i]);
    assert_true(live * 2 > (stats.blocks - 2) * 65536);
    /* a text dropped while held: the block it is in may be emptied and
     * freed meanwhile, the text read the same */
    frame_text *held = frame_cache_get(cache, &owner, 1, model.keys[model.count / 2]);
    assert_non_null(held);
    int held_frame = model.keys[model.count / 2];
    for (int k = 0; k < 2000; k++, next++)
        put_sized(cache, &owner, next, length_of(next));
    char *expected = malloc(length_of(held_frame) + 1);
    content_of(held_frame, length_of(held_frame), expected);
    assert_memory_equal(held->data, expected, length_of(held_frame) + 1);
    free(expected);
    frame_text_release(held);
    frame_cache_release(cache);
}

static void test_charge_never_exceeds_the_limit(void **state)
{
    (void)state;
    static const int a, b;
    size_t limits[] = {MIB, 2 * MIB, 300000};
    for (size_t l = 0; l < sizeof limits / sizeof *limits; l++) {
        frame_cache *cache = frame_cache_new(limits[l]);
        unsigned seed = 7;
        for (int frame = 0; frame < 3000; frame++) {
            seed = seed * 1103515245u + 12345u;
            size_t length = 100 + (seed >> 8) % 9000;
            if (frame % 97 == 0)
                length = 70000 + (seed >> 8) % 50000; /* larger than a block */
            put_sized(cache, frame % 2 ? &a : &b, frame, length);
            if (frame % 3 == 0) /* hits keep survivors in old blocks */
                frame_text_release(frame_cache_get(cache, &a, 1, frame / 2 | 1));
            if (frame == 1500)
                frame_cache_drop_owner(cache, &b);
            frame_cache_stats stats = stats_of(cache);
            assert_true(stats.bytes <= limits[l]);
            assert_true(stats.bytes >= stats.texts * 100); /* every text counted */
        }
        frame_cache_set_limit(cache, limits[l] / 3);
        assert_true(stats_of(cache).bytes <= limits[l] / 3);
        frame_cache_set_limit(cache, 0);
        frame_cache_stats stats = stats_of(cache);
        assert_int_equal(stats.bytes, 0);
        assert_int_equal(stats.texts, 0);
        assert_int_equal(stats.blocks, 0);
        frame_cache_release(cache);
    }
}

static void test_text_larger_than_a_block(void **state)
{
    (void)state;
    static const int owner;
    frame_cache *cache = frame_cache_new(4 * MIB);
    put_sized(cache, &owner, 0, 1000);
    put_sized(cache, &owner, 1, 200000); /* a block of its own */
    put_sized(cache, &owner, 2, 1000);   /* back in the shared block */
    frame_cache_stats stats = stats_of(cache);
    assert_int_equal(stats.texts, 3);
    assert_int_equal(stats.blocks, 2);
    assert_true(stats.bytes >= 65536 + 200000);
    assert_true(holds_content(cache, &owner, 1, 200000));
    frame_text *held = frame_cache_get(cache, &owner, 1, 1);
    assert_true(holds_content(cache, &owner, 0, 1000));
    assert_true(holds_content(cache, &owner, 2, 1000));
    /* evicted (the oldest now) while held: still readable, then freed */
    for (int frame = 3; frame < 100; frame++)
        put_sized(cache, &owner, frame, 50000);
    assert_false(holds(cache, &owner, 1));
    char *expected = malloc(200001);
    content_of(1, 200000, expected);
    assert_memory_equal(held->data, expected, 200001);
    free(expected);
    frame_text_release(held);
    /* larger than the limit: handed back, not kept */
    put_sized(cache, &owner, 100, 5 * MIB);
    assert_false(holds(cache, &owner, 100));
    assert_true(stats_of(cache).bytes <= 4 * MIB);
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
        cmocka_unit_test(test_held_text_pins_its_block),
        cmocka_unit_test(test_emptying_sparse_blocks_keeps_texts_and_order),
        cmocka_unit_test(test_charge_never_exceeds_the_limit),
        cmocka_unit_test(test_text_larger_than_a_block),
        cmocka_unit_test(test_store_serves_replaced_clip_fresh),
        cmocka_unit_test(test_store_threads),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}

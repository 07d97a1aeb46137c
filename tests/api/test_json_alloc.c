/* test_json_alloc.c - jansson's allocator of the daemon (src/api/json_alloc.{h,c}).
 *
 * Installed before anything else, as main does. Documents of many sizes
 * round-trip; freed small blocks are kept and handed out again, never
 * beyond their usable size and never more than JSON_ALLOC_KEEP per class;
 * a jansson text goes to plain free(); a thread's kept blocks are freed at
 * its exit (LeakSanitizer checks at the end of the run).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include <jansson.h>
#include <malloc.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#include "api/json_alloc.h"

/* An object with strings of every length 0 .. n - 1 and numbers. */
static json_t *document(int n)
{
    json_t *object = json_object();
    for (int i = 0; i < n; i++) {
        char key[16], *text = malloc((size_t)i + 1);
        assert_non_null(text);
        memset(text, 'a' + i % 26, (size_t)i);
        text[i] = '\0';
        snprintf(key, sizeof key, "k%d", i);
        assert_int_equal(json_object_set_new(object, key,
                                             json_pack("[s, f, i]", text, i * 0.25, i)), 0);
        free(text);
    }
    return object;
}

static void test_documents_round_trip(void **state)
{
    (void)state;
    for (int round = 0; round < 3; round++)
        for (int n = 0; n < 200; n += 13) {
            json_t *expected = document(n);
            char *text = json_dumps(expected, JSON_COMPACT);
            assert_non_null(text);
            json_error_t error;
            json_t *back = json_loads(text, 0, &error);
            assert_non_null(back);
            assert_true(json_equal(back, expected));
            free(text); /* a jansson text is a plain malloc block */
            json_decref(back);
            json_decref(expected);
        }
}

static void test_blocks_reused_within_their_size(void **state)
{
    (void)state;
    void *blocks[JSON_ALLOC_KEEP * 2];
    for (size_t size = 1; size <= JSON_ALLOC_SMALL_BYTES + 40; size++) {
        for (int i = 0; i < JSON_ALLOC_KEEP * 2; i++) {
            blocks[i] = json_alloc_malloc(size);
            assert_non_null(blocks[i]);
            assert_true(malloc_usable_size(blocks[i]) >= size);
            memset(blocks[i], 0x5a, size); /* ASan: all of it is the caller's */
        }
        for (int i = 0; i < JSON_ALLOC_KEEP * 2; i++)
            json_alloc_free(blocks[i]);
        assert_true(json_alloc_kept() <= (size_t)JSON_ALLOC_KEEP * JSON_ALLOC_SMALL_BYTES / 16);
    }
    /* a kept block comes back for a request of its class */
    void *block = json_alloc_malloc(20);
    size_t kept = json_alloc_kept();
    json_alloc_free(block);
    assert_int_equal(json_alloc_kept(), kept + 1);
    assert_ptr_equal(json_alloc_malloc(20), block);
    assert_int_equal(json_alloc_kept(), kept);
    json_alloc_free(block);
    /* blocks from plain malloc may come back through json_alloc_free */
    json_alloc_free(malloc(24));
    json_alloc_free(NULL);
}

static void *parse_and_free(void *arg)
{
    (void)arg;
    for (int i = 0; i < 20; i++) {
        json_t *doc = document(40);
        json_decref(doc);
    }
    return (void *)(uintptr_t)json_alloc_kept();
}

static void test_thread_exit_frees_kept_blocks(void **state)
{
    (void)state;
    for (int t = 0; t < 4; t++) {
        pthread_t thread;
        assert_int_equal(pthread_create(&thread, NULL, parse_and_free, NULL), 0);
        void *kept = NULL;
        assert_int_equal(pthread_join(thread, &kept), 0);
        assert_true((uintptr_t)kept > 0); /* it kept some; LeakSanitizer sees them freed */
    }
}

int main(void)
{
    json_alloc_install();
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_documents_round_trip),
        cmocka_unit_test(test_blocks_reused_within_their_size),
        cmocka_unit_test(test_thread_exit_frees_kept_blocks),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}

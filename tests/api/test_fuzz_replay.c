/* test_fuzz_replay.c - every fuzz harness (tests/fuzz/) run on its seeds
 * and on every input a fuzzer found, under the normal sanitizer build.
 *
 * The harnesses are included with BVHD_FUZZ_REPLAY defined, so their
 * checks (an abort on a broken contract) and ASan/UBSan run here with gcc
 * on each file of tests/fuzz/corpus/NAME/ (the seeds) and
 * tests/data/fuzz/NAME/ (what fuzzing found: each one failed before its
 * fix). A crash found by `make fuzz` is kept by copying it into
 * tests/data/fuzz/NAME/ under a name that says what it was. Paths are
 * relative to the project root, where make runs the tests. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include <dirent.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define BVHD_FUZZ_REPLAY 1
#include "../fuzz/fuzz_bvh_parse.c"
#include "../fuzz/fuzz_config.c"
#include "../fuzz/fuzz_keyframes.c"
#include "../fuzz/fuzz_request.c"
#include "../fuzz/fuzz_session.c"

typedef int (*fuzz_one)(const uint8_t *data, size_t size);

static int by_name(const void *a, const void *b)
{
    return strcmp(*(char *const *)a, *(char *const *)b);
}

/* Run `one` on every file of `dir` in name order; returns how many (0 when
 * the folder is absent). */
static int replay_dir(const char *dir, fuzz_one one)
{
    DIR *d = opendir(dir);
    if (d == NULL)
        return 0;
    char *names[4096];
    int count = 0;
    for (struct dirent *e; (e = readdir(d)) != NULL && count < 4096;)
        if (e->d_name[0] != '.')
            names[count++] = strdup(e->d_name);
    closedir(d);
    qsort(names, (size_t)count, sizeof names[0], by_name);
    for (int i = 0; i < count; i++) {
        char path[1024];
        snprintf(path, sizeof path, "%s/%s", dir, names[i]);
        char *text;
        size_t length;
        if (files_read_all(path, &text, &length))
            fail_msg("cannot read %s", path);
        /* an exact-size copy, as libFuzzer gives: a read past the end is
         * ASan's to see, not hidden by a NUL or slack after the text */
        uint8_t *data = malloc(length ? length : 1);
        assert_non_null(data);
        memcpy(data, text, length);
        free(text);
        one(data, length);
        free(data);
        free(names[i]);
    }
    return count;
}

/* The seeds must be there; the found inputs may be none yet. */
static void replay(const char *name, fuzz_one one)
{
    char dir[256];
    snprintf(dir, sizeof dir, "tests/fuzz/corpus/%s", name);
    int seeds = replay_dir(dir, one);
    if (seeds == 0)
        fail_msg("no seeds in %s (run the tests from the project root)", dir);
    snprintf(dir, sizeof dir, "tests/data/fuzz/%s", name);
    replay_dir(dir, one);
}

static void test_bvh_parse(void **state)
{
    (void)state;
    replay("bvh_parse", fuzz_bvh_parse_one);
    assert_true(replay_dir("tests/data/malformed", fuzz_bvh_parse_one) > 0);
}

static void test_request(void **state)
{
    (void)state;
    replay("request", fuzz_request_one);
}

static void test_config(void **state)
{
    (void)state;
    replay("config", fuzz_config_one);
}

static void test_keyframes(void **state)
{
    (void)state;
    replay("keyframes", fuzz_keyframes_one);
}

static void test_session(void **state)
{
    (void)state;
    replay("session", fuzz_session_one);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_bvh_parse), cmocka_unit_test(test_request),
        cmocka_unit_test(test_config),    cmocka_unit_test(test_keyframes),
        cmocka_unit_test(test_session),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}

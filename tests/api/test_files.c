/* test_files.c - files_read_all and files_populate (server/files.c): a
 * whole file read back byte for byte at sizes around the populate
 * threshold and page boundaries, files_populate leaving what a buffer
 * holds as it is, and (where the kernel has MADV_POPULATE_WRITE) taking
 * the page faults off the first writes to a new buffer. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/resource.h>
#include <unistd.h>

#include "server/files.h"

static uint32_t next(uint32_t *state)
{
    *state ^= *state << 13;
    *state ^= *state >> 17;
    *state ^= *state << 5;
    return *state;
}

/* Every size around the threshold and a page, and a few MiB: the bytes
 * (NUL included) come back as written, with a NUL after them. */
static void test_read_all_gives_the_bytes(void **state)
{
    (void)state;
    char path[] = "/tmp/bvhd-test-files-XXXXXX";
    int fd = mkstemp(path);
    assert_true(fd >= 0);
    close(fd);
    const size_t sizes[] = {0, 1, 4095, 4096, 4097, FILES_POPULATE_MIN - 1, FILES_POPULATE_MIN,
                            FILES_POPULATE_MIN + 1, 3 * 4096 + 17, 1u << 20, (3u << 20) + 5};
    uint32_t seed = 0x5eed;
    for (size_t k = 0; k < sizeof sizes / sizeof sizes[0]; k++) {
        size_t n = sizes[k];
        unsigned char *bytes = malloc(n ? n : 1);
        assert_non_null(bytes);
        for (size_t i = 0; i < n; i++)
            bytes[i] = (unsigned char)(next(&seed) % 7 == 0 ? 0 : next(&seed));
        FILE *file = fopen(path, "wb");
        assert_non_null(file);
        assert_int_equal(fwrite(bytes, 1, n, file), n);
        assert_int_equal(fclose(file), 0);
        char *data = NULL;
        size_t length = 12345;
        assert_int_equal(files_read_all(path, &data, &length), 0);
        assert_int_equal(length, n);
        assert_memory_equal(data, bytes, n);
        assert_int_equal(data[n], '\0');
        free(data);
        free(bytes);
    }
    unlink(path);
}

/* files_populate on what a buffer already holds, at unaligned starts and
 * ends, below the threshold and on NULL: nothing changes. */
static void test_populate_keeps_the_contents(void **state)
{
    (void)state;
    size_t n = 1u << 20;
    unsigned char *buffer = malloc(n + 64);
    assert_non_null(buffer);
    uint32_t seed = 77;
    for (size_t i = 0; i < n + 64; i++)
        buffer[i] = (unsigned char)next(&seed);
    unsigned char *copy = malloc(n + 64);
    assert_non_null(copy);
    memcpy(copy, buffer, n + 64);
    files_populate(buffer, n + 64);
    files_populate(buffer + 1, n - 3);
    files_populate(buffer + 4095, FILES_POPULATE_MIN);
    files_populate(buffer, 100);
    files_populate(NULL, n);
    assert_memory_equal(buffer, copy, n + 64);
    free(copy);
    free(buffer);
}

static long minor_faults(void)
{
    struct rusage usage;
    assert_int_equal(getrusage(RUSAGE_SELF, &usage), 0);
    return usage.ru_minflt;
}

/* The page faults of the first write to every page of a new 8 MiB mapping
 * (its own, so no allocator has touched it), with and without
 * files_populate first. */
static long faults_writing(int populate)
{
    size_t n = 8u << 20;
    unsigned char *buffer = mmap(NULL, n, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    assert_true(buffer != MAP_FAILED);
    if (populate)
        files_populate(buffer, n);
    long before = minor_faults();
    for (size_t i = 0; i < n; i += 4096)
        buffer[i] = (unsigned char)i;
    long faults = minor_faults() - before;
    assert_int_equal(munmap(buffer, n), 0);
    return faults;
}

static void test_populate_takes_the_faults(void **state)
{
    (void)state;
#if defined(__linux__) && defined(MADV_POPULATE_WRITE)
    /* does this kernel have the call (5.14 and later)? */
    long page = sysconf(_SC_PAGESIZE);
    void *probe = mmap(NULL, (size_t)page, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    assert_true(probe != MAP_FAILED);
    int supported = madvise(probe, (size_t)page, MADV_POPULATE_WRITE) == 0;
    munmap(probe, (size_t)page);
    if (!supported) {
        print_message("SKIP: this kernel has no MADV_POPULATE_WRITE (%s); files_populate is a "
                      "no-op here\n", strerror(errno));
        skip();
    }
    long without = faults_writing(0), with = faults_writing(1);
    print_message("first writes to 8 MiB: %ld page faults, %ld after files_populate\n", without,
                  with);
    /* 2048 pages: about one fault each without (fewer with huge pages);
     * with, the faults left are the sanitizer's shadow memory's */
    assert_true(with * 4 < without);
#else
    skip();
#endif
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_read_all_gives_the_bytes),
        cmocka_unit_test(test_populate_keeps_the_contents),
        cmocka_unit_test(test_populate_takes_the_faults),
    };
    return cmocka_run_group_tests_name("files", tests, NULL, NULL);
}

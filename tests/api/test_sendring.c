/* test_sendring.c - batched sends through io_uring (server/sendring.c) on
 * real sockets: what the peers read, a full socket answering -EAGAIN, a
 * short send, a closed peer, and a flush that never waits for room.
 * Skips (with a message) where the kernel refuses io_uring; the stream
 * then writes through libwebsockets (tests/e2e/stream.test.mjs covers it). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <errno.h>
#include <fcntl.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#include "server/sendring.h"

enum { PAIRS = 3 };

typedef struct {
    int calls;
    long results[8];
} outcomes;

/* the tag is the index of the send in the test */
static void record(void *tag, long result, void *context)
{
    outcomes *o = context;
    o->results[(intptr_t)tag] = result;
    o->calls++;
}

static sendring *ring_or_skip(unsigned entries)
{
    sendring *r = NULL;
    bvhd_error err = {0};
    if (sendring_new(entries, &r, &err) != 0) {
        print_message("skipped: %s (the stream writes through libwebsockets then)\n", err.message);
        return NULL;
    }
    return r;
}

static void nonblocking(int fd)
{
    assert_int_equal(fcntl(fd, F_SETFL, fcntl(fd, F_GETFL) | O_NONBLOCK), 0);
}

static void test_sends_reach_their_peers(void **state)
{
    (void)state;
    sendring *r = ring_or_skip(8);
    if (r == NULL)
        skip();
    int fds[PAIRS][2];
    char messages[PAIRS][48];
    for (int k = 0; k < PAIRS; k++) {
        assert_int_equal(socketpair(AF_UNIX, SOCK_STREAM, 0, fds[k]), 0);
        snprintf(messages[k], sizeof messages[k], "frame %d for peer %d", 100 + k, k);
        assert_true(sendring_add(r, fds[k][0], messages[k], strlen(messages[k]), (void *)(intptr_t)k));
    }
    assert_int_equal(sendring_queued(r), PAIRS);
    outcomes o = {0};
    sendring_flush(r, record, &o);
    assert_int_equal(o.calls, PAIRS);
    assert_int_equal(sendring_queued(r), 0);
    for (int k = 0; k < PAIRS; k++) {
        assert_int_equal(o.results[k], (long)strlen(messages[k]));
        char got[64];
        ssize_t n = recv(fds[k][1], got, sizeof got, MSG_DONTWAIT);
        assert_int_equal(n, (ssize_t)strlen(messages[k]));
        assert_memory_equal(got, messages[k], (size_t)n);
        close(fds[k][0]);
        close(fds[k][1]);
    }
    /* an empty flush calls nothing */
    sendring_flush(r, record, &o);
    assert_int_equal(o.calls, PAIRS);
    sendring_free(r);
}

static void test_full_short_and_closed_sockets(void **state)
{
    (void)state;
    sendring *r = ring_or_skip(4);
    if (r == NULL)
        skip();
    int full[2], roomy[2], gone[2];
    assert_int_equal(socketpair(AF_UNIX, SOCK_STREAM, 0, full), 0);
    assert_int_equal(socketpair(AF_UNIX, SOCK_STREAM, 0, roomy), 0);
    assert_int_equal(socketpair(AF_UNIX, SOCK_STREAM, 0, gone), 0);
    nonblocking(full[0]);
    nonblocking(roomy[0]);
    static char chunk[4096];
    while (send(full[0], chunk, sizeof chunk, MSG_DONTWAIT) > 0) {
    }
    assert_int_equal(errno, EAGAIN);
    close(gone[1]);
    /* more than a socket holds: the kernel takes part of it */
    size_t big_length = 64u << 20;
    char *big = calloc(1, big_length);
    assert_non_null(big);
    assert_true(sendring_add(r, full[0], "x", 1, (void *)0));
    assert_true(sendring_add(r, roomy[0], big, big_length, (void *)1));
    assert_true(sendring_add(r, gone[0], "y", 1, (void *)2));
    assert_true(sendring_add(r, roomy[0], "z", 1, (void *)3));
    assert_false(sendring_add(r, roomy[0], "w", 1, (void *)4)); /* 4 entries: full */
    outcomes o = {0};
    sendring_flush(r, record, &o); /* returns: nobody reads, and no send waits for room */
    assert_int_equal(o.calls, 4);
    assert_int_equal(o.results[0], -EAGAIN);
    assert_true(o.results[1] > 0 && o.results[1] < (long)big_length);
    assert_int_equal(o.results[2], -EPIPE);
    assert_int_equal(o.results[3], -EAGAIN); /* the short send filled it */
    /* the ring takes sends again after a flush */
    assert_true(sendring_add(r, roomy[1], "v", 1, (void *)0));
    sendring_flush(r, record, &o);
    assert_int_equal(o.results[0], 1);
    free(big);
    for (int k = 0; k < 2; k++) {
        close(full[k]);
        close(roomy[k]);
    }
    close(gone[0]);
    sendring_free(r);
}

static void test_refuses_sizes_outside_its_range(void **state)
{
    (void)state;
    sendring *r = (sendring *)1;
    bvhd_error err = {0};
    assert_int_equal(sendring_new(0, &r, &err), BVHD_E_ARGUMENT);
    assert_null(r);
    assert_int_equal(sendring_new(4097, &r, &err), BVHD_E_ARGUMENT);
    sendring_free(NULL);
}

int main(void)
{
    alarm(60); /* a flush that waited for room would hang here: fail instead */
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_sends_reach_their_peers),
        cmocka_unit_test(test_full_short_and_closed_sockets),
        cmocka_unit_test(test_refuses_sizes_outside_its_range),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}

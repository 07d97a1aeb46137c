/* sendring.c - a batch of socket sends in one system call, on liburing. */
#include "server/sendring.h"

#include <errno.h>
#include <liburing.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>

struct sendring {
    struct io_uring ring;
    unsigned entries;
    size_t queued;                 /* each send's tag rides in its request's user_data */
};

int sendring_new(unsigned entries, sendring **ring_out, bvhd_error *err)
{
    *ring_out = NULL;
    if (entries < 1 || entries > 4096)
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0, "a send ring holds 1 .. 4096 sends");
    sendring *r = calloc(1, sizeof *r);
    if (r == NULL)
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    /* the completion queue holds twice the submission queue by default,
     * so a flush of `entries` sends never overflows it */
    int rc = io_uring_queue_init(entries, &r->ring, 0);
    if (rc < 0) {
        free(r);
        return bvhd_error_set(err, BVHD_E_IO, 0, 0, "io_uring is not available: %s",
                              strerror(-rc));
    }
    /* kernels 5.1 .. 5.5 make a ring but have no IORING_OP_SEND (nor the
     * probe, which came with it in 5.6): every send would fail. The probe
     * is an io_uring_register call, which a seccomp profile may refuse
     * alone: then the ring is not used either */
    struct io_uring_probe *probe = io_uring_get_probe_ring(&r->ring);
    bool sends = probe && io_uring_opcode_supported(probe, IORING_OP_SEND);
    io_uring_free_probe(probe);
    if (!sends) {
        io_uring_queue_exit(&r->ring);
        free(r);
        return bvhd_error_set(err, BVHD_E_IO, 0, 0,
                              "io_uring is not available: no send operation (Linux 5.6 "
                              "brought it), or its probe (io_uring_register) is refused");
    }
    r->entries = entries;
    *ring_out = r;
    return 0;
}

void sendring_free(sendring *r)
{
    if (r == NULL)
        return;
    io_uring_queue_exit(&r->ring);
    free(r);
}

bool sendring_add(sendring *r, int fd, const void *bytes, size_t length, void *tag)
{
    if (r->queued == r->entries)
        return false;
    struct io_uring_sqe *sqe = io_uring_get_sqe(&r->ring);
    if (sqe == NULL)
        return false;
    r->queued++;
    /* MSG_DONTWAIT: the request never waits for room in the socket (io_uring
     * marks it not to be retried), so it completes inside the submit; kernels
     * before about 5.8 retry an -EAGAIN once on a worker thread, with the same
     * flag, so the result comes a moment later, never waiting for the peer */
    io_uring_prep_send(sqe, fd, bytes, length, MSG_DONTWAIT | MSG_NOSIGNAL);
    io_uring_sqe_set_data(sqe, tag);
    return true;
}

size_t sendring_queued(const sendring *r)
{
    return r->queued;
}

void sendring_flush(sendring *r, sendring_done done, void *context)
{
    size_t left = r->queued, submitted = 0;
    if (left == 0)
        return;
    /* one system call submits them all, and each has its result when it
     * returns (every send completes in the submit: see sendring_add), so
     * the waits below find them without another call; a kernel short of
     * memory may take only part of them, and the rest go in as results
     * free room */
    int rc, stalls = 0;
    do
        rc = io_uring_submit(&r->ring);
    while (rc == -EINTR);
    if (rc > 0)
        submitted += (size_t)rc;
    while (left > 0) {
        struct io_uring_cqe *cqe;
        if (submitted < left && io_uring_sq_ready(&r->ring) > 0) {
            rc = io_uring_submit(&r->ring);
            if (rc > 0) {
                submitted += (size_t)rc;
                stalls = 0;
            } else if (submitted == 0) {
                /* nothing in flight and nothing taken (the kernel short of
                 * memory): try again for a second, then give up on a ring
                 * whose queued sends' fate can never be learnt */
                if (++stalls > 1000) {
                    fprintf(stderr, "bvhd: io_uring_submit took none of %zu sends for 1 s: %s\n",
                            left, rc < 0 ? strerror(-rc) : "no reason given");
                    abort();
                }
                nanosleep(&(struct timespec){0, 1000000}, NULL);
                continue;
            }
        }
        rc = io_uring_wait_cqe(&r->ring, &cqe);
        if (rc == -EINTR)
            continue;
        if (rc < 0) { /* no way to learn the sends' fate: the ring is broken */
            fprintf(stderr, "bvhd: io_uring_wait_cqe: %s\n", strerror(-rc));
            abort();
        }
        void *tag = io_uring_cqe_get_data(cqe);
        long result = cqe->res;
        io_uring_cqe_seen(&r->ring, cqe);
        left--;
        submitted--;
        done(tag, result, context);
    }
    r->queued = 0;
}

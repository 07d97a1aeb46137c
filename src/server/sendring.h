/* sendring.h - a batch of socket sends in one system call (io_uring).
 *
 * A stream thread writes a frame to each of thousands of connections at one
 * tick. One send() each pays a system call each, and on a virtual machine
 * that entry and exit is a good part of what the kernel charges for a small
 * send. A sendring queues the batch's sends and submits them together: the
 * kernel runs each at once (MSG_DONTWAIT: a full socket answers -EAGAIN
 * instead of waiting for room), so sendring_flush returns with every
 * result, and each connection's state is settled before anything else
 * writes to it.
 *
 * One thread owns a ring. Nothing here knows WebSocket: the caller queues
 * bytes (server/stream.c queues whole frames, header included) and decides
 * what a short send means. io_uring may be missing or unable to send (a
 * kernel before 5.6, whose ring has no IORING_OP_SEND; a container's
 * seccomp profile; kernel.io_uring_disabled): sendring_new says so, and the
 * caller writes the way it did without a ring.
 */
#ifndef BVHD_SERVER_SENDRING_H
#define BVHD_SERVER_SENDRING_H

#include <stdbool.h>
#include <stddef.h>

#include "core/error.h"

typedef struct sendring sendring;

/* The result of one queued send: the bytes the socket took (fewer than
 * queued when it filled), or -errno (-EAGAIN: it took none). */
typedef void (*sendring_done)(void *tag, long result, void *context);

/* A ring for up to `entries` sends between flushes (1 .. 4096): 0, or
 * BVHD_E_IO with the kernel's reason when io_uring cannot be used
 * here. */
int sendring_new(unsigned entries, sendring **ring_out, bvhd_error *err);
/* Free a ring; every queued send must have been flushed. NULL is ignored. */
void sendring_free(sendring *ring);

/* Queue a send of `length` bytes at `bytes` to socket `fd`; the bytes must
 * stay as they are until the flush. false when the ring is full (flush
 * first). */
bool sendring_add(sendring *ring, int fd, const void *bytes, size_t length, void *tag);
/* Sends queued and not flushed. */
size_t sendring_queued(const sendring *ring);
/* Submit every queued send in one system call and call `done` once for
 * each with its result (in no set order), before returning. */
void sendring_flush(sendring *ring, sendring_done done, void *context);

#endif

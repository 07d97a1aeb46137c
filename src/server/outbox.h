/* outbox.h - the control messages waiting for one stream connection: a
 * fixed ring of grid_frame references (grid.h), written in order before
 * the connection's waiting frame. No libwebsockets here (stream.c writes
 * them); one connection's ring is used by the service thread only.
 */
#ifndef BVHD_SERVER_OUTBOX_H
#define BVHD_SERVER_OUTBOX_H

#include <stdbool.h>
#include <stddef.h>

#include "server/grid.h"

typedef struct {
    grid_frame **slots;      /* capacity slots, count of them in use from head */
    int head, count, capacity;
} outbox;

/* An empty ring of `capacity` slots. Returns false when out of memory (the
 * ring is then empty with no slots, and outbox_fini is still safe). */
bool outbox_init(outbox *o, int capacity);
/* Release every message still waiting and free the slots. */
void outbox_fini(outbox *o);

/* Append a reference to `message` (taken over). Returns false, releasing
 * it, when the ring is full or message is NULL. */
bool outbox_push(outbox *o, grid_frame *message);
/* The message to write next, or NULL when none waits. */
grid_frame *outbox_front(const outbox *o);
/* Release the front message (written). */
void outbox_pop(outbox *o);

/* A new text message (one reference) holding a copy of text[0 .. length),
 * with the WebSocket headroom of grid frames; NULL when out of memory. */
grid_frame *outbox_text_new(const char *text, size_t length);

#endif

/* outbox.c - a ring of control messages for one stream connection. */
#include "server/outbox.h"

#include <stdlib.h>
#include <string.h>

bool outbox_init(outbox *o, int capacity)
{
    *o = (outbox){.slots = calloc((size_t)capacity, sizeof *o->slots)};
    if (o->slots)
        o->capacity = capacity;
    return o->slots != NULL;
}

void outbox_fini(outbox *o)
{
    while (o->count)
        outbox_pop(o);
    free(o->slots);
    *o = (outbox){0};
}

bool outbox_push(outbox *o, grid_frame *message)
{
    if (o->count == o->capacity || message == NULL) {
        grid_frame_release(message);
        return false;
    }
    o->slots[(o->head + o->count) % o->capacity] = message;
    o->count++;
    return true;
}

grid_frame *outbox_front(const outbox *o)
{
    return o->count ? o->slots[o->head] : NULL;
}

void outbox_pop(outbox *o)
{
    if (o->count == 0)
        return;
    grid_frame_release(o->slots[o->head]);
    o->slots[o->head] = NULL;
    o->head = (o->head + 1) % o->capacity;
    o->count--;
}

grid_frame *outbox_text_new(const char *text, size_t length)
{
    grid_frame *f = grid_frame_new(length);
    if (f) {
        memcpy(f->bytes, text, length);
        f->length = length;
    }
    return f;
}

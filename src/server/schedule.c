/* schedule.c - a binary min-heap of schedule items on due time.
 *
 * Each heap slot carries its item's due time beside the pointer, so
 * ordering the heap reads one contiguous array and touches an item only to
 * record its new place (the items live in their connections, scattered in
 * memory: comparing through the pointers was a cache miss per step, 5 % of
 * the stream thread's samples at 500 streams).
 */
#include "server/schedule.h"

#include <stdlib.h>

static void place(schedule *s, size_t i, schedule_slot slot)
{
    s->heap[i] = slot;
    slot.item->index = (long)i;
}

/* Move the slot at i up or down to where it belongs (a hole moves, the
 * slot is written once). */
static void fix(schedule *s, size_t i)
{
    schedule_slot moving = s->heap[i];
    while (i > 0 && moving.due < s->heap[(i - 1) / 2].due) {
        place(s, i, s->heap[(i - 1) / 2]);
        i = (i - 1) / 2;
    }
    for (;;) {
        size_t child = 2 * i + 1;
        if (child >= s->count)
            break;
        if (child + 1 < s->count && s->heap[child + 1].due < s->heap[child].due)
            child++;
        if (!(s->heap[child].due < moving.due))
            break;
        place(s, i, s->heap[child]);
        i = child;
    }
    place(s, i, moving);
}

void schedule_remove(schedule *s, schedule_item *item)
{
    if (item->index < 0)
        return;
    size_t i = (size_t)item->index;
    item->index = -1;
    if (i != --s->count) {
        s->heap[i] = s->heap[s->count];
        s->heap[i].item->index = (long)i;
        fix(s, i);
    }
}

bool schedule_put(schedule *s, schedule_item *item, double due)
{
    item->due = due;
    if (item->index >= 0) {
        s->heap[item->index].due = due;
        fix(s, (size_t)item->index);
        return true;
    }
    if (s->count == s->capacity) {
        size_t capacity = s->capacity ? s->capacity * 2 : 256;
        schedule_slot *grown = realloc(s->heap, capacity * sizeof *grown);
        if (grown == NULL)
            return false;
        s->heap = grown;
        s->capacity = capacity;
    }
    s->heap[s->count] = (schedule_slot){due, item};
    item->index = (long)s->count++;
    fix(s, s->count - 1);
    return true;
}

schedule_item *schedule_first(const schedule *s)
{
    return s->count ? s->heap[0].item : NULL;
}

void schedule_fini(schedule *s)
{
    free(s->heap);
    s->heap = NULL;
    s->count = s->capacity = 0;
}

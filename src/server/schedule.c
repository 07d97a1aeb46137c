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

/* Move `moving` down from slot i to where it belongs below it. */
static void sift_down(schedule *s, size_t i, schedule_slot moving)
{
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

/* Move the slot at i up or down to where it belongs (a hole moves, the
 * slot is written once). */
static void fix(schedule *s, size_t i)
{
    schedule_slot moving = s->heap[i];
    while (i > 0 && moving.due < s->heap[(i - 1) / 2].due) {
        place(s, i, s->heap[(i - 1) / 2]);
        i = (i - 1) / 2;
    }
    sift_down(s, i, moving);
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

/* The items live in their connections, out of cache by the time they are
 * due: while writing one, ask for the one AHEAD slots on. */
enum { AHEAD = 8 };

size_t schedule_take(schedule *s, double limit, schedule_item **out, size_t max)
{
    size_t due = 0;
    for (size_t i = 0; i < s->count; i++)
        due += s->heap[i].due <= limit;
    if (due > max)
        due = max;
    size_t taken = 0;
    size_t log2n = 1;
    while ((size_t)1 << log2n < s->count)
        log2n++;
    if (due * log2n < s->count) { /* a few of many: one by one, O(due log n) */
        while (taken < due) {
            schedule_item *first = s->heap[0].item;
            schedule_remove(s, first);
            out[taken++] = first;
        }
        return taken;
    }
    /* most of them: split the array in one pass, then rebuild the heap of
     * what is left (Floyd: sift down from the last parent), O(n) */
    size_t kept = 0;
    for (size_t i = 0; i < s->count; i++) {
        if (i + AHEAD < s->count)
            __builtin_prefetch(s->heap[i + AHEAD].item, 1);
        schedule_slot slot = s->heap[i];
        if (slot.due <= limit && taken < due) {
            slot.item->index = -1;
            out[taken++] = slot.item;
        } else {
            slot.item->index = (long)kept;
            s->heap[kept++] = slot;
        }
    }
    s->count = kept;
    for (size_t i = kept / 2; i-- > 0;)
        sift_down(s, i, s->heap[i]);
    return taken;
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

/* schedule.c - a binary min-heap of schedule items on due time. */
#include "server/schedule.h"

#include <stdlib.h>

static bool earlier(const schedule *s, size_t a, size_t b)
{
    return s->heap[a]->due < s->heap[b]->due;
}

static void swap(schedule *s, size_t a, size_t b)
{
    schedule_item *t = s->heap[a];
    s->heap[a] = s->heap[b];
    s->heap[b] = t;
    s->heap[a]->index = (long)a;
    s->heap[b]->index = (long)b;
}

/* Restore the heap order around position i (up, then down). */
static void fix(schedule *s, size_t i)
{
    for (; i > 0 && earlier(s, i, (i - 1) / 2); i = (i - 1) / 2)
        swap(s, i, (i - 1) / 2);
    for (;;) {
        size_t left = 2 * i + 1, right = left + 1, least = i;
        if (left < s->count && earlier(s, left, least))
            least = left;
        if (right < s->count && earlier(s, right, least))
            least = right;
        if (least == i)
            return;
        swap(s, i, least);
        i = least;
    }
}

void schedule_remove(schedule *s, schedule_item *item)
{
    if (item->index < 0)
        return;
    size_t i = (size_t)item->index;
    item->index = -1;
    if (i != --s->count) {
        s->heap[i] = s->heap[s->count];
        s->heap[i]->index = (long)i;
        fix(s, i);
    }
}

bool schedule_put(schedule *s, schedule_item *item, double due)
{
    if (item->index >= 0) {
        item->due = due;
        fix(s, (size_t)item->index);
        return true;
    }
    if (s->count == s->capacity) {
        size_t capacity = s->capacity ? s->capacity * 2 : 256;
        schedule_item **grown = realloc(s->heap, capacity * sizeof *grown);
        if (grown == NULL)
            return false;
        s->heap = grown;
        s->capacity = capacity;
    }
    item->due = due;
    item->index = (long)s->count;
    s->heap[s->count++] = item;
    fix(s, s->count - 1);
    return true;
}

schedule_item *schedule_first(const schedule *s)
{
    return s->count ? s->heap[0] : NULL;
}

void schedule_fini(schedule *s)
{
    free(s->heap);
    s->heap = NULL;
    s->count = s->capacity = 0;
}

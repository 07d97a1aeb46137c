/* schedule.h - which stream connection is due next: a min-heap on due time.
 *
 * Each stream thread keeps one timer, for the first item, instead of one
 * timer per connection (libwebsockets keeps its timers in a sorted list, so
 * thousands of per-connection timers cost a walk of that list per frame).
 * Items are embedded in their owner (container_of). One thread uses a
 * schedule; nothing here locks or reads a clock.
 */
#ifndef BVHD_SERVER_SCHEDULE_H
#define BVHD_SERVER_SCHEDULE_H

#include <stdbool.h>
#include <stddef.h>

typedef struct {
    double due;    /* seconds, on the caller's clock */
    long index;    /* place in the heap; -1: not scheduled */
} schedule_item;

/* A heap slot: the item's due time (a copy, kept equal) and the item. */
typedef struct {
    double due;
    schedule_item *item;
} schedule_slot;

typedef struct {
    schedule_slot *heap;
    size_t count, capacity;
} schedule;

/* A zeroed schedule is empty; a zeroed item must get index -1 first. */
#define SCHEDULE_ITEM_INIT {0.0, -1}

/* Put item in the schedule at `due` (moving it when already there).
 * Returns false when out of memory (the item is then not scheduled). */
bool schedule_put(schedule *s, schedule_item *item, double due);

/* Take item out; nothing when it is not scheduled. */
void schedule_remove(schedule *s, schedule_item *item);

/* The item due first, or NULL when none is scheduled. */
schedule_item *schedule_first(const schedule *s);

/* Take up to `max` of the items due at or before `limit` out of the
 * schedule into out[] (in no promised order; each gets index -1) and
 * return how many. The rest stay scheduled. It reads the heap's due times,
 * which are contiguous, and touches each taken item once: a batch of n
 * items all due costs O(n), where taking them one by one moved each
 * replacement down the whole heap. */
size_t schedule_take(schedule *s, double limit, schedule_item **out, size_t max);

/* Free the heap (the items are the caller's). */
void schedule_fini(schedule *s);

#endif

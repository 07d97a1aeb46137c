/* test_schedule.c - the stream's due-time heap (server/schedule.c) against
 * a model: random puts, moves, removes and takes of what is due, checked
 * after each step (every item's place, the heap order, the first item).
 * A take capped at `max` takes any `max` of the items due, in no order. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>
#include <stdbool.h>
#include <stdlib.h>
#include <string.h>

#include "server/schedule.h"

enum { ITEMS = 3000 };

typedef struct {
    schedule s;
    schedule_item items[ITEMS];
    bool in[ITEMS];      /* the model: scheduled or not, and at what time */
    double due[ITEMS];
    uint32_t rng;
} fixture;

static uint32_t next(fixture *f)
{
    f->rng ^= f->rng << 13;
    f->rng ^= f->rng >> 17;
    f->rng ^= f->rng << 5;
    return f->rng;
}

/* Due times on a coarse lattice, so that many are equal (as streams on
 * shared ticks are). */
static double some_time(fixture *f)
{
    return (double)(next(f) % 64) / 60.0;
}

static void check(const fixture *f)
{
    size_t count = 0;
    double earliest = 1e300;
    for (size_t i = 0; i < ITEMS; i++) {
        const schedule_item *it = &f->items[i];
        if (!f->in[i]) {
            assert_int_equal(it->index, -1);
            continue;
        }
        count++;
        assert_true(it->index >= 0 && (size_t)it->index < f->s.count);
        assert_ptr_equal(f->s.heap[it->index].item, it);
        assert_true(f->s.heap[it->index].due == f->due[i]);
        assert_true(it->due == f->due[i]);
        if (f->due[i] < earliest)
            earliest = f->due[i];
    }
    assert_int_equal(count, f->s.count);
    for (size_t i = 1; i < f->s.count; i++)
        assert_false(f->s.heap[i].due < f->s.heap[(i - 1) / 2].due);
    const schedule_item *first = schedule_first(&f->s);
    if (count == 0)
        assert_null(first);
    else
        assert_true(first->due == earliest);
}

static void put(fixture *f, size_t i, double due)
{
    assert_true(schedule_put(&f->s, &f->items[i], due));
    f->in[i] = true;
    f->due[i] = due;
}

/* Take what is due by `limit` (at most max) and check it against the model. */
static void take(fixture *f, double limit, size_t max)
{
    static schedule_item *out[ITEMS];
    size_t expected = 0;
    for (size_t i = 0; i < ITEMS; i++)
        expected += f->in[i] && f->due[i] <= limit;
    size_t n = schedule_take(&f->s, limit, out, max);
    assert_int_equal(n, expected < max ? expected : max);
    for (size_t k = 0; k < n; k++) { /* each a scheduled item due by then, once */
        size_t i = (size_t)(out[k] - f->items);
        assert_true(i < ITEMS);
        assert_true(f->in[i]);
        assert_true(f->due[i] <= limit);
        assert_int_equal(out[k]->index, -1);
        f->in[i] = false;
    }
    check(f); /* and the rest, still due ones included when capped, stay */
}

static void test_take_what_is_due(void **state)
{
    (void)state;
    fixture *f = calloc(1, sizeof *f);
    f->rng = 12;
    for (size_t i = 0; i < ITEMS; i++)
        f->items[i] = (schedule_item)SCHEDULE_ITEM_INIT;
    check(f);
    assert_int_equal(schedule_take(&f->s, 1e9, NULL, 0), 0); /* empty */
    for (int round = 0; round < 400; round++) {
        int ops = (int)(next(f) % 200);
        for (int k = 0; k < ops; k++) {
            size_t i = next(f) % ITEMS;
            if (next(f) % 4 == 0) {
                schedule_remove(&f->s, &f->items[i]);
                f->in[i] = false;
            } else {
                put(f, i, some_time(f)); /* a new item, or one moved */
            }
        }
        check(f);
        switch (next(f) % 4) {
        case 0: /* everything due (a batch of streams on one tick) */
            take(f, 2.0, ITEMS);
            break;
        case 1: /* a few of many (the one-by-one path) */
            take(f, 0.5 / 60.0, ITEMS);
            break;
        case 2: /* a part, capped */
            take(f, some_time(f), next(f) % 50);
            break;
        default: /* some (the rebuild path) */
            take(f, some_time(f), ITEMS);
        }
    }
    /* the batch a stream thread runs: all due, all put back one tick on */
    for (size_t i = 0; i < ITEMS; i++)
        put(f, i, 1.0);
    for (int tick = 0; tick < 5; tick++) {
        static schedule_item *out[ITEMS];
        size_t n = schedule_take(&f->s, 1.0 + tick / 60.0, out, ITEMS);
        assert_int_equal(n, ITEMS);
        assert_int_equal(f->s.count, 0);
        for (size_t k = 0; k < n; k++) {
            size_t i = (size_t)(out[k] - f->items);
            put(f, i, 1.0 + (tick + 1) / 60.0);
        }
        check(f);
    }
    schedule_fini(&f->s);
    free(f);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_take_what_is_due),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}

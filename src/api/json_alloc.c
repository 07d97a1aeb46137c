/* json_alloc.c - jansson's allocator: per-thread lists of freed small
 * blocks (see json_alloc.h). */
#include "api/json_alloc.h"

#include <jansson.h>
#include <pthread.h>
#include <malloc.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdlib.h>

/* Blocks are plain malloc blocks (so a text jansson made, such as
 * json_dumps', may go to free() as before). Class i holds blocks whose
 * usable size (malloc_usable_size) is at least (i + 1) * 16 bytes: a block
 * is kept in the class of its usable size and handed out for any request
 * up to that class's size. */
enum { CLASS_BYTES = 16, JSON_ALLOC_CLASSES = JSON_ALLOC_SMALL_BYTES / CLASS_BYTES };

typedef struct kept {
    struct kept *next;
} kept;

typedef struct {
    kept *head[JSON_ALLOC_CLASSES];
    unsigned count[JSON_ALLOC_CLASSES];
    bool registered; /* the exit destructor knows this thread's lists */
} thread_lists;

static _Thread_local thread_lists lists;
static pthread_key_t exit_key;
static pthread_once_t exit_key_once = PTHREAD_ONCE_INIT;
static bool exit_key_made;

/* At thread exit: free what the thread kept. */
static void release_lists(void *arg)
{
    thread_lists *l = arg;
    for (int i = 0; i < JSON_ALLOC_CLASSES; i++) {
        while (l->head[i]) {
            kept *block = l->head[i];
            l->head[i] = block->next;
            free(block);
        }
        l->count[i] = 0;
    }
}

static void make_exit_key(void)
{
    exit_key_made = pthread_key_create(&exit_key, release_lists) == 0;
}

/* Register this thread's lists with the exit destructor; false when that
 * cannot be done (then nothing is kept on this thread). */
static bool register_thread(void)
{
    pthread_once(&exit_key_once, make_exit_key);
    if (exit_key_made && pthread_setspecific(exit_key, &lists) == 0)
        lists.registered = true;
    return lists.registered;
}

void *json_alloc_malloc(size_t size)
{
    size_t cls = size ? (size - 1) / CLASS_BYTES : 0;
    if (cls >= JSON_ALLOC_CLASSES)
        return malloc(size);
    kept *block = lists.head[cls];
    if (block) {
        lists.head[cls] = block->next;
        lists.count[cls]--;
        return block;
    }
    /* the whole class's size: freed, the block comes back to this class */
    return malloc((cls + 1) * CLASS_BYTES);
}

void json_alloc_free(void *block)
{
    if (block == NULL)
        return;
    size_t usable = malloc_usable_size(block);
    size_t cls = usable / CLASS_BYTES - 1; /* usable >= (cls + 1) * 16 */
    if (usable >= CLASS_BYTES && cls < JSON_ALLOC_CLASSES && lists.count[cls] < JSON_ALLOC_KEEP &&
        (lists.registered || register_thread())) {
        kept *k = block;
        k->next = lists.head[cls];
        lists.head[cls] = k;
        lists.count[cls]++;
        return;
    }
    free(block);
}

size_t json_alloc_kept(void)
{
    size_t total = 0;
    for (int i = 0; i < JSON_ALLOC_CLASSES; i++)
        total += lists.count[i];
    return total;
}

void json_alloc_install(void)
{
    json_set_alloc_funcs(json_alloc_malloc, json_alloc_free);
}

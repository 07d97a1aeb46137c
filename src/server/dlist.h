/* dlist.h - an intrusive doubly linked list: each element holds a
 * dlist_link, the list holds both ends. Pushing at the front and unlinking
 * are O(1); DLIST_ENTRY turns a link back into its element (NULL stays
 * NULL). The caller keeps whatever lock guards the list.
 *
 * Used by the caches' LRU lists (first = most recently used, last = the
 * next to evict: frame_cache.c, grid.c) and the frame cache's lists of
 * blocks.
 */
#ifndef BVHD_SERVER_DLIST_H
#define BVHD_SERVER_DLIST_H

#include <stddef.h>

typedef struct dlist_link {
    struct dlist_link *prev, *next; /* toward first, toward last; NULL at the ends */
} dlist_link;

typedef struct {
    dlist_link *first, *last; /* NULL when empty; a zeroed dlist is empty */
} dlist;

/* The element of `type` whose `member` is `link`, or NULL for a NULL link. */
#define DLIST_ENTRY(link, type, member)                                                   \
    ((link) ? (type *)(void *)((char *)(link) - offsetof(type, member)) : (type *)NULL)

/* Put `link` (in no list) at the front of `list`. */
static inline void dlist_push_front(dlist *list, dlist_link *link)
{
    link->prev = NULL;
    link->next = list->first;
    if (list->first)
        list->first->prev = link;
    else
        list->last = link;
    list->first = link;
}

/* Take `link` (in `list`) out of it; its pointers are NULL afterwards. */
static inline void dlist_unlink(dlist *list, dlist_link *link)
{
    if (link->prev)
        link->prev->next = link->next;
    else
        list->first = link->next;
    if (link->next)
        link->next->prev = link->prev;
    else
        list->last = link->prev;
    link->prev = link->next = NULL;
}

#endif

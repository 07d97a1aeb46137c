/* clients.c - the list of stream connections' counters read by /metrics. */
#include "server/clients.h"

#include <stdlib.h>

#include "server/metrics.h"

enum { MAX_LISTED = 100000 };

void clients_init(clients *r)
{
    pthread_mutex_init(&r->lock, NULL);
    r->list = NULL;
    r->count = r->capacity = 0;
}

void clients_fini(clients *r)
{
    pthread_mutex_destroy(&r->lock);
    free(r->list);
    r->list = NULL;
}

void clients_add(clients *r, clients_entry *e)
{
    pthread_mutex_lock(&r->lock);
    if (r->count == r->capacity) {
        size_t capacity = r->capacity ? r->capacity * 2 : 64;
        clients_entry **grown = realloc(r->list, capacity * sizeof *grown);
        if (grown) {
            r->list = grown;
            r->capacity = capacity;
        }
    }
    if (r->count < r->capacity)
        r->list[r->count++] = e;
    pthread_mutex_unlock(&r->lock);
}

void clients_remove(clients *r, clients_entry *e)
{
    pthread_mutex_lock(&r->lock);
    for (size_t i = 0; i < r->count; i++)
        if (r->list[i] == e) {
            r->list[i] = r->list[--r->count];
            break;
        }
    pthread_mutex_unlock(&r->lock);
}

char *clients_render(clients *r)
{
    pthread_mutex_lock(&r->lock);
    size_t count = r->count < MAX_LISTED ? r->count : MAX_LISTED;
    metrics_client *rows = malloc((count + 1) * sizeof *rows);
    for (size_t i = 0; rows && i < count; i++)
        rows[i] = (metrics_client){
            r->list[i]->id,
            atomic_load_explicit(&r->list[i]->frames_sent, memory_order_relaxed),
            atomic_load_explicit(&r->list[i]->frames_dropped, memory_order_relaxed)};
    pthread_mutex_unlock(&r->lock);
    char *text = rows ? metrics_render_clients(rows, count) : NULL;
    free(rows);
    return text;
}

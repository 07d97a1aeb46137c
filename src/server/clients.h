/* clients.h - the stream's per-connection counters that /metrics reads.
 *
 * The service thread adds and removes clients and counts their frames; the
 * HTTP threads read them (clients_render): the list is guarded by a mutex,
 * the counters are atomics.
 */
#ifndef BVHD_SERVER_CLIENTS_H
#define BVHD_SERVER_CLIENTS_H

#include <pthread.h>
#include <stdatomic.h>
#include <stddef.h>

/* One connection's counters, embedded in the connection. */
typedef struct {
    unsigned long id;
    atomic_ulong frames_sent, frames_dropped;
} clients_entry;

typedef struct {
    pthread_mutex_t lock;        /* guards the list */
    clients_entry **list;
    size_t count, capacity;
} clients;

void clients_init(clients *r);
/* Free the list (the entries are their connections'). */
void clients_fini(clients *r);
/* List a connection (when out of memory it is simply not listed). */
void clients_add(clients *r, clients_entry *e);
void clients_remove(clients *r, clients_entry *e);
/* The per-client counter families in Prometheus text (metrics.h's
 * metrics_render_clients), at most 100000 clients: a new string, or NULL. */
char *clients_render(clients *r);

#endif

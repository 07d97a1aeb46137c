/* admission.h - who may open a connection to the stream port: a cap per
 * peer address, a cap on connections still in their HTTP handshake, and a
 * plain HTTP 503 for those refused.
 *
 * stream.c asks at accept time (before libwebsockets gives the connection
 * a header buffer, so a refused one costs nothing but the accept), tells
 * the table when a connection has completed its WebSocket handshake and
 * when it is gone. Counting is by IPv4 address, or by IPv6 /64 (one host
 * is usually given a whole /64); an IPv4-mapped IPv6 address counts as
 * its IPv4 address. Thread-safe: the stream's service threads (ws_threads)
 * share one table, guarded by a mutex; admission_admit writes its 503
 * outside it. No libwebsockets here (stream.c is the only file that includes it).
 */
#ifndef BVHD_SERVER_ADMISSION_H
#define BVHD_SERVER_ADMISSION_H

#include <sys/socket.h>

#include "server/config.h"

/* The stream port's sizes, derived from the config in one place. */
typedef struct {
    int handshakes;         /* connections in their handshake at once (header pool) */
    int per_address;        /* connections per address, open or in handshake; 0 = no cap */
    int fd_limit;           /* descriptors libwebsockets may use */
    int ping_s, hangup_s;   /* idle policy: ping after, hang up after (ws_idle_timeout_s) */
} admission_sizes;

void admission_sizes_of(const config *cfg, admission_sizes *out);

/* Raise the open-file limit (listen_raise_fd_limit) and warn on stderr when
 * it is still below what `sizes` and the HTTP server may use at once. */
void admission_raise_fd_limit(const admission_sizes *sizes);

typedef struct admission admission;
/* One admitted connection: the caller keeps it with the connection and
 * hands it back to admission_established() and admission_release(). */
typedef struct admission_ticket admission_ticket;

/* A new table with the limits of cfg (admission_sizes_of), or NULL when
 * out of memory. */
admission *admission_new(const config *cfg);
/* Free the table (and an unclaimed ticket); tickets still out must not be
 * used afterwards. */
void admission_free(admission *a);
/* The sizes the table was made with. */
const admission_sizes *admission_sizes_get(const admission *a);

/* Decide on a connection just accepted on `socket_fd` from `peer`. On yes
 * returns 0: its ticket waits for admission_claim(). On no returns -1: the
 * reason has been written to the socket as an HTTP 503 (best effort; the
 * caller closes it). A ticket admitted earlier and never claimed (its
 * connection failed before it had one) is released first. */
int admission_admit(admission *a, const struct sockaddr *peer, int socket_fd);

/* The ticket of the connection admitted last (NULL when none waits); the
 * caller keeps it with that connection. One slot for the whole table: only
 * the thread that calls admission_admit (the stream's accepting thread)
 * may claim, between one admit and the next. */
admission_ticket *admission_claim(admission *a);

/* The connection of `ticket` finished its WebSocket handshake: it no
 * longer counts against the handshake cap. NULL is ignored. */
void admission_established(admission *a, admission_ticket *ticket);

/* The connection of `ticket` is gone; the ticket is freed. NULL is ignored. */
void admission_release(admission *a, admission_ticket *ticket);

/* Connections in their handshake now (for tests and logs). */
int admission_handshaking(const admission *a);

#endif

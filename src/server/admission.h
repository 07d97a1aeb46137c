/* admission.h - who may open a connection to the stream port: a cap per
 * peer address, a cap on connections still in their HTTP handshake, and a
 * plain HTTP 503 for those refused.
 *
 * stream.c asks at accept time (before libwebsockets gives the connection
 * a header buffer, so a refused one costs nothing but the accept), tells
 * the table when a connection has completed its WebSocket handshake and
 * when it is gone. Counting is by IPv4 address, or by IPv6 /64 (one host
 * is usually given a whole /64); an IPv4-mapped IPv6 address counts as
 * its IPv4 address. Not thread-safe: the stream's service thread owns it.
 * No libwebsockets here (stream.c is the only file that includes it).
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

typedef struct admission admission;
/* One admitted connection: the caller keeps it with the connection and
 * hands it back to admission_established() and admission_release(). */
typedef struct admission_ticket admission_ticket;

/* A new table with the limits of `sizes`, or NULL when out of memory. */
admission *admission_new(const admission_sizes *sizes);
/* Free the table; tickets still out must not be used afterwards. */
void admission_free(admission *a);

/* Decide on a connection just accepted on `socket_fd` from `peer`. On yes
 * returns 0 and *ticket_out (owned by the table). On no returns -1: the
 * reason has been written to the socket as an HTTP 503 (best effort; the
 * caller closes it) and *ticket_out is NULL. */
int admission_admit(admission *a, const struct sockaddr *peer, int socket_fd,
                    admission_ticket **ticket_out);

/* The connection of `ticket` finished its WebSocket handshake: it no
 * longer counts against the handshake cap. NULL is ignored. */
void admission_established(admission *a, admission_ticket *ticket);

/* The connection of `ticket` is gone; the ticket is freed. NULL is ignored. */
void admission_release(admission *a, admission_ticket *ticket);

/* Connections in their handshake now (for tests and logs). */
int admission_handshaking(const admission *a);

#endif

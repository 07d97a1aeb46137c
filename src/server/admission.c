/* admission.c - per-address and handshake caps of the stream port. */
#include "server/admission.h"

#include <errno.h>
#include <netinet/in.h>
#include <pthread.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "server/listen.h"

enum { BUCKETS = 1024, KEY_BYTES = 9 }; /* key: family byte + 8 address bytes */

/* One address (or IPv6 /64) with open connections. */
typedef struct peer {
    unsigned char key[KEY_BYTES];
    int connections;
    struct peer *next;
} peer;

struct admission_ticket {
    peer *from;
    bool handshaking;
};

struct admission {
    pthread_mutex_t lock;         /* guards what follows sizes (any service thread calls) */
    admission_sizes sizes;
    admission_ticket *unclaimed;  /* admitted, not yet claimed */
    int handshaking;
    peer *buckets[BUCKETS];
};

void admission_sizes_of(const config *cfg, admission_sizes *out)
{
    int handshakes = cfg->ws_max_handshakes > 0 ? cfg->ws_max_handshakes : 2 * cfg->ws_max_clients;
    int idle = cfg->ws_idle_timeout_s;
    *out = (admission_sizes){
        .handshakes = handshakes,
        .per_address = cfg->ws_max_per_address,
        /* every client, every handshake, and lws' own (listener, cancel pipe) */
        .fd_limit = cfg->ws_max_clients + handshakes + 64,
        .ping_s = idle / 2 > 0 ? (idle / 2 < 30 ? idle / 2 : 30) : 1,
        .hangup_s = idle > 0xffff ? 0xffff : idle,
    };
}

void admission_raise_fd_limit(const admission_sizes *sizes)
{
    /* the HTTP server takes up to 4096 connections (http.c) */
    long files = listen_raise_fd_limit();
    if (files >= 0 && files < sizes->fd_limit + 4096L + 64)
        fprintf(stderr, "bvhd: warning: %ld open files allowed (ulimit -n); the stream's limits "
                        "want %d, plus up to 4096 HTTP connections\n", files, sizes->fd_limit);
}

admission *admission_new(const config *cfg)
{
    admission *a = calloc(1, sizeof *a);
    if (a == NULL)
        return NULL;
    if (pthread_mutex_init(&a->lock, NULL)) {
        free(a);
        return NULL;
    }
    admission_sizes_of(cfg, &a->sizes);
    return a;
}

const admission_sizes *admission_sizes_get(const admission *a)
{
    return &a->sizes;
}

static size_t bucket_of(const unsigned char key[KEY_BYTES]);

/* The unlocked halves of claim, established and release (the lock held). */
static admission_ticket *claim_locked(admission *a)
{
    admission_ticket *t = a->unclaimed;
    a->unclaimed = NULL;
    return t;
}

static void established_locked(admission *a, admission_ticket *t)
{
    if (t && t->handshaking) {
        t->handshaking = false;
        a->handshaking--;
    }
}

static void release_locked(admission *a, admission_ticket *t)
{
    if (t == NULL)
        return;
    established_locked(a, t);
    peer *from = t->from;
    free(t);
    if (from == NULL || --from->connections > 0)
        return;
    for (peer **link = &a->buckets[bucket_of(from->key)]; *link; link = &(*link)->next)
        if (*link == from) {
            *link = from->next;
            free(from);
            return;
        }
}

admission_ticket *admission_claim(admission *a)
{
    pthread_mutex_lock(&a->lock);
    admission_ticket *t = claim_locked(a);
    pthread_mutex_unlock(&a->lock);
    return t;
}

void admission_free(admission *a)
{
    if (a == NULL)
        return;
    release_locked(a, claim_locked(a));
    for (size_t b = 0; b < BUCKETS; b++)
        for (peer *p = a->buckets[b], *next; p; p = next) {
            next = p->next;
            free(p);
        }
    pthread_mutex_destroy(&a->lock);
    free(a);
}

/* The counting key of an address: IPv4 whole, IPv6 its /64 (IPv4-mapped
 * IPv6 as IPv4). Returns false for other families. */
static bool key_of(const struct sockaddr *address, unsigned char key[KEY_BYTES])
{
    memset(key, 0, KEY_BYTES);
    if (address->sa_family == AF_INET) {
        key[0] = 4;
        memcpy(key + 1, &((const struct sockaddr_in *)address)->sin_addr, 4);
        return true;
    }
    if (address->sa_family == AF_INET6) {
        const unsigned char *bytes = ((const struct sockaddr_in6 *)address)->sin6_addr.s6_addr;
        static const unsigned char mapped[12] = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0xff, 0xff};
        if (memcmp(bytes, mapped, sizeof mapped) == 0) {
            key[0] = 4;
            memcpy(key + 1, bytes + 12, 4);
        } else {
            key[0] = 6;
            memcpy(key + 1, bytes, 8);
        }
        return true;
    }
    return false;
}

static size_t bucket_of(const unsigned char key[KEY_BYTES])
{
    uint32_t h = 2166136261u; /* FNV-1a */
    for (size_t i = 0; i < KEY_BYTES; i++)
        h = (h ^ key[i]) * 16777619u;
    return h % BUCKETS;
}

/* Write a complete 503 response naming the reason, then stop reading: what
 * the client already sent is discarded so that closing sends FIN (the 503
 * arrives) rather than RST. Best effort on a fresh socket, whose send
 * buffer is empty. */
static void refuse(int socket_fd, const char *reason)
{
    char response[256];
    int length = snprintf(response, sizeof response,
                          "HTTP/1.1 503 Service Unavailable\r\nContent-Type: text/plain\r\n"
                          "Content-Length: %zu\r\nConnection: close\r\nRetry-After: 5\r\n\r\n%s\n",
                          strlen(reason) + 1, reason);
    ssize_t written;
    do
        written = send(socket_fd, response, (size_t)length, MSG_NOSIGNAL | MSG_DONTWAIT);
    while (written < 0 && errno == EINTR);
    shutdown(socket_fd, SHUT_WR);
    char discard[4096];
    while (recv(socket_fd, discard, sizeof discard, MSG_DONTWAIT) > 0)
        ;
}

/* Decide with the lock held: NULL admits (the ticket waits in a->unclaimed),
 * or the reason of a refusal. */
static const char *admit_locked(admission *a, const struct sockaddr *address)
{
    release_locked(a, claim_locked(a));
    if (a->handshaking >= a->sizes.handshakes)
        return "too many connections in their handshake; try again";
    unsigned char key[KEY_BYTES];
    peer *from = NULL;
    if (key_of(address, key)) {
        size_t b = bucket_of(key);
        for (from = a->buckets[b]; from && memcmp(from->key, key, KEY_BYTES) != 0; from = from->next)
            ;
        if (from && a->sizes.per_address > 0 && from->connections >= a->sizes.per_address)
            return "too many connections from this address";
        if (from == NULL && (from = calloc(1, sizeof *from)) != NULL) {
            memcpy(from->key, key, KEY_BYTES);
            from->next = a->buckets[b];
            a->buckets[b] = from;
        }
    }
    admission_ticket *t = malloc(sizeof *t);
    if (t == NULL)
        return "out of memory"; /* an empty peer left behind is freed with the table */
    if (from)
        from->connections++;
    *t = (admission_ticket){.from = from, .handshaking = true};
    a->handshaking++;
    a->unclaimed = t;
    return NULL;
}

int admission_admit(admission *a, const struct sockaddr *address, int socket_fd)
{
    pthread_mutex_lock(&a->lock);
    const char *refused = admit_locked(a, address);
    pthread_mutex_unlock(&a->lock);
    if (refused == NULL)
        return 0;
    refuse(socket_fd, refused); /* outside the lock: it writes to the socket */
    return -1;
}

void admission_established(admission *a, admission_ticket *t)
{
    if (t == NULL)
        return;
    pthread_mutex_lock(&a->lock);
    established_locked(a, t);
    pthread_mutex_unlock(&a->lock);
}

void admission_release(admission *a, admission_ticket *t)
{
    if (t == NULL)
        return;
    pthread_mutex_lock(&a->lock);
    release_locked(a, t);
    pthread_mutex_unlock(&a->lock);
}

int admission_handshaking(const admission *a)
{
    pthread_mutex_lock((pthread_mutex_t *)&a->lock);
    int n = a->handshaking;
    pthread_mutex_unlock((pthread_mutex_t *)&a->lock);
    return n;
}

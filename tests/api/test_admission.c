/* test_admission.c - who may connect to the stream port (server/admission.c),
 * without libwebsockets: the cap per address (IPv4, IPv6 /64, IPv4-mapped
 * IPv6 as IPv4), the cap on handshakes, the 503 written to a refused
 * socket, tickets given back, an unclaimed ticket released, and one table
 * shared by the accepting thread and the threads that own connections. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include <arpa/inet.h>
#include <pthread.h>
#include <stdbool.h>
#include <netinet/in.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#include "server/admission.h"

static struct sockaddr_storage address(const char *text)
{
    struct sockaddr_storage s;
    memset(&s, 0, sizeof s);
    if (strchr(text, ':')) {
        struct sockaddr_in6 *v6 = (struct sockaddr_in6 *)&s;
        v6->sin6_family = AF_INET6;
        assert_int_equal(inet_pton(AF_INET6, text, &v6->sin6_addr), 1);
    } else {
        struct sockaddr_in *v4 = (struct sockaddr_in *)&s;
        v4->sin_family = AF_INET;
        assert_int_equal(inet_pton(AF_INET, text, &v4->sin_addr), 1);
    }
    return s;
}

/* Admit a connection from `text` on a fresh socket pair: its ticket, or
 * NULL with the response the peer read copied to `response`. */
static admission_ticket *admit(admission *a, const char *text, char *response, size_t capacity)
{
    int pair[2];
    assert_int_equal(socketpair(AF_UNIX, SOCK_STREAM, 0, pair), 0);
    struct sockaddr_storage peer = address(text);
    int rc = admission_admit(a, (struct sockaddr *)&peer, pair[0]);
    admission_ticket *t = admission_claim(a);
    assert_true((rc == 0) == (t != NULL));
    close(pair[0]);
    ssize_t n = read(pair[1], response, capacity - 1);
    response[n > 0 ? n : 0] = '\0';
    close(pair[1]);
    return t;
}

static admission *table(int clients, int handshakes, int per_address)
{
    config cfg;
    config_defaults(&cfg);
    cfg.ws_max_clients = clients;
    cfg.ws_max_handshakes = handshakes;
    cfg.ws_max_per_address = per_address;
    admission *a = admission_new(&cfg);
    assert_non_null(a);
    return a;
}

static void test_per_address(void **state)
{
    (void)state;
    admission *a = table(100, 100, 2);
    char response[512];
    admission_ticket *t[6];
    t[0] = admit(a, "10.0.0.1", response, sizeof response);
    t[1] = admit(a, "10.0.0.1", response, sizeof response);
    assert_non_null(t[0]);
    assert_non_null(t[1]);
    assert_null(admit(a, "10.0.0.1", response, sizeof response));
    assert_non_null(strstr(response, "HTTP/1.1 503 Service Unavailable\r\n"));
    assert_non_null(strstr(response, "\r\n\r\ntoo many connections from this address\n"));
    /* another address; the same IPv4 as an IPv4-mapped IPv6 address */
    assert_non_null(t[2] = admit(a, "10.0.0.2", response, sizeof response));
    assert_null(admit(a, "::ffff:10.0.0.1", response, sizeof response));
    /* IPv6 counts by /64 */
    assert_non_null(t[3] = admit(a, "2001:db8:0:1::1", response, sizeof response));
    assert_non_null(t[4] = admit(a, "2001:db8:0:1::2", response, sizeof response));
    assert_null(admit(a, "2001:db8:0:1:ffff::3", response, sizeof response));
    assert_non_null(t[5] = admit(a, "2001:db8:0:2::1", response, sizeof response));
    /* a slot given back is taken again */
    admission_release(a, t[0]);
    assert_non_null(t[0] = admit(a, "10.0.0.1", response, sizeof response));
    assert_int_equal(admission_handshaking(a), 6);
    for (int i = 0; i < 6; i++)
        admission_release(a, t[i]);
    assert_int_equal(admission_handshaking(a), 0);
    admission_free(a);
}

static void test_handshakes(void **state)
{
    (void)state;
    admission *a = table(100, 3, 0); /* no per-address cap */
    char response[512];
    admission_ticket *t[3];
    for (int i = 0; i < 3; i++)
        assert_non_null(t[i] = admit(a, "10.0.0.1", response, sizeof response));
    assert_null(admit(a, "10.0.0.9", response, sizeof response));
    assert_non_null(strstr(response, "too many connections in their handshake"));
    /* an established connection gives its handshake slot back, not its address slot */
    admission_established(a, t[0]);
    admission_established(a, t[0]);
    assert_int_equal(admission_handshaking(a), 2);
    admission_ticket *more = admit(a, "10.0.0.9", response, sizeof response);
    assert_non_null(more);
    admission_release(a, more);
    for (int i = 0; i < 3; i++)
        admission_release(a, t[i]);
    assert_int_equal(admission_handshaking(a), 0);
    admission_release(a, NULL);
    admission_established(a, NULL);
    admission_free(a);
}

static void test_unclaimed_and_sizes(void **state)
{
    (void)state;
    admission *a = table(1000, 0, 5);
    const admission_sizes *sizes = admission_sizes_get(a);
    assert_int_equal(sizes->handshakes, 2000); /* 0 = twice ws_max_clients */
    assert_int_equal(sizes->fd_limit, 1000 + 2000 + 64);
    int pair[2];
    assert_int_equal(socketpair(AF_UNIX, SOCK_STREAM, 0, pair), 0);
    struct sockaddr_storage peer = address("10.0.0.1");
    assert_int_equal(admission_admit(a, (struct sockaddr *)&peer, pair[0]), 0);
    /* never claimed: released by the next admission, and by admission_free */
    assert_int_equal(admission_admit(a, (struct sockaddr *)&peer, pair[0]), 0);
    assert_int_equal(admission_handshaking(a), 1);
    close(pair[0]);
    close(pair[1]);
    admission_free(a); /* LeakSanitizer checks the unclaimed ticket went */
}

/* ---- one table, several threads (the stream's ws_threads) -------------- */

enum { SHARED_ROUNDS = 20000, SHARED_OWNERS = 3, SHARED_IN_FLIGHT = 32 };

/* Tickets handed from the accepting thread to the owners. */
typedef struct {
    pthread_mutex_t lock;
    pthread_cond_t changed;
    admission_ticket *ring[SHARED_IN_FLIGHT];
    int head, count;
    bool done;
    admission *table;
} handover;

static void *owner(void *arg)
{
    handover *h = arg;
    for (;;) {
        pthread_mutex_lock(&h->lock);
        while (h->count == 0 && !h->done)
            pthread_cond_wait(&h->changed, &h->lock);
        if (h->count == 0) {
            pthread_mutex_unlock(&h->lock);
            return NULL;
        }
        admission_ticket *t = h->ring[h->head];
        h->head = (h->head + 1) % SHARED_IN_FLIGHT;
        h->count--;
        pthread_cond_broadcast(&h->changed);
        pthread_mutex_unlock(&h->lock);
        admission_established(h->table, t); /* on the owner's thread, as stream.c does */
        (void)admission_handshaking(h->table);
        admission_release(h->table, t);
    }
}

static void test_shared_by_threads(void **state)
{
    (void)state;
    /* at most SHARED_IN_FLIGHT open at once: with the counts kept right, the
     * per-address cap of SHARED_IN_FLIGHT + 1 never refuses */
    admission *a = table(100000, 100000, SHARED_IN_FLIGHT + 1);
    handover h = {.table = a};
    pthread_mutex_init(&h.lock, NULL);
    pthread_cond_init(&h.changed, NULL);
    pthread_t owners[SHARED_OWNERS];
    for (int i = 0; i < SHARED_OWNERS; i++)
        assert_int_equal(pthread_create(&owners[i], NULL, owner, &h), 0);
    int pair[2];
    assert_int_equal(socketpair(AF_UNIX, SOCK_STREAM, 0, pair), 0);
    const char *peers[] = {"10.0.0.1", "10.0.0.2", "2001:db8::1", "10.0.0.3"};
    int refused = 0;
    for (int i = 0; i < SHARED_ROUNDS; i++) {
        struct sockaddr_storage peer = address(peers[i % 4]);
        pthread_mutex_lock(&h.lock);
        while (h.count == SHARED_IN_FLIGHT)
            pthread_cond_wait(&h.changed, &h.lock);
        pthread_mutex_unlock(&h.lock);
        /* the accepting thread: admit and claim, while owners release */
        if (admission_admit(a, (struct sockaddr *)&peer, pair[0])) {
            refused++;
            continue;
        }
        admission_ticket *t = admission_claim(a);
        assert_non_null(t);
        pthread_mutex_lock(&h.lock);
        h.ring[(h.head + h.count) % SHARED_IN_FLIGHT] = t;
        h.count++;
        pthread_cond_broadcast(&h.changed);
        pthread_mutex_unlock(&h.lock);
    }
    pthread_mutex_lock(&h.lock);
    h.done = true;
    pthread_cond_broadcast(&h.changed);
    pthread_mutex_unlock(&h.lock);
    for (int i = 0; i < SHARED_OWNERS; i++)
        pthread_join(owners[i], NULL);
    assert_int_equal(refused, 0);
    assert_int_equal(admission_handshaking(a), 0);
    /* every address back at zero: the cap admits a full set again */
    admission_ticket *t[SHARED_IN_FLIGHT + 1];
    for (int i = 0; i <= SHARED_IN_FLIGHT; i++) {
        struct sockaddr_storage peer = address("10.0.0.1");
        assert_int_equal(admission_admit(a, (struct sockaddr *)&peer, pair[0]), 0);
        t[i] = admission_claim(a);
    }
    for (int i = 0; i <= SHARED_IN_FLIGHT; i++)
        admission_release(a, t[i]);
    close(pair[0]);
    close(pair[1]);
    pthread_cond_destroy(&h.changed);
    pthread_mutex_destroy(&h.lock);
    admission_free(a);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_per_address),
        cmocka_unit_test(test_handshakes),
        cmocka_unit_test(test_unclaimed_and_sizes),
        cmocka_unit_test(test_shared_by_threads),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}

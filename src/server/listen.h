/* listen.h - the listening sockets of the daemon, with errors an operator
 * can act on ("cannot listen on 127.0.0.1:8080: address already in use").
 */
#ifndef BVHD_SERVER_LISTEN_H
#define BVHD_SERVER_LISTEN_H

#include <stdbool.h>

#include "core/error.h"

/* A TCP socket bound to `bind` ("localhost", an IPv4 or an IPv6 address)
 * and `port` (0: any free port) and listening; *ipv6_out says which family.
 * Returns the descriptor (the caller closes it), or BVHD_E_ARGUMENT with
 * err naming the address and the reason. */
int listen_socket(const char *bind, int port, bool *ipv6_out, bvhd_error *err);

/* Raise this process's soft limit on open files (RLIMIT_NOFILE) to its
 * hard limit, so that thousands of idle sockets fit. Returns the soft
 * limit now in force (RLIM_INFINITY as LONG_MAX), or -1 when unknown. */
long listen_raise_fd_limit(void);

/* The port a listening socket is bound to, or -1. */
int listen_port(int fd);

#endif

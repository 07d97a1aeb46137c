/* listen.c - bind and listen, with errors that name the address. */
#include "server/listen.h"

#include <arpa/inet.h>
#include <errno.h>
#include <limits.h>
#include <netinet/in.h>
#include <stdio.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <unistd.h>

int listen_socket(const char *bind_name, int port, bool *ipv6_out, bvhd_error *err)
{
    struct sockaddr_storage address;
    memset(&address, 0, sizeof address);
    struct sockaddr_in *v4 = (struct sockaddr_in *)&address;
    struct sockaddr_in6 *v6 = (struct sockaddr_in6 *)&address;
    const char *numeric = strcmp(bind_name, "localhost") == 0 ? "127.0.0.1" : bind_name;
    socklen_t size;
    bool ipv6 = false;
    if (inet_pton(AF_INET, numeric, &v4->sin_addr) == 1) {
        v4->sin_family = AF_INET;
        v4->sin_port = htons((uint16_t)port);
        size = sizeof *v4;
    } else if (inet_pton(AF_INET6, numeric, &v6->sin6_addr) == 1) {
        v6->sin6_family = AF_INET6;
        v6->sin6_port = htons((uint16_t)port);
        size = sizeof *v6;
        ipv6 = true;
    } else {
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0,
                              "config key 'bind': '%s' is not an IPv4 or IPv6 address (or localhost)",
                              bind_name);
    }
    if (ipv6_out)
        *ipv6_out = ipv6;
    int fd = socket(address.ss_family, SOCK_STREAM | SOCK_CLOEXEC, 0);
    int one = 1;
    if (fd >= 0) {
        setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
        if (ipv6)
            setsockopt(fd, IPPROTO_IPV6, IPV6_V6ONLY, &one, sizeof one);
    }
    if (fd < 0 || bind(fd, (struct sockaddr *)&address, size) || listen(fd, 1024)) {
        int saved = errno;
        if (fd >= 0)
            close(fd);
        char reason[128];
        snprintf(reason, sizeof reason, "%s", strerror(saved));
        if (reason[0] >= 'A' && reason[0] <= 'Z') /* "Address already in use" mid-sentence */
            reason[0] = (char)(reason[0] - 'A' + 'a');
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0, "cannot listen on %s%s%s:%d: %s",
                              ipv6 ? "[" : "", bind_name, ipv6 ? "]" : "", port, reason);
    }
    return fd;
}

int listen_port(int fd)
{
    struct sockaddr_storage bound;
    socklen_t size = sizeof bound;
    if (getsockname(fd, (struct sockaddr *)&bound, &size))
        return -1;
    return ntohs(bound.ss_family == AF_INET6 ? ((struct sockaddr_in6 *)&bound)->sin6_port
                                             : ((struct sockaddr_in *)&bound)->sin_port);
}

long listen_raise_fd_limit(void)
{
    struct rlimit files;
    if (getrlimit(RLIMIT_NOFILE, &files))
        return -1;
    if (files.rlim_cur != files.rlim_max) {
        struct rlimit raised = {files.rlim_max, files.rlim_max};
        if (setrlimit(RLIMIT_NOFILE, &raised) == 0)
            files = raised;
    }
    return files.rlim_cur == RLIM_INFINITY || files.rlim_cur > (rlim_t)LONG_MAX ? LONG_MAX
                                                                               : (long)files.rlim_cur;
}

/* serve_launch.c - bvhd serve: exec the daemon, bvhd-server, from the
 * directory this program runs from.
 *
 * The daemon is a program of its own so that every other subcommand starts
 * with jansson and liblo alone: libmicrohttpd, libwebsockets and the 14
 * libraries they bring in (GnuTLS, OpenSSL, nettle, gmp, p11-kit, ...) took
 * 10 ms to load and relocate, a third of a `bvhd fk` run of the longest
 * shared clip. exec keeps the process, its pid, descriptors and environment
 * (NOTIFY_SOCKET, BVHD_ADMIN_TOKEN), so systemd, docker and scripts that
 * start `bvhd serve` see no difference. */
#include <errno.h>
#include <limits.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include "cli/cli.h"

int cmd_serve_launch(int argc, char **argv)
{
    (void)argc;
    static const char server_name[] = "bvhd-server";
    char path[PATH_MAX];
    /* the running executable, its symbolic links resolved */
    ssize_t n = readlink("/proc/self/exe", path, sizeof path - sizeof server_name - 1);
    if (n <= 0 || (size_t)n >= sizeof path - sizeof server_name - 1) {
        fprintf(stderr, "bvhd: cannot start the server: cannot tell where bvhd runs from "
                        "(/proc/self/exe: %s); run %s, installed beside bvhd, instead\n",
                n < 0 ? strerror(errno) : "path too long", server_name);
        return CLI_EXIT_FAILURE;
    }
    path[n] = '\0';
    char *slash = strrchr(path, '/');
    size_t dir = slash ? (size_t)(slash - path) + 1 : 0;
    memcpy(path + dir, server_name, sizeof server_name);
    argv[0] = path; /* what ps shows (the messages say "bvhd" as before) */
    execv(path, argv);
    fprintf(stderr, "bvhd: cannot start the server %s: %s (make builds it, and make install "
                    "installs it, beside bvhd)\n", path, strerror(errno));
    return CLI_EXIT_FAILURE;
}

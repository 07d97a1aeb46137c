/* atomic_file.c - temporary file, fsync, rename, fsync of the directory. */
#include "server/atomic_file.h"

#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

int atomic_file_write(const char *path, const char *data, size_t length)
{
    const char *slash = strrchr(path, '/');
    size_t dir_length = slash ? (size_t)(slash - path) : 0;
    const char *name = slash ? slash + 1 : path;
    char dir[PATH_MAX], temporary[PATH_MAX];
    if (dir_length >= sizeof dir) {
        errno = ENAMETOOLONG;
        return -1;
    }
    if (slash) {
        memcpy(dir, path, dir_length);
        dir[dir_length] = '\0';
        if (dir_length == 0)
            strcpy(dir, "/");
    } else {
        strcpy(dir, ".");
    }
    if (snprintf(temporary, sizeof temporary, "%s/.%s.XXXXXX", dir, name) >= (int)sizeof temporary) {
        errno = ENAMETOOLONG;
        return -1;
    }
    int fd = mkstemp(temporary);
    if (fd < 0)
        return -1;
    size_t written = 0;
    while (written < length) {
        ssize_t n = write(fd, data + written, length - written);
        if (n < 0 && errno == EINTR)
            continue;
        if (n <= 0)
            break;
        written += (size_t)n;
    }
    int saved = 0;
    if (written != length || fchmod(fd, 0644) || fsync(fd))
        saved = errno ? errno : EIO;
    if (close(fd) && !saved)
        saved = errno;
    if (!saved && rename(temporary, path))
        saved = errno;
    if (saved) {
        unlink(temporary);
        errno = saved;
        return -1;
    }
    int dir_fd = open(dir, O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (dir_fd >= 0) {
        fsync(dir_fd);
        close(dir_fd);
    }
    return 0;
}

/* files.c - whole-file reads; atomic replacement (temporary file, fsync,
 * rename, fsync of the directory). */
#include "server/files.h"

#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

files_identity files_identity_of(const struct stat *st)
{
    files_identity id = {
        .device = (unsigned long long)st->st_dev,
        .inode = (unsigned long long)st->st_ino,
        .size = (long long)st->st_size,
        .mtime_ns = (long long)st->st_mtim.tv_sec * 1000000000LL + st->st_mtim.tv_nsec,
    };
    return id;
}

bool files_identity_equal(const files_identity *a, const files_identity *b)
{
    return a->device == b->device && a->inode == b->inode && a->size == b->size &&
           a->mtime_ns == b->mtime_ns;
}

int files_write_atomic(const char *path, const char *data, size_t length)
{
    return files_write_atomic_identity(path, data, length, NULL);
}

int files_write_atomic_identity(const char *path, const char *data, size_t length,
                                files_identity *written_out)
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
    struct stat st;
    if (written != length || fchmod(fd, 0644) || fsync(fd) || fstat(fd, &st))
        saved = errno ? errno : EIO;
    else if (written_out)
        *written_out = files_identity_of(&st); /* rename keeps inode, size and mtime */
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

void files_populate(void *data, size_t length)
{
#if defined(__linux__) && defined(MADV_POPULATE_WRITE)
    long page = sysconf(_SC_PAGESIZE);
    if (data == NULL || page <= 0 || length < FILES_POPULATE_MIN)
        return;
    uintptr_t mask = (uintptr_t)page - 1;
    uintptr_t start = ((uintptr_t)data + mask) & ~mask;
    uintptr_t end = ((uintptr_t)data + length) & ~mask;
    if (end > start)
        (void)madvise((void *)start, end - start, MADV_POPULATE_WRITE);
#else
    (void)data;
    (void)length;
#endif
}

int files_read_all(const char *path, char **data_out, size_t *length_out)
{
    *data_out = NULL;
    FILE *file = fopen(path, "rb");
    if (file == NULL)
        return -1;
    struct stat st;
    if (fstat(fileno(file), &st) == 0 && S_ISDIR(st.st_mode)) {
        fclose(file);
        errno = EISDIR;
        return -1;
    }
    /* a regular file's size is a first guess; pipes and growing files
     * are read to their end all the same */
    size_t capacity = S_ISREG(st.st_mode) ? (size_t)st.st_size + 2 : 1 << 16;
    size_t length = 0;
    char *data = malloc(capacity);
    int saved = data ? 0 : ENOMEM;
    files_populate(data, capacity);
    while (data) {
        size_t got = fread(data + length, 1, capacity - length - 1, file);
        length += got;
        if (length + 1 < capacity)
            break;
        char *grown = capacity < SIZE_MAX / 2 ? realloc(data, capacity * 2) : NULL;
        if (grown == NULL) {
            free(data);
            data = NULL;
            saved = ENOMEM;
            break;
        }
        data = grown;
        capacity *= 2;
    }
    if (data && ferror(file)) {
        free(data);
        data = NULL;
        saved = EIO;
    }
    fclose(file);
    if (data == NULL) {
        errno = saved;
        return -1;
    }
    data[length] = '\0';
    *data_out = data;
    *length_out = length;
    return 0;
}

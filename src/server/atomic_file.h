/* atomic_file.h - replace a file so that a crash at any moment leaves
 * either the old file or the new one, never a broken one. */
#ifndef BVHD_SERVER_ATOMIC_FILE_H
#define BVHD_SERVER_ATOMIC_FILE_H

#include <stddef.h>

/* Write `length` bytes to `path`: a temporary file in the same directory
 * (".<name>.XXXXXX"), fsync, mode 0644, rename over path, fsync of the
 * directory. Returns 0, or -1 with errno set (the temporary is removed). */
int atomic_file_write(const char *path, const char *data, size_t length);

#endif

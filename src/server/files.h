/* files.h - whole-file reads, and replacing a file so that a crash at any
 * moment leaves either the old file or the new one, never a broken one.
 * Used by the CLI (read a clip, write convert/keyframes output) and the
 * server (load the clips directory, store uploads). */
#ifndef BVHD_SERVER_FILES_H
#define BVHD_SERVER_FILES_H

#include <stddef.h>

/* Write `length` bytes to `path`: a temporary file in the same directory
 * (".<name>.XXXXXX"), fsync, mode 0644, rename over path, fsync of the
 * directory. Returns 0, or -1 with errno set (the temporary is removed). */
int files_write_atomic(const char *path, const char *data, size_t length);

/* Read a whole file (or a pipe) into a new NUL-terminated buffer (caller
 * frees). Returns 0, or -1 with errno set (EISDIR for a directory). */
int files_read_all(const char *path, char **data_out, size_t *length_out);

#endif

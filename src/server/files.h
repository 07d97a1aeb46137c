/* files.h - whole-file reads, and replacing a file so that a crash at any
 * moment leaves either the old file or the new one, never a broken one.
 * Used by the CLI (read a clip, write convert/keyframes output) and the
 * server (load the clips directory, store uploads). */
#ifndef BVHD_SERVER_FILES_H
#define BVHD_SERVER_FILES_H

#include <stdbool.h>
#include <stddef.h>
#include <sys/stat.h>

/* What says whether a file changed without reading it: device, inode,
 * size and modification time (nanoseconds since the epoch). An atomic
 * replacement always changes the inode; an in-place rewrite changes the
 * size or the mtime. All zero: no file. */
typedef struct {
    unsigned long long device, inode;
    long long size;
    long long mtime_ns;
} files_identity;

/* The identity of a stat result. */
files_identity files_identity_of(const struct stat *st);

/* Whether two identities name the same content (every field equal). */
bool files_identity_equal(const files_identity *a, const files_identity *b);

/* Write `length` bytes to `path`: a temporary file in the same directory
 * (".<name>.XXXXXX"), fsync, mode 0644, rename over path, fsync of the
 * directory. Returns 0, or -1 with errno set (the temporary is removed). */
int files_write_atomic(const char *path, const char *data, size_t length);

/* files_write_atomic, and the identity of the file it renamed into place
 * (taken from the temporary before the rename, so it is the identity of
 * what this call wrote even when another writer replaces path at once).
 * written_out may be NULL. */
int files_write_atomic_identity(const char *path, const char *data, size_t length,
                                files_identity *written_out);

/* Read a whole file (or a pipe) into a new NUL-terminated buffer (caller
 * frees), its pages made first (files_populate). Returns 0, or -1 with
 * errno set (EISDIR for a directory). */
int files_read_all(const char *path, char **data_out, size_t *length_out);

/* Make the pages of a new buffer of at least FILES_POPULATE_MIN bytes that
 * is about to be written through (Linux: madvise MADV_POPULATE_WRITE, one
 * call for all of them), instead of one page fault per 4 KiB page on the
 * first write to it. A hint: nothing happens where the kernel (before
 * 5.14) or the platform has no such call, or when it fails. On a
 * virtualised host a page fault can cost 10 us (bench_core measures it):
 * `bvhd fk` of the longest shared clip (2.6 MB) made 1446 faults, 475 with
 * its file buffer and output populated. */
enum { FILES_POPULATE_MIN = 64 * 1024 };
void files_populate(void *data, size_t length);

#endif

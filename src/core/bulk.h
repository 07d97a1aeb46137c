/* bulk.h - allocation of the large per-frame arrays of a clip.
 *
 * A clip's motion and derived arrays are written once, front to back, at
 * load time. Fresh pages cost a fault each (10+ us on virtual machines),
 * which can take longer than the parsing itself. Arrays of 2 MiB and more
 * are therefore aligned to 2 MiB and their whole 2 MiB pages marked for
 * transparent huge pages (Linux madvise(MADV_HUGEPAGE), a hint only:
 * without it they are plain pages). The tail past the last whole huge page
 * stays in plain pages: a huge page there would make up to 2 MiB resident
 * that the array never uses (a 2.2 MB clip held 4 MiB). The size is exact,
 * so a caller may shrink the array with realloc. The memory is released
 * with free(). Not part of the public API.
 */
#ifndef BVHD_CORE_BULK_H
#define BVHD_CORE_BULK_H

#include <stddef.h>
#include <stdlib.h>
#include <sys/mman.h>

enum { BULK_HUGE_PAGE = 2 * 1024 * 1024 };

/* Uninitialised memory for `size` bytes, or NULL. */
static inline void *bulk_alloc(size_t size)
{
    if (size < BULK_HUGE_PAGE)
        return malloc(size ? size : 1);
    void *memory = NULL;
    if (posix_memalign(&memory, BULK_HUGE_PAGE, size) != 0)
        return NULL;
#ifdef MADV_HUGEPAGE
    madvise(memory, size / BULK_HUGE_PAGE * BULK_HUGE_PAGE, MADV_HUGEPAGE);
#endif
    return memory;
}

#endif

/* json_alloc.h - jansson's allocator for the daemon: small blocks kept per
 * thread for reuse.
 *
 * Decoding one POST /ik body makes and frees about 26 small jansson
 * blocks (values, keys, buffers), more of one size than glibc's per-thread
 * cache holds, so most frees and mallocs took glibc's slower paths. This
 * allocator keeps freed blocks of up to JSON_ALLOC_SMALL_BYTES usable bytes
 * in per-thread lists (at most JSON_ALLOC_KEEP per 16-byte size class; the
 * rest go to free) and hands them out again for requests that fit. A block
 * is reused only as new storage, as malloc's own would be: nothing of a
 * request's data is kept for later. Every block is a plain malloc block,
 * so a jansson text (json_dumps) may still go to free(), and blocks made
 * before the install may come back through json_alloc_free. A thread's
 * kept blocks are freed when the thread exits.
 */
#ifndef BVHD_API_JSON_ALLOC_H
#define BVHD_API_JSON_ALLOC_H

#include <stddef.h>

enum { JSON_ALLOC_SMALL_BYTES = 128, JSON_ALLOC_KEEP = 64 };

/* Make jansson allocate through this allocator (json_set_alloc_funcs).
 * Call once, first thing in main, before other threads exist. */
void json_alloc_install(void);

/* The allocator's two functions (what json_alloc_install hands jansson). */
void *json_alloc_malloc(size_t size);
void json_alloc_free(void *block);

/* Blocks the calling thread keeps for reuse now (for tests). */
size_t json_alloc_kept(void);

#endif

/* support.h - shared pieces of the API and server tests (tests/api). */
#ifndef BVHD_TESTS_API_SUPPORT_H
#define BVHD_TESTS_API_SUPPORT_H

#include <stddef.h>

#include "core/bvh.h"
#include "server/store.h"

/* Make the next realloc of exactly `size` bytes fail (0: none). Only calls
 * from the project's own objects are seen (the test binaries link with
 * -Wl,--wrap=realloc). */
void support_fail_realloc_of(size_t size);

/* A parsed clip of `text`, or a failed test. */
bvh_clip *support_clip(const char *text);

/* A published store entry of `text` under `id` in `clips` (a new
 * reference for the caller). */
store_entry *support_publish(store *clips, const char *id, const char *text);

/* Three joints (Hips 6 channels ZXY, Spine 3 channels, Spine_end), two
 * frames of 0.5 s; and a 27-joint-free four-joint chain (Hips, Spine,
 * Neck, Neck_end), two frames of 0.5 s. */
extern const char support_tiny_bvh[];
extern const char support_four_bvh[];

/* An arm: Pelvis → Chest → UpperArm → Forearm → Hand → Hand_end, and a leg
 * Thigh → Thigh_end; 4 frames of 0.25 s. */
extern const char *const support_reach_bvh;

#endif

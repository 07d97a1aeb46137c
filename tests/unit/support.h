/* support.h - helpers shared by the cmocka unit tests of the core.
 *
 * Tests may read files (the core may not), so everything that touches the
 * file system lives here: reading a file whole, finding the shared motion
 * capture corpus and the project's own tests/data folder, and loading a
 * BVH file into a clip with cmocka assertions on the way.
 *
 * Include after <cmocka.h>'s prerequisites (stdarg.h, stddef.h, stdint.h,
 * setjmp.h); this header includes them itself.
 */
#ifndef BVHD_TESTS_UNIT_SUPPORT_H
#define BVHD_TESTS_UNIT_SUPPORT_H

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>
#include <math.h>

#include "core/bvh.h"
#include "core/ik.h"

/* Read the whole file at `path` into a new NUL-terminated buffer (caller
 * frees with free()); *length_out receives the byte count without the NUL.
 * Returns NULL (and prints why) when the file cannot be read. */
char *support_read_file(const char *path, size_t *length_out);

/* "dir/name" in a new buffer (caller frees). Never returns NULL: it fails
 * the running test when memory runs out. */
char *support_path_join(const char *dir, const char *name);

/* The shared corpus folder named by BVHD_SHARED_BVH (default
 * "../shared/bvh", the Makefile's default relative to the project root).
 * When the folder is absent: with CI=true in the environment the running
 * test FAILS; otherwise this prints a skip message and returns NULL, and
 * the caller should call skip(). */
const char *support_shared_dir(void);

/* Names (not paths) of the *.bvh files in `dir`, sorted with strcmp, in a
 * new array of new strings; returns the count (0 when none). Free with
 * support_free_names. Fails the running test when `dir` cannot be read. */
int support_list_bvh(const char *dir, char ***names_out);
void support_free_names(char **names, int count);

/* Load every clip of the shared corpus in name order (failing the running
 * test when one does not load, or when there are none), pass it to `check`
 * with its file name and `context`, and free it. Returns how many calls
 * returned nonzero, or -1 when the corpus is absent (after
 * support_shared_dir's message): the caller should then skip(). */
typedef int (*support_clip_check)(const bvh_clip *clip, const char *name, void *context);
int support_each_shared_clip(support_clip_check check, void *context);

/* The project's tests/data folder: BVHD_TEST_DATA when set, else the
 * folder beside this source file ("tests/unit/../data" as the Makefile
 * compiles it from the project root, which is where tests run). */
const char *support_data_dir(void);

/* Parse the file at `path` with default options, failing the running test
 * (with the parser's line and message) when it does not load. The caller
 * frees the clip with bvh_clip_free. */
bvh_clip *support_load_clip(const char *path);

/* The shared clip `file`, loaded with support_load_clip, or NULL (after
 * support_shared_dir's skip message; a failed test under CI=true) when the
 * corpus is absent. The caller frees it. */
bvh_clip *support_load_shared(const char *file);

/* Parse `text` (NUL-terminated) with default options, failing the running
 * test when it does not load. */
bvh_clip *support_parse_text(const char *text);

/* Fail the running test unless |actual - expected| <= tolerance (NaN fails). */
#define assert_near(actual, expected, tolerance)                                      \
    do {                                                                              \
        double actual_ = (actual), expected_ = (expected), tolerance_ = (tolerance); \
        if (!(fabs(actual_ - expected_) <= tolerance_))                              \
            fail_msg("%s = %.17g, expected %s = %.17g (tolerance %g)", #actual,       \
                     actual_, #expected, expected_, tolerance_);                      \
    } while (0)

/* The same for 3-vectors, componentwise. */
#define assert_vec3_near(actual, ex, ey, ez, tolerance)                      \
    do {                                                                     \
        const double *v_ = (actual);                                         \
        double e_[3] = {(ex), (ey), (ez)};                                   \
        for (int k_ = 0; k_ < 3; k_++)                                       \
            if (!(fabs(v_[k_] - e_[k_]) <= (tolerance)))                     \
                fail_msg("%s = (%.17g, %.17g, %.17g), expected (%.17g, %.17g, %.17g)", \
                         #actual, v_[0], v_[1], v_[2], e_[0], e_[1], e_[2]); \
    } while (0)

/* Current monotonic time in seconds, for "refused quickly" checks. */
double support_now_s(void);

/* Deterministic pseudo-random numbers (xorshift64*), so a failing run can
 * be repeated: the state is owned by the caller and must start non-zero. */
uint64_t support_random_u64(uint64_t *state);
/* Uniform in [0, 1). */
double support_random_unit(uint64_t *state);
/* Uniform in [lo, hi). */
double support_random_range(uint64_t *state, double lo, double hi);

/* Every frame's local pose (bvh_clip_frame_pose of each frame), laid out
 * frame after frame: rotations[(f · joint_count + j) · 4 ...] and
 * translations[(f · joint_count + j) · 3 ...]. The clip keeps only its
 * MOTION rows, so tests that look at many frames' locals make them here.
 * Fails the running test when memory runs out. Free with
 * support_locals_free. */
typedef struct {
    double *rotations;
    double *translations;
} support_locals;
support_locals support_clip_locals(const bvh_clip *clip);
void support_locals_free(support_locals *locals);

/* The memo tests' check: solve with `kept` (a chain that solved other poses
 * or limits before) into out_rotations / out_translations, and with a new
 * chain of the same clip from `start` to `end`, and compare to the byte:
 * true when the two outputs (every joint of the clip), errors, iteration
 * counts and chain lengths agree. results[0] is kept's, results[1] the new
 * chain's. Fails the running test when a solve fails or memory runs out. */
bool support_kept_solves_as_new(const bvh_clip *clip, ik_chain *kept, int start, int end,
                                const ik_options *options, const double *in_rotations,
                                const double *in_translations, const double target[3],
                                double *out_rotations, double *out_translations,
                                ik_result results[2]);

#endif

/* fk.c - forward kinematics: per pose (scalar) and whole clip (fk_block). */
#include "fk.h"

#include <stdbool.h>
#include <stdint.h>
#include <string.h>

#include "clip_local.h"
#include "fk_block.h"
#include "quat.h"

/* One FK step: joint j's global position and orientation from its local
 * rotation r and translation l and its parent's (already computed) ones. */
static inline void fk_joint(int parent, int j, const double *r, const double *l,
                            double *positions, double *orientations)
{
    double *p = positions + 3 * j;
    double *q = orientations + 4 * j;
    if (parent < 0) {
        vec3_copy(p, l);
        quat_copy(q, r);
    } else {
        const double *parent_q = orientations + 4 * parent;
        double rotated[3];
        quat_rotate(rotated, parent_q, l);
        vec3_add(p, positions + 3 * parent, rotated);
        quat_mul(q, parent_q, r);
    }
}

void fk_pose(const bvh_clip *clip, const double *local_rotations,
             const double *local_translations, double *positions, double *orientations)
{
    const bvh_joint *joints = clip->joints;
    for (int j = 0; j < clip->joint_count; j++) {
        const double *r = local_rotations + 4 * j;
        const double *l = local_translations + 3 * j;
        fk_joint(joints[j].parent, j, r, l, positions, orientations);
    }
}

enum { FK_FROM_MAX_JOINTS = 512 };

void fk_pose_from(const bvh_clip *clip, const double *local_rotations,
                  const double *local_translations, const double *base_rotations,
                  const double *base_translations, const double *base_positions,
                  const double *base_orientations, double *positions, double *orientations)
{
    if (clip->joint_count > FK_FROM_MAX_JOINTS) {
        fk_pose(clip, local_rotations, local_translations, positions, orientations);
        return;
    }
    /* computed[j]: joint j's result was computed, so may differ from the
     * base's; fk_joint reads only the local pose and the parent's result */
    bool computed[FK_FROM_MAX_JOINTS];
    const bvh_joint *joints = clip->joints;
    int n = clip->joint_count;
    bool rest_same = false; /* every local pose from here on is the base's */
    for (int j = 0; j < n; j++) {
        const double *r = local_rotations + 4 * j;
        const double *l = local_translations + 3 * j;
        int parent = joints[j].parent;
        /* after a computed joint (the end of a chain's run, usually) one
         * memcmp of the rest may spare the joint-by-joint compares */
        if (!rest_same && j > 0 && computed[j - 1])
            rest_same = memcmp(r, base_rotations + 4 * j, (size_t)(n - j) * 4 * sizeof *r) == 0 &&
                        memcmp(l, base_translations + 3 * j, (size_t)(n - j) * 3 * sizeof *l) == 0;
        bool compute = (parent >= 0 && computed[parent]) ||
                       (!rest_same && (!doubles_same_bits(r, base_rotations + 4 * j, 4) ||
                                       !doubles_same_bits(l, base_translations + 3 * j, 3)));
        computed[j] = compute;
        if (compute) {
            fk_joint(parent, j, r, l, positions, orientations);
        } else {
            vec3_copy(positions + 3 * j, base_positions + 3 * j);
            quat_copy(orientations + 4 * j, base_orientations + 4 * j);
        }
    }
}

void fk_rest(const bvh_clip *clip, double *positions, double *orientations)
{
    const bvh_joint *joints = clip->joints;
    for (int j = 0; j < clip->joint_count; j++) {
        double *p = positions + 3 * j;
        double *q = orientations + 4 * j;
        quat_identity(q);
        if (joints[j].parent < 0)
            vec3_copy(p, joints[j].offset);
        else
            vec3_add(p, positions + 3 * joints[j].parent, joints[j].offset);
    }
}

void fk_rest_rotated(const bvh_clip *clip, const double *rest_rotations, double *positions,
                     double *orientations)
{
    for (int j = 0; j < clip->joint_count; j++) {
        int p = clip->joints[j].parent;
        double r[4];
        if (rest_rotations)
            quat_copy(r, rest_rotations + 4 * j);
        else
            quat_identity(r);
        if (p < 0) {
            vec3_copy(positions + 3 * j, clip->joints[j].offset);
            quat_copy(orientations + 4 * j, r);
        } else {
            double d[3];
            quat_rotate(d, orientations + 4 * p, clip->joints[j].offset);
            vec3_add(positions + 3 * j, positions + 3 * p, d);
            quat_mul(orientations + 4 * j, orientations + 4 * p, r);
        }
    }
}

/* FK of one MOTION row: each joint's local pose (clip_local.h) and its
 * global one in the same pass, so nothing is stored in between. */
static void fk_row(const bvh_clip *clip, const double *row, double *positions,
                   double *orientations)
{
    const bvh_joint *joints = clip->joints;
    for (int j = 0; j < clip->joint_count; j++) {
        double r[4], l[3];
        clip_joint_local(&joints[j], row, r, l);
        fk_joint(joints[j].parent, j, r, l, positions, orientations);
    }
}

int fk_frame(const bvh_clip *clip, int frame, double *positions, double *orientations)
{
    if (frame < 0 || frame >= clip->frame_count)
        return BVHD_E_RANGE;
    fk_row(clip, clip->motion + (size_t)frame * (size_t)clip->channel_count, positions,
           orientations);
    return 0;
}

int fk_range_count(const bvh_clip *clip, int first, int end, int step)
{
    if (step < 1 || first < 0 || end < first || end > clip->frame_count)
        return BVHD_E_RANGE;
    if (end == first)
        return 0;
    return (end - first - 1) / step + 1;
}

int fk_path_available(fk_path path)
{
    if (path == FK_PATH_AVX512)
        return fk_block_avx2_available() && fk_block_avx512_available();
    return path != FK_PATH_AVX2 || fk_block_avx2_available();
}

fk_path fk_path_auto(void)
{
    return fk_block_avx2_available() ? FK_PATH_AVX2 : FK_PATH_SCALAR;
}

const char *fk_path_name(fk_path path)
{
    if (path == FK_PATH_AUTO)
        path = fk_path_auto();
    return path == FK_PATH_AVX512 ? "avx512" : path == FK_PATH_AVX2 ? "avx2" : "scalar";
}

int fk_frames_on(fk_path path, const bvh_clip *clip, int first, int end, int step,
                 double *positions, double *orientations)
{
    int count = fk_range_count(clip, first, end, step);
    if (count < 0)
        return count;
    size_t joints = (size_t)clip->joint_count;
    int done = 0;
    if (path == FK_PATH_AUTO)
        path = fk_path_auto();
    if (path == FK_PATH_AVX512)
        path = FK_PATH_AVX2; /* the double path has no 16-lane form */
    if (path == FK_PATH_AVX2 && fk_block_avx2_available() && count >= FK_BLOCK_FRAMES) {
        int depth = fk_block_max_depth(clip);
        if (depth >= 0 && depth < FK_BLOCK_MAX_DEPTH) {
            done = count - count % FK_BLOCK_FRAMES;
            fk_block_avx2(clip, first, done, step, positions, orientations);
        }
    }
    for (int k = done; k < count; k++)
        fk_frame(clip, first + k * step, positions + (size_t)k * joints * 3,
                 orientations + (size_t)k * joints * 4);
    return count;
}

int fk_frames(const bvh_clip *clip, int first, int end, int step,
              double *positions, double *orientations)
{
    return fk_frames_on(FK_PATH_AUTO, clip, first, end, step, positions, orientations);
}

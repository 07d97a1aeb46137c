/* fk.h - forward kinematics over a clip's skeleton.
 *
 * Root to leaves, in file order (parents come first):
 *     Q_i = Q_parent · R_i
 *     P_i = P_parent + Q_parent · L_i
 * where R_i is the joint's local rotation and L_i its local translation
 * (position channels where the joint has them, else its OFFSET). A root's
 * parent is the identity at the origin. Outputs are GLOBAL (world space):
 * positions in clip units, orientations as unit quaternions [x, y, z, w].
 *
 * All buffers belong to the caller: positions hold 3 doubles per joint,
 * orientations 4 (both required: a child's position needs its parent's
 * orientation). Nothing here allocates.
 */
#ifndef BVHD_CORE_FK_H
#define BVHD_CORE_FK_H

#include "bvh.h"

/* FK of an arbitrary local pose (joint_count rotations and translations). */
void fk_pose(const bvh_clip *clip, const double *local_rotations,
             const double *local_translations, double *positions, double *orientations);

/* fk_pose of (local_rotations, local_translations), bit for bit, given
 * base_positions and base_orientations that are fk_pose of another pose
 * (base_rotations, base_translations): a joint whose local rotation and
 * translation are that pose's bits and whose parent's result is the base's
 * bits is copied from the base instead of computed (an IK solution differs
 * from its starting pose in one chain). */
void fk_pose_from(const bvh_clip *clip, const double *local_rotations,
                  const double *local_translations, const double *base_rotations,
                  const double *base_translations, const double *base_positions,
                  const double *base_orientations, double *positions, double *orientations);

/* The rest pose (T-pose): every R_i = I and every L_i = OFFSET. */
void fk_rest(const bvh_clip *clip, double *positions, double *orientations);

/* FK of a rest pose with its own joint rotations: every L_i = OFFSET and
 * R_i = rest_rotations[i] (joint_count [x, y, z, w]; NULL: the identity,
 * which is fk_rest). What a rig's rest pose is when its T-pose is not the
 * all-zero one (humanoid rest, retargeting, VMC). */
void fk_rest_rotated(const bvh_clip *clip, const double *rest_rotations, double *positions,
                     double *orientations);

/* FK of frame `frame` (0-based), its local pose computed from the frame's
 * MOTION row on the way (scalar, no allocation). Returns 0, or
 * BVHD_E_RANGE for a frame outside [0, frame_count). */
int fk_frame(const bvh_clip *clip, int frame, double *positions, double *orientations);

/* FK of frames first, first + step, ... while < end, written back to back
 * (frame k at positions + k·joint_count·3). Returns the number of frames
 * written, or BVHD_E_RANGE when first/end/step do not describe a range in
 * the clip (step must be >= 1; an empty range writes 0 frames).
 *
 * This is the whole-clip path: four frames at a time, structure-of-arrays
 * across frames, with AVX2 when the CPU has it (chosen at run time, see
 * fk_path), and its results are bit-identical to fk_frame's on every path.
 * It is pure and reentrant: to use several cores, call it from several
 * threads on disjoint frame ranges and output slices (cmd_fk does). */
int fk_frames(const bvh_clip *clip, int first, int end, int step,
              double *positions, double *orientations);

/* Which implementation fk_frames_on runs. */
typedef enum {
    FK_PATH_AUTO = 0, /* the fastest this CPU has (what fk_frames uses) */
    FK_PATH_SCALAR,   /* one frame at a time, fk_frame's code */
    FK_PATH_AVX2,     /* four frames per AVX2 vector (fk_frames_f32: eight) */
    FK_PATH_AVX512    /* fk_frames_f32: sixteen frames per AVX-512 vector;
                       * fk_frames runs its AVX2 code */
} fk_path;

/* True when `path` can run on this CPU (AUTO and SCALAR always can). */
int fk_path_available(fk_path path);

/* The path AUTO resolves to here, and a name for it ("avx512", "avx2",
 * "scalar"). */
fk_path fk_path_auto(void);
const char *fk_path_name(fk_path path);

/* fk_frames on a chosen path (for tests and benchmarks): the same contract
 * and the same results. A path the CPU lacks runs the scalar code. */
int fk_frames_on(fk_path path, const bvh_clip *clip, int first, int end, int step,
                 double *positions, double *orientations);

/* fk_frames with float32 results, for outputs that are float32 anyway (the
 * f32 dump, binary frames): the same range contract and layout, positions
 * 3 floats per joint, orientations 4 (NULL: not written, which is faster).
 * The vector paths compute in float32 with FMA (16 frames per AVX-512
 * vector or 8 per AVX2 one, chosen at run time; fk_path_auto_f32); they
 * agree with fk_frames to a few 1e-7 of the skeleton's height, not bit for
 * bit. Angles of 1440 degrees or more (or NaN) and clips of more than 768
 * channels take the scalar path (fk_frame's double arithmetic, rounded).
 * Returns the number of frames written, BVHD_E_RANGE as fk_frames, or
 * BVHD_E_ARGUMENT for a skeleton deeper than 63 joints or whose joints are
 * not in depth-first order (never a parsed clip; that is checked first, so
 * an empty range tells whether a clip is supported): use fk_frames there. */
int fk_frames_f32(const bvh_clip *clip, int first, int end, int step,
                  float *positions, float *orientations);

/* fk_frames_f32 on a chosen path (a path the CPU lacks runs the scalar
 * code), and the path its AUTO resolves to here. */
int fk_frames_f32_on(fk_path path, const bvh_clip *clip, int first, int end, int step,
                     float *positions, float *orientations);
fk_path fk_path_auto_f32(void);

/* Number of frames fk_frames writes for a range, or BVHD_E_RANGE. */
int fk_range_count(const bvh_clip *clip, int first, int end, int step);

#endif

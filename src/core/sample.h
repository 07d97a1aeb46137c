/* sample.h - the clip's pose at any time t in seconds.
 *
 * Frame k sits at t = k · frame_time_s. Between two frames, joint rotations
 * are slerped and translations linearly interpolated.
 *   - loop == false: t clamps to [0, (frame_count - 1) · frame_time_s].
 *   - loop == true: t wraps modulo the clip duration frame_count ·
 *     frame_time_s, and the last frame blends into the first over the last
 *     frame interval (a cyclic clip then plays seamlessly).
 * Outputs are LOCAL poses (joint_count rotations [x, y, z, w] and
 * translations) in caller-owned buffers; feed them to fk_pose().
 */
#ifndef BVHD_CORE_SAMPLE_H
#define BVHD_CORE_SAMPLE_H

#include <stdbool.h>

#include "bvh.h"

/* Duration in seconds: frame_count · frame_time_s. */
double sample_duration(const bvh_clip *clip);

/* Sample the local pose at time t_s. Returns 0, BVHD_E_ARGUMENT for a
 * non-finite t, or BVHD_E_RANGE for a clip without frames. When
 * frame_position is non-NULL it receives the fractional frame index
 * sampled (for example 12.25). */
int sample_pose(const bvh_clip *clip, double t_s, bool loop, double *local_rotations,
                double *local_translations, double *frame_position);

#endif

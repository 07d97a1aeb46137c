/* keyframe.h - sparse keyframes interpolated into every frame of a clip.
 *
 * A keyframe job holds one track per joint of a clip. A track has its own
 * rotation keys and translation keys, each a list of times in seconds,
 * strictly increasing, with a LOCAL value (in the parent's frame):
 *   - rotations: unit quaternions [x, y, z, w], slerped along the shorter
 *     arc between neighbouring keys;
 *   - translations: 3-vectors in clip units (the values of the joint's
 *     position channels), interpolated linearly.
 * A track with no rotation keys keeps the identity (rest) rotation; with no
 * translation keys it keeps the joint's OFFSET.
 *
 * Without a cycle (cycle_period_s == 0) a track is constant before its
 * first key and after its last one. With a cycle (cycle_period_s > 0) every
 * key time lies in [0, period] and time wraps: t and t + period give the
 * same local values, the last key blending into the first across the
 * period boundary. cycle_advance is then added to the translation of every
 * root joint (parent -1), spread linearly over time:
 *     translation(t) = keyed(t mod period) + cycle_advance · t / period,
 * so a walk keyed once in place repeats while the root moves on.
 *
 * Like the other core jobs this does no I/O and keeps no state: the caller
 * owns the job and its arrays, and keyframe_fill writes into a clip made by
 * bvh_clip_new().
 */
#ifndef BVHD_CORE_KEYFRAME_H
#define BVHD_CORE_KEYFRAME_H

#include "bvh.h"

typedef struct {
    int rotation_count;               /* rotation keys; 0 keeps the rest rotation */
    const double *rotation_times_s;   /* rotation_count times, strictly increasing */
    const double *rotations;          /* 4 per key: unit [x, y, z, w], local */
    int translation_count;            /* translation keys; 0 keeps the OFFSET */
    const double *translation_times_s;/* translation_count times, strictly increasing */
    const double *translations;       /* 3 per key: local, clip units */
} keyframe_track;

typedef struct {
    const keyframe_track *tracks;     /* track_count tracks in the clip's joint order */
    int track_count;                  /* must equal the clip's joint_count */
    double cycle_period_s;            /* 0: no cycle; > 0: time wraps with this period */
    double cycle_advance[3];          /* root translation gained per period (needs a period) */
} keyframe_job;

/* Check a job against a clip: track_count equals joint_count, counts are
 * >= 0 with non-NULL arrays, times are finite and strictly increasing
 * (and inside [0, period] with a cycle), rotations are finite unit
 * quaternions (|q| within 1e-6 of 1), translations and the cycle are
 * finite, and an advance comes with a period. Returns 0 or
 * BVHD_E_ARGUMENT with a message naming the joint and key. */
int keyframe_validate(const bvh_clip *clip, const keyframe_job *job, bvhd_error *err);

/* The local pose at time t_s (seconds, finite) of a validated job:
 * joint_count rotations [x, y, z, w] and joint_count translations, in
 * caller-owned buffers. At a key's time the key's value is returned as is
 * (plus the root advance with a cycle). */
void keyframe_sample(const bvh_clip *clip, const keyframe_job *job, double t_s,
                     double *local_rotations, double *local_translations);

/* Fill every MOTION row of `clip`: row k is the pose at t = k ·
 * frame_time_s turned into channel values by bvh_pose_to_channels (Euler
 * degrees in each joint's channel order, positions in clip units), then
 * recompute the clip's derived data. Validates the job first; allocates
 * one pose buffer for the call, nothing per frame. Returns 0,
 * BVHD_E_ARGUMENT for a bad job or BVHD_E_NOMEM. */
int keyframe_fill(bvh_clip *clip, const keyframe_job *job, bvhd_error *err);

/* Round every MOTION value to `decimals` decimal places (0..15), writing
 * -0 as 0, and recompute the derived data. Shorter, platform-stable text
 * for bvh_write. Returns 0, BVHD_E_ARGUMENT for decimals out of range or
 * BVHD_E_NOMEM. */
int keyframe_round_motion(bvh_clip *clip, int decimals, bvhd_error *err);

/* The local rotation of `joint` for angles in degrees given in the order
 * of the joint's rotation channels (as many angles as it has rotation
 * channels, at most 3): R = R1 · R2 · R3 for the channels as listed. A
 * joint without rotation channels gets the identity. */
void keyframe_joint_rotation(const bvh_joint *joint, const double *angles_deg, double q[4]);

#endif

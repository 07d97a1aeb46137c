/* clip_local.h - one joint's local pose from its MOTION values (internal).
 *
 * The clip keeps only its MOTION rows (the channel values exactly as the
 * file holds them); every local pose is derived from a row when it is
 * needed. This header holds that one derivation, shared by the clip model
 * (bvh_clip_frame_pose, bvh_channels_to_pose), per-pose FK (fk_frame),
 * sampling and the scalar path of whole-clip FK, so all of them give
 * bit-identical results. fk_block.c repeats the same operations in the same
 * order four frames at a time. Not part of the public API.
 *
 * Rotation channels are Euler angles in degrees; each becomes the unit
 * quaternion (sin(a/2)·axis, cos(a/2)), multiplied on the right in the
 * order the CHANNELS line lists them. Quaternions are [x, y, z, w].
 */
#ifndef BVHD_CORE_CLIP_LOCAL_H
#define BVHD_CORE_CLIP_LOCAL_H

#include <math.h>

#include "bvh.h"

enum { CLIP_SINCOS_ENTRIES = 361 };

/* sin and cos of k degrees for k = -180..180, correctly rounded:
 * [2 (k + 180)] is sin, [2 (k + 180) + 1] is cos (sincos_table.c). */
extern const double clip_sincos_table[2 * CLIP_SINCOS_ENTRIES];

/* 1.5 · 2^52: (x + M) - M rounds x to the nearest integer (ties to even)
 * for |x| < 2^51, in plain double arithmetic (no -ffast-math here). */
#define CLIP_ROUND_MAGIC 6755399441055744.0

/* Angles beyond this (or NaN) are first reduced with fmod (exact), which
 * the vector path leaves to the scalar one; below it every step of
 * clip_half_sincos_deg is exact but the polynomials and the last sums. */
#define CLIP_ANGLE_LIMIT 1e12

/* Polynomials of sin and cos on |r| <= 0.5 degree (in radians, 0.0088):
 * Taylor terms to r^5 and r^6, whose remainders (r^7/7!, r^8/8!) are below
 * 1e-18, under a hundredth of an ulp of the results. */
#define CLIP_S3 (-1.0 / 6.0)
#define CLIP_S5 (1.0 / 120.0)
#define CLIP_C2 (-1.0 / 2.0)
#define CLIP_C4 (1.0 / 24.0)
#define CLIP_C6 (-1.0 / 720.0)

/* sin and cos of HALF of angle_deg (degrees), within about 1 ulp:
 *   1. whole turns are removed: v = a - 720·round(a / 720), exact
 *      (Sterbenz), so v/2 is in [-180, 180];
 *   2. h = v/2 = k + d with k = round(h) a whole degree, d in [-0.5, 0.5];
 *   3. sin(k + d) = sin k · cos d + cos k · sin d (and the cos likewise),
 *      with sin k, cos k from the table and sin d, cos d by polynomial.
 * fk_block.c does exactly these operations in this order, 4 lanes wide. */
static inline void clip_half_sincos_deg(double angle_deg, double *sin_out, double *cos_out)
{
    if (!(fabs(angle_deg) < CLIP_ANGLE_LIMIT)) {
        angle_deg = fmod(angle_deg, 720.0); /* exact; NaN for NaN and infinities */
        if (isnan(angle_deg)) {
            *sin_out = angle_deg;
            *cos_out = angle_deg;
            return;
        }
    }
    double turns = (angle_deg * (1.0 / 720.0) + CLIP_ROUND_MAGIC) - CLIP_ROUND_MAGIC;
    double half = (angle_deg - turns * 720.0) * 0.5;
    double whole = (half + CLIP_ROUND_MAGIC) - CLIP_ROUND_MAGIC;
    double r = (half - whole) * (3.14159265358979323846 / 180.0);
    double r2 = r * r;
    double sin_r = r + r * r2 * (CLIP_S3 + r2 * CLIP_S5);
    double cos_r = 1.0 + r2 * (CLIP_C2 + r2 * (CLIP_C4 + r2 * CLIP_C6));
    const double *entry = clip_sincos_table + 2 * ((int)whole + 180);
    *sin_out = entry[0] * cos_r + entry[1] * sin_r;
    *cos_out = entry[1] * cos_r - entry[0] * sin_r;
}

/* rotation · (s·axis, c) for one rotation channel, in place. */
static inline void clip_turn(double rotation[4], int channel, double s, double c)
{
    double x = rotation[0], y = rotation[1], z = rotation[2], w = rotation[3];
    if (channel == BVH_XROTATION) {
        rotation[0] = w * s + x * c; rotation[1] = y * c + z * s;
        rotation[2] = z * c - y * s; rotation[3] = w * c - x * s;
    } else if (channel == BVH_YROTATION) {
        rotation[0] = x * c - z * s; rotation[1] = w * s + y * c;
        rotation[2] = x * s + z * c; rotation[3] = w * c - y * s;
    } else {
        rotation[0] = x * c + y * s; rotation[1] = y * c - x * s;
        rotation[2] = w * s + z * c; rotation[3] = w * c - z * s;
    }
}

/* Local rotation [x, y, z, w] and translation (position channels where
 * present, else OFFSET) of `joint` from its values in the MOTION `row`.
 * The first rotation channel sets the rotation outright (the identity times
 * it), the others multiply on the right. */
static inline void clip_joint_local(const bvh_joint *joint, const double *row,
                                    double rotation[4], double translation[3])
{
    rotation[0] = 0.0; rotation[1] = 0.0; rotation[2] = 0.0; rotation[3] = 1.0;
    translation[0] = joint->offset[0];
    translation[1] = joint->offset[1];
    translation[2] = joint->offset[2];
    const double *values = row + joint->channel_base;
    int turned = 0;
    for (int c = 0; c < joint->channel_count; c++) {
        int channel = joint->channels[c];
        if (channel < BVH_XROTATION) {
            translation[channel] = values[c];
            continue;
        }
        double s, k;
        clip_half_sincos_deg(values[c], &s, &k);
        if (turned) {
            clip_turn(rotation, channel, s, k);
        } else {
            rotation[channel - BVH_XROTATION] = s;
            rotation[3] = k;
            turned = 1;
        }
    }
}

#endif

/* sample.c - interpolated poses between frames. */
#include "sample.h"

#include <math.h>

#include "quat.h"

double sample_duration(const bvh_clip *clip)
{
    return clip->frame_count * clip->frame_time_s;
}

int sample_pose(const bvh_clip *clip, double t_s, bool loop, double *local_rotations,
                double *local_translations, double *frame_position)
{
    if (!isfinite(t_s))
        return BVHD_E_ARGUMENT;
    if (clip->frame_count <= 0)
        return BVHD_E_RANGE;
    int frames = clip->frame_count;
    double position = t_s / clip->frame_time_s;
    int a, b;
    double w;
    if (loop) {
        position = fmod(position, (double)frames);
        if (position < 0.0)
            position += frames;
        a = (int)floor(position);
        if (a >= frames) /* fmod rounding at the very top */
            a = frames - 1;
        w = position - a;
        b = a + 1 == frames ? 0 : a + 1;
    } else {
        double last = frames - 1;
        if (position < 0.0)
            position = 0.0;
        if (position > last)
            position = last;
        a = (int)floor(position);
        w = position - a;
        b = a + 1 < frames ? a + 1 : a;
    }
    size_t joints = (size_t)clip->joint_count;
    const double *ra = clip->local_rotations + 4 * joints * (size_t)a;
    const double *rb = clip->local_rotations + 4 * joints * (size_t)b;
    const double *ta = clip->local_translations + 3 * joints * (size_t)a;
    const double *tb = clip->local_translations + 3 * joints * (size_t)b;
    for (size_t j = 0; j < joints; j++) {
        quat_slerp(local_rotations + 4 * j, ra + 4 * j, rb + 4 * j, w);
        vec3_lerp(local_translations + 3 * j, ta + 3 * j, tb + 3 * j, w);
    }
    if (frame_position)
        *frame_position = position;
    return 0;
}

/* sample.c - interpolated poses between frames. */
#include "sample.h"

#include <math.h>

#include "clip_local.h"
#include "quat.h"

double sample_duration(const bvh_clip *clip)
{
    return clip->frame_count * clip->frame_time_s;
}

int sample_locate(double frame_time_s, int frame_count, double t_s, bool loop,
                  double *position_out, double *time_out)
{
    if (!isfinite(t_s) || !(isfinite(frame_time_s) && frame_time_s > 0.0))
        return BVHD_E_ARGUMENT;
    if (frame_count <= 0)
        return BVHD_E_RANGE;
    double frames = frame_count;
    double position = t_s / frame_time_s;
    if (loop) {
        if (!isfinite(position))
            return BVHD_E_ARGUMENT;
        position = fmod(position, frames);
        if (position < 0.0)
            position += frames;
        if (position >= frames) /* -tiny + frames rounds to frames: the loop point */
            position = 0.0;
    } else {
        double last = frames - 1.0;
        if (position < 0.0)
            position = 0.0;
        if (position > last)
            position = last;
    }
    *position_out = position;
    if (time_out)
        *time_out = position * frame_time_s;
    return 0;
}

int sample_pose(const bvh_clip *clip, double t_s, bool loop, double *local_rotations,
                double *local_translations, double *frame_position)
{
    double position;
    int rc = sample_locate(clip->frame_time_s, clip->frame_count, t_s, loop, &position, NULL);
    if (rc)
        return rc;
    int frames = clip->frame_count;
    int a = (int)floor(position); /* sample_locate keeps position below frames */
    double w = position - a;
    int b = a + 1 < frames ? a + 1 : loop ? 0 : a;
    /* frame a's local pose straight into the outputs, then each joint of
     * frame b computed on the spot and blended in: no scratch, no
     * allocation */
    const double *row_a = clip->motion + (size_t)a * (size_t)clip->channel_count;
    const double *row_b = clip->motion + (size_t)b * (size_t)clip->channel_count;
    bvh_channels_to_pose(clip, row_a, local_rotations, local_translations);
    for (int j = 0; j < clip->joint_count; j++) {
        double rb[4], tb[3];
        clip_joint_local(&clip->joints[j], row_b, rb, tb);
        double *r = local_rotations + 4 * (size_t)j, *t = local_translations + 3 * (size_t)j;
        quat_slerp(r, r, rb, w);
        vec3_lerp(t, t, tb, w);
    }
    if (frame_position)
        *frame_position = position;
    return 0;
}

/* keyframe.c - slerp / lerp of sparse keys into a clip's MOTION rows. */
#include "keyframe.h"

#include <math.h>
#include <stdlib.h>

#include "quat.h"

/* ---- finding the two keys around a time -------------------------------- */

/* Keys a and b around a time and the weight of b: value = mix(a, b, weight).
 * a == b (weight 0) when the time sits on a key or outside a clamped range. */
typedef struct {
    int a;
    int b;
    double weight;
} key_span;

/* The span of `time_s` among `count` (>= 1) strictly increasing times.
 * Without a period the range clamps; with one, time_s is already wrapped
 * into [0, period) and the last key blends into the first. */
static key_span find_span(const double *times, int count, double time_s, double period_s)
{
    key_span span = {0, 0, 0.0};
    int last = count - 1;
    if (count == 1 || time_s == times[0])
        return span;
    if (time_s == times[last]) {
        span.a = span.b = last;
        return span;
    }
    if (time_s < times[0] || time_s > times[last]) {
        double gap = times[0] + period_s - times[last];
        if (!(period_s > 0.0) || !(gap > 0.0)) {
            span.a = span.b = time_s < times[0] ? 0 : last;
            return span;
        }
        double from = time_s > times[last] ? times[last] : times[last] - period_s;
        span.a = last;
        span.b = 0;
        span.weight = (time_s - from) / gap;
        return span;
    }
    /* times[lo] <= time_s < times[hi] */
    int lo = 0, hi = last;
    while (hi - lo > 1) {
        int mid = lo + (hi - lo) / 2;
        if (times[mid] <= time_s)
            lo = mid;
        else
            hi = mid;
    }
    span.a = lo;
    span.b = hi;
    span.weight = (time_s - times[lo]) / (times[hi] - times[lo]);
    if (span.weight == 0.0)
        span.b = lo;
    return span;
}

/* ---- validation ---------------------------------------------------------- */

static int check_times(const bvh_clip *clip, int joint, const char *kind, const double *times,
                       int count, double period_s, bvhd_error *err)
{
    const char *name = clip->joints[joint].name;
    for (int k = 0; k < count; k++) {
        if (!isfinite(times[k]))
            return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0,
                                  "joint \"%s\": %s key %d has a non-finite time", name, kind, k);
        if (k > 0 && !(times[k] > times[k - 1]))
            return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0,
                                  "joint \"%s\": %s key %d at %g s does not come after %g s",
                                  name, kind, k, times[k], times[k - 1]);
        if (period_s > 0.0 && (times[k] < 0.0 || times[k] > period_s))
            return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0,
                                  "joint \"%s\": %s key %d at %g s is outside the cycle [0, %g] s",
                                  name, kind, k, times[k], period_s);
    }
    return 0;
}

static int check_values(const bvh_clip *clip, int joint, const char *kind, const double *values,
                        int count, int width, bvhd_error *err)
{
    const char *name = clip->joints[joint].name;
    for (int k = 0; k < count; k++) {
        const double *v = values + (size_t)k * (size_t)width;
        double norm_squared = 0.0;
        for (int c = 0; c < width; c++) {
            if (!isfinite(v[c]))
                return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0,
                                      "joint \"%s\": %s key %d has a non-finite value",
                                      name, kind, k);
            norm_squared += v[c] * v[c];
        }
        if (width == 4 && !(fabs(sqrt(norm_squared) - 1.0) <= 1e-6))
            return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0,
                                  "joint \"%s\": rotation key %d is not a unit quaternion",
                                  name, k);
    }
    return 0;
}

int keyframe_validate(const bvh_clip *clip, const keyframe_job *job, bvhd_error *err)
{
    if (job->track_count != clip->joint_count || (job->track_count > 0 && job->tracks == NULL))
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0,
                              "%d keyframe tracks for a clip of %d joints", job->track_count,
                              clip->joint_count);
    double period_s = job->cycle_period_s;
    if (!isfinite(period_s) || period_s < 0.0)
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0,
                              "the cycle period must be finite and >= 0, not %g", period_s);
    for (int a = 0; a < 3; a++) {
        if (!isfinite(job->cycle_advance[a]))
            return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0, "the cycle advance is not finite");
        if (job->cycle_advance[a] != 0.0 && period_s == 0.0)
            return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0,
                                  "a cycle advance needs a cycle period");
    }
    for (int j = 0; j < job->track_count; j++) {
        const keyframe_track *track = &job->tracks[j];
        if (track->rotation_count < 0 || track->translation_count < 0 ||
            (track->rotation_count > 0 &&
             (track->rotation_times_s == NULL || track->rotations == NULL)) ||
            (track->translation_count > 0 &&
             (track->translation_times_s == NULL || track->translations == NULL)))
            return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0,
                                  "joint \"%s\": a key count is negative or its arrays are missing",
                                  clip->joints[j].name);
        int rc = check_times(clip, j, "rotation", track->rotation_times_s, track->rotation_count,
                             period_s, err);
        if (rc == 0)
            rc = check_values(clip, j, "rotation", track->rotations, track->rotation_count, 4, err);
        if (rc == 0)
            rc = check_times(clip, j, "translation", track->translation_times_s,
                             track->translation_count, period_s, err);
        if (rc == 0)
            rc = check_values(clip, j, "translation", track->translations,
                              track->translation_count, 3, err);
        if (rc)
            return rc;
    }
    return 0;
}

/* ---- sampling ------------------------------------------------------------- */

void keyframe_sample(const bvh_clip *clip, const keyframe_job *job, double t_s,
                     double *local_rotations, double *local_translations)
{
    double period_s = job->cycle_period_s;
    double cycle_time_s = t_s;
    if (period_s > 0.0) {
        cycle_time_s = fmod(t_s, period_s);
        if (cycle_time_s < 0.0)
            cycle_time_s += period_s;
        if (cycle_time_s >= period_s) /* rounding of a tiny negative remainder */
            cycle_time_s = 0.0;
    }
    for (int j = 0; j < clip->joint_count; j++) {
        const keyframe_track *track = &job->tracks[j];
        double *rotation = local_rotations + 4 * (size_t)j;
        double *translation = local_translations + 3 * (size_t)j;

        if (track->rotation_count == 0) {
            quat_identity(rotation);
        } else {
            key_span span = find_span(track->rotation_times_s, track->rotation_count,
                                      cycle_time_s, period_s);
            const double *a = track->rotations + 4 * (size_t)span.a;
            const double *b = track->rotations + 4 * (size_t)span.b;
            if (span.a == span.b)
                quat_copy(rotation, a);
            else
                quat_slerp(rotation, a, b, span.weight);
        }

        if (track->translation_count == 0) {
            vec3_copy(translation, clip->joints[j].offset);
        } else {
            key_span span = find_span(track->translation_times_s, track->translation_count,
                                      cycle_time_s, period_s);
            const double *a = track->translations + 3 * (size_t)span.a;
            const double *b = track->translations + 3 * (size_t)span.b;
            if (span.a == span.b)
                vec3_copy(translation, a);
            else
                vec3_lerp(translation, a, b, span.weight);
        }
        if (period_s > 0.0 && clip->joints[j].parent < 0) {
            double advance[3];
            vec3_scale(advance, job->cycle_advance, t_s / period_s);
            vec3_add(translation, translation, advance);
        }
    }
}

int keyframe_fill(bvh_clip *clip, const keyframe_job *job, bvhd_error *err)
{
    int rc = keyframe_validate(clip, job, err);
    if (rc)
        return rc;
    size_t joints = (size_t)clip->joint_count;
    double *pose = malloc(joints * 7 * sizeof *pose);
    if (pose == NULL)
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    double *rotations = pose, *translations = pose + joints * 4;
    for (int f = 0; f < clip->frame_count; f++) {
        keyframe_sample(clip, job, f * clip->frame_time_s, rotations, translations);
        bvh_pose_to_channels(clip, rotations, translations,
                             clip->motion + (size_t)f * (size_t)clip->channel_count);
    }
    free(pose);
    return bvh_clip_derive(clip, err);
}

int keyframe_round_motion(bvh_clip *clip, int decimals, bvhd_error *err)
{
    if (decimals < 0 || decimals > 15)
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0,
                              "decimals must be 0..15, not %d", decimals);
    double scale = 1.0; /* 10^decimals, exact for decimals <= 22 */
    for (int d = 0; d < decimals; d++)
        scale *= 10.0;
    size_t values = (size_t)clip->frame_count * (size_t)clip->channel_count;
    for (size_t i = 0; i < values; i++) {
        double scaled = clip->motion[i] * scale;
        /* past 2^52 every double is already a whole number of units */
        if (fabs(scaled) < 4503599627370496.0)
            clip->motion[i] = round(scaled) / scale;
        if (clip->motion[i] == 0.0)
            clip->motion[i] = 0.0;
    }
    return bvh_clip_derive(clip, err);
}

/* ---- Euler keys ------------------------------------------------------------ */

void keyframe_joint_rotation(const bvh_joint *joint, const double *angles_deg, double q[4])
{
    quat_identity(q);
    int angle = 0;
    for (int c = 0; c < joint->channel_count && angle < 3; c++) {
        int channel = joint->channels[c];
        if (channel < BVH_XROTATION)
            continue;
        double half = 0.5 * angles_deg[angle++] * BVHD_DEG_TO_RAD;
        double r[4] = {0.0, 0.0, 0.0, cos(half)};
        r[channel - BVH_XROTATION] = sin(half);
        quat_mul(q, q, r);
    }
}

/* test_keyframe.c - sparse keys interpolated into frames (src/core/keyframe.{h,c}).
 *
 * Expected values are worked out by hand: rotations about one axis slerp
 * by angle, so halfway between Rx(0) and Rx(90) is Rx(45); a cycle of
 * period P maps t and t + P to the same keyed values, the root moving on
 * by the advance; Euler keys compose in channel order, "Zrotation
 * Xrotation Yrotation" meaning R = Rz·Rx·Ry.
 */
#include "support.h"

#include <math.h>
#include <string.h>

#include "core/keyframe.h"
#include "core/quat.h"

static const double TIGHT = 1e-12;

/* ---- fixtures -------------------------------------------------------------- */

/* Root "Hips" (6 channels) -> "Leg" (ZXY) -> its End Site. */
static bvh_clip *two_joint_clip(int frame_count, double frame_time_s)
{
    bvh_joint joints[3];
    memset(joints, 0, sizeof joints);
    joints[0].name = "Hips";
    joints[0].parent = -1;
    vec3_set(joints[0].offset, 1.0, 2.0, 3.0);
    joints[0].channel_count = 6;
    const unsigned char root_channels[6] = {BVH_XPOSITION, BVH_YPOSITION, BVH_ZPOSITION,
                                            BVH_ZROTATION, BVH_XROTATION, BVH_YROTATION};
    memcpy(joints[0].channels, root_channels, 6);
    joints[1].name = "Leg";
    joints[1].parent = 0;
    vec3_set(joints[1].offset, 0.0, -10.0, 0.0);
    joints[1].channel_count = 3;
    const unsigned char leg_channels[3] = {BVH_ZROTATION, BVH_XROTATION, BVH_YROTATION};
    memcpy(joints[1].channels, leg_channels, 3);
    joints[2].name = "Leg_end";
    joints[2].parent = 1;
    vec3_set(joints[2].offset, 0.0, -10.0, 0.0);
    joints[2].end_site = true;
    bvh_clip *clip = NULL;
    bvhd_error err = {0};
    assert_int_equal(bvh_clip_new(joints, 3, frame_count, frame_time_s, &clip, &err), 0);
    assert_non_null(clip);
    return clip;
}

static void x_rotation(double q[4], double angle_deg)
{
    double axis[3] = {1.0, 0.0, 0.0};
    quat_from_axis_angle(q, axis, angle_deg * BVHD_DEG_TO_RAD);
}

/* Same rotation, whatever the quaternions' signs. */
static void assert_same_rotation(const double *actual, const double *expected, double tolerance)
{
    double plus = 0.0, minus = 0.0;
    for (int k = 0; k < 4; k++) {
        plus = fmax(plus, fabs(actual[k] - expected[k]));
        minus = fmax(minus, fabs(actual[k] + expected[k]));
    }
    if (!(fmin(plus, minus) <= tolerance))
        fail_msg("rotation (%.17g, %.17g, %.17g, %.17g), expected (%.17g, %.17g, %.17g, %.17g)",
                 actual[0], actual[1], actual[2], actual[3], expected[0], expected[1],
                 expected[2], expected[3]);
}

/* Angle in degrees of the rotation taking a to b. */
static double angle_between_deg(const double a[4], const double b[4])
{
    double d = fabs(a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]);
    return 2.0 * acos(fmin(1.0, d)) * BVHD_RAD_TO_DEG;
}

typedef struct {
    double rotations[3 * 4];
    double translations[3 * 3];
} pose;

static void sample(const bvh_clip *clip, const keyframe_job *job, double t_s, pose *out)
{
    keyframe_sample(clip, job, t_s, out->rotations, out->translations);
}

/* ---- Euler keys ----------------------------------------------------------------- */

static void test_joint_rotation_composes_in_channel_order(void **state)
{
    (void)state;
    bvh_clip *clip = two_joint_clip(1, 0.1);
    /* Zrotation 90 alone turns x onto y */
    double q[4], v[3], x[3] = {1.0, 0.0, 0.0};
    double angles[3] = {90.0, 0.0, 0.0};
    keyframe_joint_rotation(&clip->joints[1], angles, q);
    quat_rotate(v, q, x);
    assert_vec3_near(v, 0.0, 1.0, 0.0, TIGHT);

    /* R = Rz(30)·Rx(40)·Ry(50), built from axis-angle products */
    double zxy[3] = {30.0, 40.0, 50.0};
    keyframe_joint_rotation(&clip->joints[1], zxy, q);
    double rz[4], rx[4], ry[4], expected[4];
    double az[3] = {0, 0, 1}, ax[3] = {1, 0, 0}, ay[3] = {0, 1, 0};
    quat_from_axis_angle(rz, az, 30.0 * BVHD_DEG_TO_RAD);
    quat_from_axis_angle(rx, ax, 40.0 * BVHD_DEG_TO_RAD);
    quat_from_axis_angle(ry, ay, 50.0 * BVHD_DEG_TO_RAD);
    quat_mul(expected, rz, rx);
    quat_mul(expected, expected, ry);
    assert_same_rotation(q, expected, TIGHT);

    /* the root's position channels take no angles: the same three apply */
    keyframe_joint_rotation(&clip->joints[0], zxy, q);
    assert_same_rotation(q, expected, TIGHT);

    /* a joint without rotation channels gets the identity */
    double identity[4] = {0, 0, 0, 1};
    keyframe_joint_rotation(&clip->joints[2], zxy, q);
    assert_same_rotation(q, identity, 0.0);
    bvh_clip_free(clip);
}

/* ---- interpolation without a cycle ------------------------------------------------ */

static void test_key_times_give_the_keys_exactly(void **state)
{
    (void)state;
    bvh_clip *clip = two_joint_clip(1, 0.1);
    double times[3] = {0.0, 0.5, 1.25};
    double rotations[12];
    double e0[3] = {10.0, -20.0, 30.0}, e1[3] = {-45.0, 60.0, 5.0}, e2[3] = {170.0, 10.0, -80.0};
    keyframe_joint_rotation(&clip->joints[1], e0, rotations);
    keyframe_joint_rotation(&clip->joints[1], e1, rotations + 4);
    keyframe_joint_rotation(&clip->joints[1], e2, rotations + 8);
    double translations[9] = {0.1, 0.2, 0.3, -7.0, 8.5, 1e-3, 100.0, -0.0625, 3.0};
    keyframe_track tracks[3] = {
        {0, NULL, NULL, 3, times, translations},
        {3, times, rotations, 0, NULL, NULL},
        {0, NULL, NULL, 0, NULL, NULL},
    };
    keyframe_job job = {tracks, 3, 0.0, {0, 0, 0}};
    bvhd_error err = {0};
    assert_int_equal(keyframe_validate(clip, &job, &err), 0);
    pose p;
    for (int k = 0; k < 3; k++) {
        sample(clip, &job, times[k], &p);
        assert_memory_equal(p.rotations + 4, rotations + 4 * k, 4 * sizeof(double));
        assert_memory_equal(p.translations, translations + 3 * k, 3 * sizeof(double));
    }
    bvh_clip_free(clip);
}

static void test_between_keys_is_the_slerp(void **state)
{
    (void)state;
    bvh_clip *clip = two_joint_clip(1, 0.1);
    double times[2] = {1.0, 3.0};
    double rotations[8];
    x_rotation(rotations, 0.0);
    x_rotation(rotations + 4, 90.0);
    double translations[6] = {0.0, 10.0, -4.0, 8.0, 20.0, 4.0};
    keyframe_track tracks[3] = {
        {2, times, rotations, 2, times, translations},
        {0, NULL, NULL, 0, NULL, NULL},
        {0, NULL, NULL, 0, NULL, NULL},
    };
    keyframe_job job = {tracks, 3, 0.0, {0, 0, 0}};
    pose p;
    double expected[4];
    /* halfway: Rx(45), the translation average */
    sample(clip, &job, 2.0, &p);
    x_rotation(expected, 45.0);
    assert_same_rotation(p.rotations, expected, TIGHT);
    assert_vec3_near(p.translations, 4.0, 15.0, 0.0, TIGHT);
    /* a quarter of the way: Rx(22.5), a quarter of the translation */
    sample(clip, &job, 1.5, &p);
    x_rotation(expected, 22.5);
    assert_same_rotation(p.rotations, expected, TIGHT);
    assert_vec3_near(p.translations, 2.0, 12.5, -2.0, TIGHT);
    /* joints without keys stay at rest: identity and OFFSET */
    double identity[4] = {0, 0, 0, 1};
    assert_same_rotation(p.rotations + 4, identity, 0.0);
    assert_vec3_near(p.translations + 3, 0.0, -10.0, 0.0, 0.0);

    /* two general rotations: the midpoint is equally far from both, half
     * the angle between them, on the geodesic (the same as quat_slerp) */
    double e0[3] = {20.0, -35.0, 50.0}, e1[3] = {-60.0, 15.0, 120.0};
    keyframe_joint_rotation(&clip->joints[1], e0, rotations);
    keyframe_joint_rotation(&clip->joints[1], e1, rotations + 4);
    sample(clip, &job, 2.0, &p);
    double whole = angle_between_deg(rotations, rotations + 4);
    assert_near(angle_between_deg(rotations, p.rotations), whole / 2.0, 1e-9);
    assert_near(angle_between_deg(p.rotations, rotations + 4), whole / 2.0, 1e-9);
    double slerped[4];
    quat_slerp(slerped, rotations, rotations + 4, 0.5);
    assert_same_rotation(p.rotations, slerped, TIGHT);
    bvh_clip_free(clip);
}

static void test_constant_outside_the_keys(void **state)
{
    (void)state;
    bvh_clip *clip = two_joint_clip(1, 0.1);
    double times[2] = {1.0, 2.0};
    double rotations[8];
    x_rotation(rotations, 10.0);
    x_rotation(rotations + 4, 80.0);
    double translations[6] = {1.0, 1.0, 1.0, 5.0, 6.0, 7.0};
    keyframe_track tracks[3] = {
        {2, times, rotations, 2, times, translations},
        {1, times, rotations + 4, 0, NULL, NULL},
        {0, NULL, NULL, 0, NULL, NULL},
    };
    keyframe_job job = {tracks, 3, 0.0, {0, 0, 0}};
    pose p;
    double before[] = {-100.0, 0.0, 0.999};
    for (size_t i = 0; i < sizeof before / sizeof before[0]; i++) {
        sample(clip, &job, before[i], &p);
        assert_same_rotation(p.rotations, rotations, 0.0);
        assert_vec3_near(p.translations, 1.0, 1.0, 1.0, 0.0);
        assert_same_rotation(p.rotations + 4, rotations + 4, 0.0); /* a single key */
    }
    double after[] = {2.001, 3.0, 1e6};
    for (size_t i = 0; i < sizeof after / sizeof after[0]; i++) {
        sample(clip, &job, after[i], &p);
        assert_same_rotation(p.rotations, rotations + 4, 0.0);
        assert_vec3_near(p.translations, 5.0, 6.0, 7.0, 0.0);
    }
    bvh_clip_free(clip);
}

/* ---- cycles ------------------------------------------------------------------------ */

static void test_cycle_wraps_from_the_last_key_to_the_first(void **state)
{
    (void)state;
    bvh_clip *clip = two_joint_clip(1, 0.1);
    double times[2] = {0.2, 0.6};
    double rotations[8];
    x_rotation(rotations, 0.0);
    x_rotation(rotations + 4, 40.0);
    keyframe_track tracks[3] = {
        {0, NULL, NULL, 0, NULL, NULL},
        {2, times, rotations, 0, NULL, NULL},
        {0, NULL, NULL, 0, NULL, NULL},
    };
    keyframe_job job = {tracks, 3, 1.0, {0, 0, 0}};
    bvhd_error err = {0};
    assert_int_equal(keyframe_validate(clip, &job, &err), 0);
    pose p;
    double expected[4];
    /* 0.9 s: from the key at 0.6 (40) to the first key again at 1.2 (0), halfway */
    sample(clip, &job, 0.9, &p);
    x_rotation(expected, 20.0);
    assert_same_rotation(p.rotations + 4, expected, TIGHT);
    /* 0.1 s: from the last key at -0.4 to the first at 0.2, 5/6 of the way */
    sample(clip, &job, 0.1, &p);
    x_rotation(expected, 40.0 / 6.0);
    assert_same_rotation(p.rotations + 4, expected, TIGHT);
    /* between the keys as without a cycle */
    sample(clip, &job, 0.4, &p);
    x_rotation(expected, 20.0);
    assert_same_rotation(p.rotations + 4, expected, TIGHT);
    /* whole periods later, and earlier, the same rotations */
    double probes[] = {0.0, 0.1, 0.35, 0.6, 0.75, 0.95};
    for (size_t i = 0; i < sizeof probes / sizeof probes[0]; i++) {
        pose base, later, earlier;
        sample(clip, &job, probes[i], &base);
        sample(clip, &job, probes[i] + 3.0, &later);
        sample(clip, &job, probes[i] - 2.0, &earlier);
        assert_same_rotation(later.rotations + 4, base.rotations + 4, 1e-9);
        assert_same_rotation(earlier.rotations + 4, base.rotations + 4, 1e-9);
    }
    bvh_clip_free(clip);
}

static void test_cycle_repeats_with_the_root_advancing(void **state)
{
    (void)state;
    bvh_clip *clip = two_joint_clip(1, 0.1);
    /* keys at both ends of a 2 s cycle, the root bobbing in y */
    double times[3] = {0.0, 1.0, 2.0};
    double translations[9] = {0.0, 90.0, 0.0, 0.0, 94.0, 0.0, 0.0, 90.0, 0.0};
    double rotations[12];
    x_rotation(rotations, -30.0);
    x_rotation(rotations + 4, 30.0);
    x_rotation(rotations + 8, -30.0);
    keyframe_track tracks[3] = {
        {0, NULL, NULL, 3, times, translations},
        {3, times, rotations, 0, NULL, NULL},
        {0, NULL, NULL, 0, NULL, NULL},
    };
    keyframe_job job = {tracks, 3, 2.0, {1.0, 0.0, 120.0}};
    bvhd_error err = {0};
    assert_int_equal(keyframe_validate(clip, &job, &err), 0);
    pose p;
    /* the advance is spread over time: 1/4 period in, a quarter of it */
    sample(clip, &job, 0.5, &p);
    assert_vec3_near(p.translations, 0.25, 92.0, 30.0, TIGHT);
    double probes[] = {0.0, 0.3, 1.0, 1.7, 1.999};
    for (size_t i = 0; i < sizeof probes / sizeof probes[0]; i++) {
        pose base, next;
        sample(clip, &job, probes[i], &base);
        for (int cycles = 1; cycles <= 3; cycles++) {
            sample(clip, &job, probes[i] + 2.0 * cycles, &next);
            assert_vec3_near(next.translations, base.translations[0] + 1.0 * cycles,
                             base.translations[1], base.translations[2] + 120.0 * cycles, 1e-9);
            assert_same_rotation(next.rotations + 4, base.rotations + 4, 1e-9);
            /* only roots move on: the leg keeps its OFFSET */
            assert_vec3_near(next.translations + 3, 0.0, -10.0, 0.0, 0.0);
        }
    }
    /* the seam: just before a period ends and at its end agree */
    pose before, at;
    sample(clip, &job, 2.0 - 1e-9, &before);
    sample(clip, &job, 2.0, &at);
    assert_vec3_near(at.translations, 1.0, 90.0, 120.0, TIGHT);
    for (int a = 0; a < 3; a++)
        assert_near(before.translations[a], at.translations[a], 1e-6);
    assert_same_rotation(before.rotations + 4, at.rotations + 4, 1e-6);
    bvh_clip_free(clip);
}

/* ---- filling a clip ------------------------------------------------------------------ */

static void test_fill_writes_channel_values(void **state)
{
    (void)state;
    bvh_clip *clip = two_joint_clip(11, 0.1);
    double position_times[2] = {0.0, 1.0};
    double positions[6] = {0.0, 0.0, 0.0, 10.0, 20.0, 30.0};
    double rotation_times[1] = {0.5};
    double rotations[4];
    double angles[3] = {10.0, 20.0, 30.0}; /* Z, X, Y as the channels list them */
    keyframe_joint_rotation(&clip->joints[1], angles, rotations);
    keyframe_track tracks[3] = {
        {0, NULL, NULL, 2, position_times, positions},
        {1, rotation_times, rotations, 0, NULL, NULL},
        {0, NULL, NULL, 0, NULL, NULL},
    };
    keyframe_job job = {tracks, 3, 0.0, {0, 0, 0}};
    bvhd_error err = {0};
    assert_int_equal(keyframe_fill(clip, &job, &err), 0);
    assert_int_equal(clip->channel_count, 9);
    double frame_rotations[4 * 3], frame_translations[3 * 3];
    for (int f = 0; f < 11; f++) {
        const double *row = clip->motion + 9 * f;
        double t = f * 0.1;
        /* root: position channels interpolate, rotation channels stay 0 */
        assert_near(row[0], 10.0 * t, 1e-12);
        assert_near(row[1], 20.0 * t, 1e-12);
        assert_near(row[2], 30.0 * t, 1e-12);
        for (int c = 3; c < 6; c++)
            assert_near(row[c], 0.0, 1e-12);
        /* the leg's single key holds everywhere: Z 10, X 20, Y 30 */
        assert_near(row[6], 10.0, 1e-9);
        assert_near(row[7], 20.0, 1e-9);
        assert_near(row[8], 30.0, 1e-9);
        /* the derived data follow the rows */
        assert_int_equal(bvh_clip_frame_pose(clip, f, frame_rotations, frame_translations), 0);
        assert_same_rotation(frame_rotations + 4 * 1, rotations, 1e-12);
    }
    /* a bad job leaves the error and fills nothing */
    double unsorted[2] = {1.0, 0.5};
    tracks[0].translation_times_s = unsorted;
    assert_int_equal(keyframe_fill(clip, &job, &err), BVHD_E_ARGUMENT);
    assert_non_null(strstr(err.message, "Hips"));
    bvh_clip_free(clip);
}

static void test_round_motion(void **state)
{
    (void)state;
    bvh_clip *clip = two_joint_clip(1, 0.1);
    double values[9] = {1.23456789, -0.00001, 92.8, -2.5e-7, 1e300, -123.45649, 0.5, 1.0 / 3.0,
                        -0.0};
    memcpy(clip->motion, values, sizeof values);
    bvhd_error err = {0};
    assert_int_equal(keyframe_round_motion(clip, 4, &err), 0);
    double expected[9] = {1.2346, 0.0, 92.8, 0.0, 1e300, -123.4565, 0.5, 0.3333, 0.0};
    for (int i = 0; i < 9; i++) {
        assert_true(clip->motion[i] == expected[i]);
        assert_false(clip->motion[i] == 0.0 && signbit(clip->motion[i])); /* no "-0" */
    }
    /* derived data were recomputed: the root translation is the rounded row */
    double frame_rotations[4 * 3], frame_translations[3 * 3];
    assert_int_equal(bvh_clip_frame_pose(clip, 0, frame_rotations, frame_translations), 0);
    assert_vec3_near(frame_translations, 1.2346, 0.0, 92.8, 0.0);
    assert_int_equal(keyframe_round_motion(clip, 16, &err), BVHD_E_ARGUMENT);
    assert_int_equal(keyframe_round_motion(clip, -1, NULL), BVHD_E_ARGUMENT);
    bvh_clip_free(clip);
}

/* ---- validation -------------------------------------------------------------------------- */

static void test_validate_refuses_bad_jobs(void **state)
{
    (void)state;
    bvh_clip *clip = two_joint_clip(1, 0.1);
    double times[2] = {0.0, 0.5};
    double rotations[8] = {0, 0, 0, 1, 0, 0, 0, 1};
    double translations[6] = {0};
    keyframe_track tracks[3] = {
        {0, NULL, NULL, 2, times, translations},
        {2, times, rotations, 0, NULL, NULL},
        {0, NULL, NULL, 0, NULL, NULL},
    };
    keyframe_job job = {tracks, 3, 0.0, {0, 0, 0}};
    bvhd_error err = {0};
    assert_int_equal(keyframe_validate(clip, &job, &err), 0);
    assert_int_equal(err.code, 0);

    /* one track per joint */
    job.track_count = 2;
    assert_int_equal(keyframe_validate(clip, &job, &err), BVHD_E_ARGUMENT);
    assert_non_null(strstr(err.message, "3 joints"));
    job.track_count = 3;

    /* times must increase strictly; the message names the joint and key */
    double same[2] = {0.5, 0.5};
    tracks[1].rotation_times_s = same;
    memset(&err, 0, sizeof err);
    assert_int_equal(keyframe_validate(clip, &job, &err), BVHD_E_ARGUMENT);
    assert_non_null(strstr(err.message, "\"Leg\""));
    assert_non_null(strstr(err.message, "rotation key 1"));
    tracks[1].rotation_times_s = times;

    /* rotations are unit quaternions */
    rotations[7] = 2.0;
    memset(&err, 0, sizeof err);
    assert_int_equal(keyframe_validate(clip, &job, &err), BVHD_E_ARGUMENT);
    assert_non_null(strstr(err.message, "unit quaternion"));
    rotations[7] = 1.0;

    /* non-finite values and times */
    translations[4] = NAN;
    assert_int_equal(keyframe_validate(clip, &job, NULL), BVHD_E_ARGUMENT);
    translations[4] = 0.0;
    double infinite[2] = {0.0, INFINITY};
    tracks[0].translation_times_s = infinite;
    assert_int_equal(keyframe_validate(clip, &job, NULL), BVHD_E_ARGUMENT);
    tracks[0].translation_times_s = times;

    /* a count without its arrays */
    tracks[2].rotation_count = 1;
    assert_int_equal(keyframe_validate(clip, &job, NULL), BVHD_E_ARGUMENT);
    tracks[2].rotation_count = 0;

    /* an advance needs a period; keys must lie inside the period */
    job.cycle_advance[2] = 10.0;
    assert_int_equal(keyframe_validate(clip, &job, NULL), BVHD_E_ARGUMENT);
    job.cycle_period_s = 0.4;
    memset(&err, 0, sizeof err);
    assert_int_equal(keyframe_validate(clip, &job, &err), BVHD_E_ARGUMENT);
    assert_non_null(strstr(err.message, "outside the cycle"));
    job.cycle_period_s = 0.5;
    assert_int_equal(keyframe_validate(clip, &job, NULL), 0);
    job.cycle_period_s = -1.0;
    assert_int_equal(keyframe_validate(clip, &job, NULL), BVHD_E_ARGUMENT);

    /* the first error wins */
    bvhd_error first = {0};
    bvhd_error_set(&first, BVHD_E_SYNTAX, 3, 0, "earlier");
    assert_int_equal(keyframe_validate(clip, &job, &first), BVHD_E_ARGUMENT);
    assert_int_equal(first.code, BVHD_E_SYNTAX);
    assert_string_equal(first.message, "earlier");
    bvh_clip_free(clip);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_joint_rotation_composes_in_channel_order),
        cmocka_unit_test(test_key_times_give_the_keys_exactly),
        cmocka_unit_test(test_between_keys_is_the_slerp),
        cmocka_unit_test(test_constant_outside_the_keys),
        cmocka_unit_test(test_cycle_wraps_from_the_last_key_to_the_first),
        cmocka_unit_test(test_cycle_repeats_with_the_root_advancing),
        cmocka_unit_test(test_fill_writes_channel_values),
        cmocka_unit_test(test_round_motion),
        cmocka_unit_test(test_validate_refuses_bad_jobs),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}

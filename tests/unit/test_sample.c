/* test_sample.c - poses between frames (src/core/sample.{h,c}).
 *
 * Expected values: frame times must give exactly the frame (compared
 * through FK with fk_frame); halfway between two frames the rotation is the
 * normalised sum of the two quaternions on the short arc (the slerp
 * midpoint, computed here without slerp) and the translation the average.
 */
#include "support.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "core/fk.h"
#include "core/quat.h"
#include "core/sample.h"

/* Root R with positions and ZXY rotations, child C, an End Site.
 * Frame time 0.1 s, four frames, duration 0.4 s. */
static const char *const CLIP =
    "HIERARCHY\n"
    "ROOT R\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
    " JOINT C\n {\n  OFFSET 0 1 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n"
    "  End Site\n  {\n   OFFSET 0 1 0\n  }\n }\n}\n"
    "MOTION\nFrames: 4\nFrame Time: 0.1\n"
    "0 0 0  0 0 0     0 0 0\n"
    "1 0 0  80 0 0    0 40 0\n"
    "2 1 0  80 0 0    10 20 30\n"
    "3 1 2  -170 10 5 0 0 90\n";

typedef struct {
    int joints;
    double *rotations, *translations;   /* sampled local pose */
    double *positions, *orientations;   /* FK of it */
    double *frame_positions, *frame_orientations; /* fk_frame */
} buffers;

static buffers buffers_new(const bvh_clip *clip)
{
    buffers b;
    size_t n = (size_t)clip->joint_count;
    b.joints = clip->joint_count;
    b.rotations = calloc(n * 4, sizeof(double));
    b.translations = calloc(n * 3, sizeof(double));
    b.positions = calloc(n * 3, sizeof(double));
    b.orientations = calloc(n * 4, sizeof(double));
    b.frame_positions = calloc(n * 3, sizeof(double));
    b.frame_orientations = calloc(n * 4, sizeof(double));
    assert_true(b.rotations && b.translations && b.positions && b.orientations &&
                b.frame_positions && b.frame_orientations);
    return b;
}

static void buffers_free(buffers *b)
{
    free(b->rotations);
    free(b->translations);
    free(b->positions);
    free(b->orientations);
    free(b->frame_positions);
    free(b->frame_orientations);
}

/* Largest distance between the positions of `a` and those of frame `frame`. */
static double distance_to_frame(const bvh_clip *clip, buffers *b, int frame)
{
    assert_int_equal(fk_frame(clip, frame, b->frame_positions, b->frame_orientations), 0);
    double worst = 0.0;
    for (int j = 0; j < b->joints; j++) {
        double d = vec3_distance(b->positions + 3 * j, b->frame_positions + 3 * j);
        if (!(d <= worst))
            worst = isnan(d) ? INFINITY : d;
    }
    return worst;
}

static void sample_ok(const bvh_clip *clip, buffers *b, double t, bool loop, double *frame_position)
{
    int rc = sample_pose(clip, t, loop, b->rotations, b->translations, frame_position);
    if (rc != 0)
        fail_msg("sample_pose(t = %.17g, loop %d) returned %d", t, (int)loop, rc);
    fk_pose(clip, b->rotations, b->translations, b->positions, b->orientations);
}

/* Angle in radians of the rotation between unit quaternions a and b,
 * whatever their signs: 4·atan2(|a - b|, |a + b|) with b's sign chosen to
 * match a (well conditioned for nearly equal rotations, unlike acos). */
static double rotation_gap(const double a[4], const double b[4])
{
    double dot = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3];
    double sign = dot < 0.0 ? -1.0 : 1.0, diff = 0.0, sum = 0.0;
    for (int i = 0; i < 4; i++) {
        double d = a[i] - sign * b[i], s = a[i] + sign * b[i];
        diff += d * d;
        sum += s * s;
    }
    return 4.0 * atan2(sqrt(diff), sqrt(sum));
}

/* The slerp midpoint of a and b on the short arc, without slerp. */
static void midpoint(double out[4], const double a[4], const double b[4])
{
    double sign = a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] < 0.0 ? -1.0 : 1.0;
    double sum[4], n = 0.0;
    for (int i = 0; i < 4; i++) {
        sum[i] = a[i] + sign * b[i];
        n += sum[i] * sum[i];
    }
    n = sqrt(n);
    for (int i = 0; i < 4; i++)
        out[i] = sum[i] / n;
}

/* The sampled pose must be the midpoint of frames fa and fb: rotations
 * within 1e-12 rad, translations within `tolerance`. Returns 0, or prints
 * the first difference and returns 1 (so a corpus loop can clean up). */
static int midpoint_differs_from(const bvh_clip *clip, const buffers *b, int fa, int fb,
                                 double tolerance, const double *ra, const double *rb,
                                 const double *ta, const double *tb);

static int midpoint_differs(const bvh_clip *clip, const buffers *b, int fa, int fb,
                            double tolerance)
{
    size_t n = (size_t)clip->joint_count;
    double *locals = malloc(14 * n * sizeof *locals);
    assert_non_null(locals);
    double *ra = locals, *rb = locals + 4 * n, *ta = locals + 8 * n, *tb = locals + 11 * n;
    assert_int_equal(bvh_clip_frame_pose(clip, fa, ra, ta), 0);
    assert_int_equal(bvh_clip_frame_pose(clip, fb, rb, tb), 0);
    int differs = midpoint_differs_from(clip, b, fa, fb, tolerance, ra, rb, ta, tb);
    free(locals);
    return differs;
}

static int midpoint_differs_from(const bvh_clip *clip, const buffers *b, int fa, int fb,
                                 double tolerance, const double *ra, const double *rb,
                                 const double *ta, const double *tb)
{
    size_t n = (size_t)clip->joint_count;
    for (size_t j = 0; j < n; j++) {
        double expected[4];
        midpoint(expected, ra + 4 * j, rb + 4 * j);
        double gap = rotation_gap(b->rotations + 4 * j, expected);
        if (!(gap <= 1e-12)) {
            print_message("joint %zu between frames %d and %d: rotation %.3g rad from the "
                          "midpoint\n", j, fa, fb, gap);
            return 1;
        }
        for (int a = 0; a < 3; a++) {
            double mid = 0.5 * (ta[3 * j + a] + tb[3 * j + a]);
            if (!(fabs(b->translations[3 * j + a] - mid) <= tolerance)) {
                print_message("joint %zu between frames %d and %d: translation[%d] %.17g, "
                              "midpoint %.17g\n", j, fa, fb, a, b->translations[3 * j + a], mid);
                return 1;
            }
        }
    }
    return 0;
}

static void check_midpoint(const bvh_clip *clip, const buffers *b, int fa, int fb, double tolerance)
{
    if (midpoint_differs(clip, b, fa, fb, tolerance))
        fail_msg("the sample is not the midpoint of frames %d and %d", fa, fb);
}

/* ---- the synthetic clip ----------------------------------------------------------- */

static void test_frame_times_give_frames(void **state)
{
    (void)state;
    bvh_clip *clip = support_parse_text(CLIP);
    buffers b = buffers_new(clip);
    assert_near(sample_duration(clip), 0.4, 1e-15);
    for (int loop = 0; loop < 2; loop++)
        for (int k = 0; k < clip->frame_count; k++) {
            double position = -1.0;
            sample_ok(clip, &b, k * clip->frame_time_s, loop, &position);
            assert_near(position, k, 1e-9);
            assert_true(distance_to_frame(clip, &b, k) < 1e-12);
        }
    buffers_free(&b);
    bvh_clip_free(clip);
}

static void test_between_frames_by_hand(void **state)
{
    (void)state;
    bvh_clip *clip = support_parse_text(CLIP);
    buffers b = buffers_new(clip);
    double position;
    /* a quarter of the way from frame 0 to 1: root at x = 0.25 turned 20
     * about Z (0 -> 80), C turned 10 about X (0 -> 40) */
    sample_ok(clip, &b, 0.025, false, &position);
    assert_near(position, 0.25, 1e-12);
    assert_vec3_near(b.translations, 0.25, 0, 0, 1e-12);
    double expected[4];
    double z[3] = {0, 0, 1}, x[3] = {1, 0, 0};
    quat_from_axis_angle(expected, z, 20 * BVHD_DEG_TO_RAD);
    assert_true(rotation_gap(b.rotations, expected) < 1e-12);
    quat_from_axis_angle(expected, x, 10 * BVHD_DEG_TO_RAD);
    assert_true(rotation_gap(b.rotations + 4, expected) < 1e-12);
    /* C sits one unit up the root's turned Y axis: (0.25 - sin 20, cos 20, 0) */
    double r = 20 * BVHD_DEG_TO_RAD;
    assert_vec3_near(b.positions + 3, 0.25 - sin(r), cos(r), 0, 1e-12);

    /* halfway between every pair of neighbours: the midpoint */
    for (int k = 0; k + 1 < clip->frame_count; k++) {
        sample_ok(clip, &b, (k + 0.5) * clip->frame_time_s, false, &position);
        assert_near(position, k + 0.5, 1e-12);
        check_midpoint(clip, &b, k, k + 1, 1e-12);
    }
    /* root between frames 1 and 2, 0.25 of the way: x 1.25, y 0.25 */
    sample_ok(clip, &b, 0.125, false, NULL);
    assert_vec3_near(b.translations, 1.25, 0.25, 0, 1e-12);
    buffers_free(&b);
    bvh_clip_free(clip);
}

static void test_clamp_without_loop(void **state)
{
    (void)state;
    bvh_clip *clip = support_parse_text(CLIP);
    buffers b = buffers_new(clip);
    double position;
    const double before[] = {-0.001, -1.0, -1e300};
    for (size_t i = 0; i < sizeof before / sizeof before[0]; i++) {
        sample_ok(clip, &b, before[i], false, &position);
        assert_near(position, 0.0, 0.0);
        assert_true(distance_to_frame(clip, &b, 0) < 1e-12);
    }
    /* past the last frame (0.3 s) and past the duration (0.4 s): last frame */
    const double after[] = {0.30001, 0.35, 0.4, 0.45, 7.0, 1e300};
    for (size_t i = 0; i < sizeof after / sizeof after[0]; i++) {
        sample_ok(clip, &b, after[i], false, &position);
        assert_near(position, 3.0, 0.0);
        assert_true(distance_to_frame(clip, &b, 3) < 1e-12);
    }
    buffers_free(&b);
    bvh_clip_free(clip);
}

static void test_wrap_with_loop(void **state)
{
    (void)state;
    bvh_clip *clip = support_parse_text(CLIP);
    buffers b = buffers_new(clip);
    buffers c = buffers_new(clip);
    double duration = sample_duration(clip), position;
    /* t = duration + x and t = x - duration, x - 5 durations sample like x */
    const double xs[] = {0.0, 0.01, 0.05, 0.1, 0.17, 0.25, 0.3, 0.33, 0.39};
    for (size_t i = 0; i < sizeof xs / sizeof xs[0]; i++) {
        sample_ok(clip, &c, xs[i], true, NULL);
        const double shifted[] = {xs[i] + duration, xs[i] - duration, xs[i] + 3 * duration,
                                  xs[i] - 5 * duration};
        for (size_t s = 0; s < 4; s++) {
            sample_ok(clip, &b, shifted[s], true, &position);
            assert_true(position >= 0.0 && position < clip->frame_count);
            double worst = 0.0;
            for (int j = 0; j < b.joints; j++) {
                double d = vec3_distance(b.positions + 3 * j, c.positions + 3 * j);
                if (!(d <= worst))
                    worst = isnan(d) ? INFINITY : d;
            }
            if (!(worst < 1e-9))
                fail_msg("loop: t = %.17g samples %.3g away from t = %.17g", shifted[s], worst,
                         xs[i]);
        }
    }
    /* between the last frame (0.3 s) and the duration (0.4 s) the last frame
     * blends into the first: halfway is the midpoint of frames 3 and 0 */
    sample_ok(clip, &b, 0.35, true, &position);
    assert_near(position, 3.5, 1e-9);
    check_midpoint(clip, &b, 3, 0, 1e-9);
    assert_vec3_near(b.translations, 1.5, 0.5, 1.0, 1e-9);
    /* the duration itself is frame 0 again */
    sample_ok(clip, &b, duration, true, &position);
    assert_true(distance_to_frame(clip, &b, 0) < 1e-9);
    /* just before the duration: almost frame 0 */
    sample_ok(clip, &b, duration - 1e-9, true, &position);
    assert_true(distance_to_frame(clip, &b, 0) < 1e-6);
    /* negative time wraps backwards: -0.05 is 0.35 */
    sample_ok(clip, &b, -0.05, true, &position);
    assert_near(position, 3.5, 1e-9);
    check_midpoint(clip, &b, 3, 0, 1e-9);
    buffers_free(&b);
    buffers_free(&c);
    bvh_clip_free(clip);
}

/* A time a rounding error below zero wraps to the loop point: frame 0, not
 * frame_count (which is no frame of the clip). */
static void test_loop_point_is_frame_zero(void **state)
{
    (void)state;
    bvh_clip *clip = support_parse_text(CLIP);
    buffers b = buffers_new(clip);
    double position = -1.0;
    /* -1e-17 frames + 4 frames rounds to exactly 4 */
    sample_ok(clip, &b, -1e-18, true, &position);
    assert_true(position >= 0.0 && position < clip->frame_count);
    assert_near(position, 0.0, 0.0);
    assert_true(distance_to_frame(clip, &b, 0) < 1e-12);
    buffers_free(&b);
    bvh_clip_free(clip);
}

/* sample_locate without a clip: the wrap and the clamp by hand. */
static void test_locate(void **state)
{
    (void)state;
    const struct {
        double t;
        bool loop;
        double position, time;
    } cases[] = {
        {0.25, false, 2.5, 0.25},   {0.25, true, 2.5, 0.25},
        {-0.05, false, 0.0, 0.0},   {-0.05, true, 3.5, 0.35},
        {0.35, false, 3.0, 0.3},    {0.45, true, 0.5, 0.05},
        {0.4, true, 0.0, 0.0},      {-0.4, true, 0.0, 0.0},
        {1e300, false, 3.0, 0.3},   {-1e300, false, 0.0, 0.0},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        double position = -1.0, time = -1.0;
        assert_int_equal(sample_locate(0.1, 4, cases[i].t, cases[i].loop, &position, &time), 0);
        assert_near(position, cases[i].position, 1e-12);
        assert_near(time, cases[i].time, 1e-12);
        assert_near(time, position * 0.1, 0.0);
    }
    double position = 7.0;
    assert_int_equal(sample_locate(0.1, 4, NAN, true, &position, NULL), BVHD_E_ARGUMENT);
    assert_int_equal(sample_locate(0.0, 4, 1.0, false, &position, NULL), BVHD_E_ARGUMENT);
    assert_int_equal(sample_locate(-0.1, 4, 1.0, false, &position, NULL), BVHD_E_ARGUMENT);
    assert_int_equal(sample_locate(NAN, 4, 1.0, true, &position, NULL), BVHD_E_ARGUMENT);
    assert_int_equal(sample_locate(0.1, 0, 1.0, true, &position, NULL), BVHD_E_RANGE);
    /* t / frame_time overflows: no wrap of infinity (clamping it is fine) */
    assert_int_equal(sample_locate(1e-300, 4, 1e300, true, &position, NULL), BVHD_E_ARGUMENT);
    assert_near(position, 7.0, 0.0);
    assert_int_equal(sample_locate(1e-300, 4, 1e300, false, &position, NULL), 0);
    assert_near(position, 3.0, 0.0);
}

static void test_refusals(void **state)
{
    (void)state;
    bvh_clip *clip = support_parse_text(CLIP);
    buffers b = buffers_new(clip);
    const double bad[] = {NAN, INFINITY, -INFINITY};
    for (size_t i = 0; i < 3; i++)
        for (int loop = 0; loop < 2; loop++)
            assert_int_equal(sample_pose(clip, bad[i], loop, b.rotations, b.translations, NULL),
                             BVHD_E_ARGUMENT);
    buffers_free(&b);
    bvh_clip_free(clip);

    /* a clip without frames has nothing to sample */
    bvh_clip *empty = support_parse_text(
        "HIERARCHY\nROOT R\n{\n OFFSET 0 0 0\n CHANNELS 1 Zrotation\n}\nMOTION\nFrames: 0\n"
        "Frame Time: 0.5\n");
    assert_int_equal(empty->frame_count, 0);
    assert_near(sample_duration(empty), 0.0, 0.0);
    double r[4], t[3];
    assert_int_equal(sample_pose(empty, 0.0, false, r, t, NULL), BVHD_E_RANGE);
    assert_int_equal(sample_pose(empty, 1.0, true, r, t, NULL), BVHD_E_RANGE);
    bvh_clip_free(empty);
}

static void test_single_frame(void **state)
{
    (void)state;
    bvh_clip *clip = support_parse_text(
        "HIERARCHY\nROOT R\n{\n OFFSET 0 0 0\n CHANNELS 4 Xposition Yposition Zposition Zrotation\n"
        " End Site\n {\n  OFFSET 1 0 0\n }\n}\nMOTION\nFrames: 1\nFrame Time: 0.5\n5 6 7 90\n");
    buffers b = buffers_new(clip);
    const double ts[] = {0.0, 0.2, 0.5, 0.75, 3.0, -1.0};
    for (int loop = 0; loop < 2; loop++)
        for (size_t i = 0; i < sizeof ts / sizeof ts[0]; i++) {
            sample_ok(clip, &b, ts[i], loop, NULL);
            assert_vec3_near(b.positions, 5, 6, 7, 1e-12);
            assert_vec3_near(b.positions + 3, 5, 7, 7, 1e-12);
        }
    buffers_free(&b);
    bvh_clip_free(clip);
}

/* ---- the shared corpus ------------------------------------------------------------- */

/* Sampling at frame times gives the frames, and half-way between two frames
 * (also across the loop point) the blend of the two; 1 when it does not. */
static int check_clip_sampling(const bvh_clip *clip, const char *name, void *context)
{
    (void)context;
    buffers b = buffers_new(clip);
    double tolerance = 1e-9 * bvh_clip_height(clip);
    double worst = 0.0;
    for (int loop = 0; loop < 2; loop++)
        for (int k = 0; k < clip->frame_count; k++) {
            sample_ok(clip, &b, k * clip->frame_time_s, loop, NULL);
            double d = distance_to_frame(clip, &b, k);
            if (!(d <= worst))
                worst = d;
        }
    int bad = 0;
    if (!(worst <= tolerance)) {
        print_message("%s: sampling at frame times is %.3g from fk_frame (tolerance %.3g)\n",
                      name, worst, tolerance);
        bad = 1;
    }
    for (int k = 0; !bad && k + 1 < clip->frame_count; k++) {
        sample_ok(clip, &b, (k + 0.5) * clip->frame_time_s, false, NULL);
        bad = midpoint_differs(clip, &b, k, k + 1, tolerance);
    }
    if (!bad && clip->frame_count > 1) {
        sample_ok(clip, &b, (clip->frame_count - 0.5) * clip->frame_time_s, true, NULL);
        bad = midpoint_differs(clip, &b, clip->frame_count - 1, 0, tolerance);
    }
    if (bad)
        print_message("  ^ in %s\n", name);
    buffers_free(&b);
    return bad;
}

static void test_shared_corpus(void **state)
{
    (void)state;
    int failures = support_each_shared_clip(check_clip_sampling, NULL);
    if (failures < 0)
        skip();
    assert_int_equal(failures, 0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_frame_times_give_frames),
        cmocka_unit_test(test_between_frames_by_hand),
        cmocka_unit_test(test_clamp_without_loop),
        cmocka_unit_test(test_wrap_with_loop),
        cmocka_unit_test(test_loop_point_is_frame_zero),
        cmocka_unit_test(test_locate),
        cmocka_unit_test(test_refusals),
        cmocka_unit_test(test_single_frame),
        cmocka_unit_test(test_shared_corpus),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}

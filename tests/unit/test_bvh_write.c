/* test_bvh_write.c - the BVH writer and channel <-> pose conversion
 * (src/core/bvh_write.c, bvh_clip.c).
 *
 *   - parse -> bvh_write -> parse gives back the same skeleton and the same
 *     channel values bit for bit, for every shared file;
 *   - bvh_pose_to_channels(bvh_channels_to_pose(row)) reproduces the FK
 *     positions of every frame (the Euler angles may differ, the pose not);
 *   - clips built in code with bvh_clip_new write and read back;
 *   - bvh_pose_to_channels_from gives bvh_pose_to_channels' row bit for bit.
 */
#include "support.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/bvh.h"
#include "core/fk.h"
#include "core/quat.h"

/* ---- helpers ------------------------------------------------------------------------ */

static char *write_ok(const bvh_clip *clip, size_t *length_out)
{
    char *text = NULL;
    size_t length = 0;
    bvhd_error err = {0};
    int rc = bvh_write(clip, &text, &length, &err);
    if (rc != 0)
        fail_msg("bvh_write: rc %d: %s", rc, err.message);
    assert_non_null(text);
    assert_int_equal(strlen(text), length);
    if (length_out)
        *length_out = length;
    return text;
}

static bvh_clip *reparse(const char *text, size_t length)
{
    bvh_clip *clip = NULL;
    bvhd_error err = {0};
    int rc = bvh_parse(text, length, NULL, &clip, &err);
    if (rc != 0)
        fail_msg("written text does not load: line %d: %s", err.line, err.message);
    return clip;
}

/* Count of differences between two clips' skeletons and MOTION, printing
 * the first; 0 when they are the same bit for bit. */
static int clip_differences(const bvh_clip *a, const bvh_clip *b, const char *what)
{
    if (a->joint_count != b->joint_count || a->channel_count != b->channel_count ||
        a->frame_count != b->frame_count ||
        memcmp(&a->frame_time_s, &b->frame_time_s, sizeof(double)) != 0) {
        print_message("  %s: %d joints %d channels %d frames %.17g s became %d %d %d %.17g\n",
                      what, a->joint_count, a->channel_count, a->frame_count, a->frame_time_s,
                      b->joint_count, b->channel_count, b->frame_count, b->frame_time_s);
        return 1;
    }
    for (int j = 0; j < a->joint_count; j++) {
        const bvh_joint *x = &a->joints[j], *y = &b->joints[j];
        if (strcmp(x->name, y->name) != 0 || x->parent != y->parent ||
            x->end_site != y->end_site || x->channel_count != y->channel_count ||
            x->channel_base != y->channel_base ||
            memcmp(x->channels, y->channels, (size_t)x->channel_count) != 0 ||
            memcmp(x->offset, y->offset, sizeof x->offset) != 0) {
            print_message("  %s: joint %d (%s) changed (now %s, parent %d -> %d, offset "
                          "%.17g %.17g %.17g -> %.17g %.17g %.17g)\n",
                          what, j, x->name, y->name, x->parent, y->parent, x->offset[0],
                          x->offset[1], x->offset[2], y->offset[0], y->offset[1], y->offset[2]);
            return 1;
        }
    }
    size_t values = (size_t)a->frame_count * (size_t)a->channel_count;
    for (size_t i = 0; i < values; i++)
        if (memcmp(&a->motion[i], &b->motion[i], sizeof(double)) != 0) {
            print_message("  %s: MOTION value %zu (frame %zu) %.17g became %.17g\n", what, i,
                          i / (size_t)a->channel_count, a->motion[i], b->motion[i]);
            return 1;
        }
    return 0;
}

/* parse -> write -> parse, and write again: the second text must equal
 * the first (the writer is a fixed point of its own output). */
static int round_trip_differences(const bvh_clip *clip, const char *what)
{
    size_t length;
    char *text = write_ok(clip, &length);
    bvh_clip *again = reparse(text, length);
    int differences = clip_differences(clip, again, what);
    size_t length2;
    char *text2 = write_ok(again, &length2);
    if (length2 != length || memcmp(text, text2, length) != 0) {
        print_message("  %s: writing the re-read clip gives different text\n", what);
        differences++;
    }
    free(text);
    free(text2);
    bvh_clip_free(again);
    return differences;
}

/* Worst FK position distance, over all frames, between each row and the
 * row bvh_pose_to_channels makes of bvh_channels_to_pose(row). */
static double pose_round_trip_error(const bvh_clip *clip, int *worst_frame, int *worst_joint)
{
    size_t joints = (size_t)clip->joint_count, channels = (size_t)clip->channel_count;
    double *rotations = malloc(joints * 4 * sizeof(double));
    double *translations = malloc(joints * 3 * sizeof(double));
    double *rotations2 = malloc(joints * 4 * sizeof(double));
    double *translations2 = malloc(joints * 3 * sizeof(double));
    double *row2 = malloc((channels ? channels : 1) * sizeof(double));
    double *p1 = malloc(joints * 3 * sizeof(double)), *q1 = malloc(joints * 4 * sizeof(double));
    double *p2 = malloc(joints * 3 * sizeof(double)), *q2 = malloc(joints * 4 * sizeof(double));
    assert_true(rotations && translations && rotations2 && translations2 && row2 && p1 && q1 &&
                p2 && q2);
    double worst = 0.0;
    *worst_frame = *worst_joint = -1;
    for (int f = 0; f < clip->frame_count; f++) {
        const double *row = clip->motion + (size_t)f * channels;
        bvh_channels_to_pose(clip, row, rotations, translations);
        fk_pose(clip, rotations, translations, p1, q1);
        for (size_t i = 0; i < channels; i++)
            row2[i] = NAN; /* every value must be written */
        bvh_pose_to_channels(clip, rotations, translations, row2);
        for (size_t i = 0; i < channels; i++)
            if (!isfinite(row2[i]))
                fail_msg("frame %d: bvh_pose_to_channels left value %zu at %g", f, i, row2[i]);
        bvh_channels_to_pose(clip, row2, rotations2, translations2);
        fk_pose(clip, rotations2, translations2, p2, q2);
        for (size_t j = 0; j < joints; j++) {
            double d = vec3_distance(p1 + 3 * j, p2 + 3 * j);
            if (!(d <= worst)) {
                worst = isnan(d) ? INFINITY : d;
                *worst_frame = f;
                *worst_joint = (int)j;
            }
        }
    }
    free(rotations);
    free(translations);
    free(rotations2);
    free(translations2);
    free(row2);
    free(p1);
    free(q1);
    free(p2);
    free(q2);
    return worst;
}

/* ---- the shared corpus --------------------------------------------------------------- */

static int check_round_trip(const bvh_clip *clip, const char *name, void *context)
{
    (void)context;
    return round_trip_differences(clip, name);
}

static void test_round_trip_shared_corpus(void **state)
{
    (void)state;
    int failures = support_each_shared_clip(check_round_trip, NULL);
    if (failures < 0)
        skip();
    assert_int_equal(failures, 0);
}

static int check_pose_round_trip(const bvh_clip *clip, const char *name, void *context)
{
    (void)context;
    double height = bvh_clip_height(clip);
    int frame, joint;
    double worst = pose_round_trip_error(clip, &frame, &joint);
    int bad = !(worst <= 1e-9 * height);
    print_message("  %-45s worst FK error %.3g (%.3g x height) frame %d joint %d%s\n", name,
                  worst, worst / height, frame, joint, bad ? "  <- over 1e-9 x height" : "");
    return bad;
}

static void test_pose_round_trip_shared_corpus(void **state)
{
    (void)state;
    int failures = support_each_shared_clip(check_pose_round_trip, NULL);
    if (failures < 0)
        skip();
    assert_int_equal(failures, 0);
}

/* ---- hand-written clips --------------------------------------------------------------- */

static void test_round_trip_quirky_text(void **state)
{
    (void)state;
    /* JOINT as the top node, names with spaces and punctuation, leaves
     * without End Sites, End Site naming clash, several roots, rotations
     * before positions, -0, long and tiny numbers */
    const char *text =
        "HIERARCHY\r\n"
        "JOINT mixamorig:Hips\r\n{\r\n OFFSET 0.1 -2.5e-7 1e+21\r\n"
        " CHANNELS 6 Zrotation Xrotation Yrotation Xposition Yposition Zposition\r\n"
        " JOINT Left Arm (L)\r\n {\r\n  OFFSET 1 2 3\r\n  CHANNELS 2 Yrotation Xrotation\r\n"
        "  End Site\r\n  {\r\n   OFFSET 0 1 0\r\n  }\r\n }\r\n"
        " JOINT Left Arm (L)_end\r\n {\r\n  OFFSET 0 0 0\r\n  CHANNELS 0\r\n }\r\n}\r\n"
        "ROOT Prop\r\n{\r\n OFFSET 5 5 5\r\n CHANNELS 3 Xposition Yposition Zposition\r\n}\r\n"
        "MOTION\r\nFrames: 2\r\nFrame Time: 0.016666666666666666\r\n"
        "-0.000000 0.1 0.2 0.30000000000000004 1e-300 -1e300 7 8 1 2 3\r\n"
        "359.99999999999994 -180 90 1.7976931348623157e308 4.9406564584124654e-324 2 3 4 5 6 7\r\n";
    bvh_clip *clip = support_parse_text(text);
    assert_int_equal(round_trip_differences(clip, "quirky text"), 0);
    /* the written text: LF only, starts with HIERARCHY, the top node as ROOT */
    size_t length;
    char *written = write_ok(clip, &length);
    assert_null(strchr(written, '\r'));
    assert_true(strncmp(written, "HIERARCHY\n", 10) == 0);
    assert_non_null(strstr(written, "ROOT mixamorig:Hips\n"));
    assert_non_null(strstr(written, "JOINT Left Arm (L)\n"));
    assert_non_null(strstr(written, "\nFrames: 2\n"));
    assert_non_null(strstr(written, "\nFrame Time: 0.016666666666666666\n"));
    assert_true(written[length - 1] == '\n');
    free(written);
    bvh_clip_free(clip);
}

static void test_round_trip_clip_built_in_code(void **state)
{
    (void)state;
    bvh_joint joints[4];
    memset(joints, 0, sizeof joints);
    joints[0] = (bvh_joint){.name = "root", .parent = -1, .offset = {0, 0, 0}, .channel_count = 6,
                            .channels = {BVH_XPOSITION, BVH_YPOSITION, BVH_ZPOSITION,
                                         BVH_YROTATION, BVH_ZROTATION, BVH_XROTATION}};
    joints[1] = (bvh_joint){.name = "a", .parent = 0, .offset = {0, 1, 0}, .channel_count = 3,
                            .channels = {BVH_XROTATION, BVH_ZROTATION, BVH_YROTATION}};
    joints[2] = (bvh_joint){.name = "a_end", .parent = 1, .offset = {0, 1, 0}, .end_site = true};
    joints[3] = (bvh_joint){.name = "b", .parent = 0, .offset = {1, 0, 0}, .channel_count = 0};
    bvh_clip *clip = NULL;
    bvhd_error err = {0};
    assert_int_equal(bvh_clip_new(joints, 4, 5, 1.0 / 30.0, &clip, &err), 0);
    assert_int_equal(clip->channel_count, 9);
    assert_int_equal(clip->joints[1].channel_base, 6);
    /* the names were copied */
    assert_true(clip->joints[0].name != joints[0].name);
    uint64_t rng = 42;
    for (int i = 0; i < 5 * 9; i++)
        clip->motion[i] = support_random_range(&rng, -400.0, 400.0);
    assert_int_equal(bvh_clip_derive(clip, &err), 0);
    assert_int_equal(round_trip_differences(clip, "clip built in code"), 0);
    bvh_clip_free(clip);

    /* no frames at all */
    assert_int_equal(bvh_clip_new(joints, 4, 0, 0.5, &clip, &err), 0);
    assert_int_equal(bvh_clip_derive(clip, &err), 0);
    assert_int_equal(round_trip_differences(clip, "clip without frames"), 0);
    bvh_clip_free(clip);

    /* refusals: joints out of depth-first order, no joints, bad frame time */
    bvh_joint bad[3];
    memcpy(bad, joints, sizeof bad);
    bad[1].parent = 2;
    clip = (bvh_clip *)&clip;
    assert_int_equal(bvh_clip_new(bad, 3, 1, 0.1, &clip, NULL), BVHD_E_ARGUMENT);
    assert_null(clip);
    memcpy(bad, joints, sizeof bad);
    bad[2].parent = 0; /* a_end after a, but a child of root: fine */
    assert_int_equal(bvh_clip_new(bad, 3, 1, 0.1, &clip, NULL), 0);
    bvh_clip_free(clip);
    assert_int_equal(bvh_clip_new(joints, 0, 1, 0.1, &clip, NULL), BVHD_E_ARGUMENT);
    assert_int_equal(bvh_clip_new(joints, 4, 1, 0.0, &clip, NULL), BVHD_E_ARGUMENT);
    assert_int_equal(bvh_clip_new(joints, 4, -1, 0.1, &clip, NULL), BVHD_E_ARGUMENT);
}

/* Joints with one or two rotation channels: the pose a row gives must be
 * given back by bvh_pose_to_channels, whatever the angles, a middle angle
 * past 90 degrees included. */
static void test_pose_round_trip_partial_rotation_channels(void **state)
{
    (void)state;
    const char *text =
        "HIERARCHY\n"
        "ROOT R\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n"
        " JOINT Two\n {\n  OFFSET 0 1 0\n  CHANNELS 2 Xrotation Yrotation\n"
        "  JOINT TwoB\n  {\n   OFFSET 0 1 0\n   CHANNELS 2 Zrotation Xrotation\n"
        "   JOINT One\n   {\n    OFFSET 0 1 0\n    CHANNELS 1 Yrotation\n"
        "    JOINT PosOnly\n    {\n     OFFSET 0 1 0\n     CHANNELS 1 Zposition\n"
        "     End Site\n     {\n      OFFSET 1 1 1\n     }\n    }\n   }\n  }\n }\n}\n"
        "MOTION\nFrames: 5\nFrame Time: 0.1\n"
        "0 0 0   10 20    30 40    50     2\n"
        "0 0 0   30 120   10 100   200    2\n"
        "1 2 3   -170 -95 170 -135 -179   -3\n"
        "0 0 0   0 90     0 -90    90     0\n"
        "0 0 0   45 179   -60 91   359    1\n";
    bvh_clip *clip = support_parse_text(text);
    int frame, joint;
    double worst = pose_round_trip_error(clip, &frame, &joint);
    if (!(worst <= 1e-9))
        print_message("  worst FK error %.3g at frame %d joint %d (%s)\n", worst, frame, joint,
                      clip->joints[joint].name);
    bvh_clip_free(clip);
    assert_true(worst <= 1e-9);
}

/* Arbitrary rotations (not made from channels) on joints with all three
 * rotation channels in every order, and translations on joints with
 * position channels: channels reproduce them. */
static void test_pose_to_channels_arbitrary_pose(void **state)
{
    (void)state;
    const char *text =
        "HIERARCHY\n"
        "ROOT R\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Xrotation Yrotation Zrotation\n"
        " JOINT A\n {\n  OFFSET 0 1 0\n  CHANNELS 3 Xrotation Zrotation Yrotation\n"
        "  JOINT B\n  {\n   OFFSET 0 1 0\n   CHANNELS 3 Yrotation Xrotation Zrotation\n"
        "   JOINT C\n   {\n    OFFSET 0 1 0\n    CHANNELS 6 Yposition Zposition Xposition Yrotation Zrotation Xrotation\n"
        "    JOINT D\n    {\n     OFFSET 0 1 0\n     CHANNELS 3 Zrotation Xrotation Yrotation\n"
        "     JOINT E\n     {\n      OFFSET 0 1 0\n      CHANNELS 3 Zrotation Yrotation Xrotation\n"
        "      End Site\n      {\n       OFFSET 1 0 0\n      }\n     }\n    }\n   }\n  }\n }\n}\n"
        "MOTION\nFrames: 1\nFrame Time: 0.1\n"
        "0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0\n";
    bvh_clip *clip = support_parse_text(text);
    int joints = clip->joint_count;
    assert_int_equal(joints, 7);
    double rotations[7 * 4], translations[7 * 3], rotations2[7 * 4], translations2[7 * 3];
    double row[24], p1[7 * 3], q1[7 * 4], p2[7 * 3], q2[7 * 4];
    uint64_t rng = 0xBADC0DE;
    double worst = 0.0;
    for (int trial = 0; trial < 500; trial++) {
        for (int j = 0; j < joints; j++) {
            double q[4];
            for (int k = 0; k < 4; k++)
                q[k] = support_random_range(&rng, -1.0, 1.0);
            if (trial % 5 == 0 && j % 2 == 1) { /* a gimbal-lock pose: a quarter turn about Y */
                double y[3] = {0, 1, 0};
                quat_from_axis_angle(q, y, (trial % 2 ? 1 : -1) * BVHD_PI / 2);
            }
            quat_normalize(rotations + 4 * j, q);
            if (clip->joints[j].end_site)
                quat_identity(rotations + 4 * j);
            vec3_copy(translations + 3 * j, clip->joints[j].offset);
        }
        vec3_set(translations + 0, 1.5, -2, 3);  /* R's position channels */
        vec3_set(translations + 9, 0.25, 7, -1); /* C's */
        fk_pose(clip, rotations, translations, p1, q1);
        bvh_pose_to_channels(clip, rotations, translations, row);
        bvh_channels_to_pose(clip, row, rotations2, translations2);
        fk_pose(clip, rotations2, translations2, p2, q2);
        for (int j = 0; j < joints; j++) {
            double d = vec3_distance(p1 + 3 * j, p2 + 3 * j);
            if (!(d <= worst))
                worst = isnan(d) ? INFINITY : d;
        }
    }
    print_message("  arbitrary poses: worst FK error %.3g\n", worst);
    bvh_clip_free(clip);
    assert_true(worst <= 1e-9);
}

/* bvh_pose_to_channels_from: a pose that differs from a base pose in some
 * joints (rotations, a position channel, a -0.0 against a 0.0) gives the row
 * bvh_pose_to_channels gives, bit for bit; the unchanged joints' values are
 * the base row's (a marked base row shows they are copied, not converted). */
static void test_pose_to_channels_from_base(void **state)
{
    (void)state;
    const char *text =
        "HIERARCHY\n"
        "ROOT R\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
        " JOINT A\n {\n  OFFSET 0 1 0\n  CHANNELS 3 Xrotation Zrotation Yrotation\n"
        "  JOINT B\n  {\n   OFFSET 0 1 0\n   CHANNELS 2 Zrotation Xrotation\n"
        "   JOINT C\n   {\n    OFFSET 0 1 0\n    CHANNELS 4 Yposition Yrotation Zrotation Xrotation\n"
        "    End Site\n    {\n     OFFSET 1 0 0\n    }\n   }\n  }\n }\n}\n"
        "MOTION\nFrames: 2\nFrame Time: 0.1\n"
        "1 2 3 10 20 30 40 50 60 70 80 4 -30 100 -170\n"
        "0 0 0 0 0 0 0 0 0 0 0 0 0 0 0\n";
    bvh_clip *clip = support_parse_text(text);
    int joints = clip->joint_count, channels = clip->channel_count;
    assert_int_equal(joints, 5);
    assert_int_equal(channels, 15);
    double base_r[5 * 4], base_t[5 * 3], base_row[15], marked[15];
    bvh_clip_frame_pose(clip, 0, base_r, base_t);
    bvh_pose_to_channels(clip, base_r, base_t, base_row);
    for (int c = 0; c < channels; c++)
        marked[c] = base_row[c] + 1000.0;
    uint64_t rng = 0x5EED;
    for (int trial = 0; trial < 64; trial++) {
        double r[5 * 4], t[5 * 3], want[15], got[15];
        memcpy(r, base_r, sizeof r);
        memcpy(t, base_t, sizeof t);
        for (int j = 0; j < joints; j++) {
            if (!(trial & (1 << (j % 4))))
                continue;
            double q[4];
            for (int k = 0; k < 4; k++)
                q[k] = support_random_range(&rng, -1.0, 1.0);
            quat_normalize(r + 4 * j, q);
        }
        if (trial % 3 == 0)
            t[3 * 3 + 1] = support_random_range(&rng, -5.0, 5.0); /* C's Yposition */
        if (trial % 5 == 0)
            t[0] = -0.0; /* R's Xposition: -0.0 where the base has 1 */
        bvh_pose_to_channels(clip, r, t, want);
        bvh_pose_to_channels_from(clip, r, t, base_r, base_t, base_row, got);
        assert_memory_equal(got, want, sizeof want);
        /* the joints equal to the base's take the base row's values */
        bvh_pose_to_channels_from(clip, r, t, base_r, base_t, marked, got);
        for (int j = 0; j < joints; j++) {
            const bvh_joint *joint = &clip->joints[j];
            bool same = memcmp(r + 4 * j, base_r + 4 * j, 4 * sizeof(double)) == 0 &&
                        memcmp(t + 3 * j, base_t + 3 * j, 3 * sizeof(double)) == 0;
            for (int c = 0; c < joint->channel_count; c++)
                assert_memory_equal(&got[joint->channel_base + c],
                                    same ? &marked[joint->channel_base + c]
                                         : &want[joint->channel_base + c],
                                    sizeof(double));
        }
    }
    bvh_clip_free(clip);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_round_trip_shared_corpus),
        cmocka_unit_test(test_pose_round_trip_shared_corpus),
        cmocka_unit_test(test_round_trip_quirky_text),
        cmocka_unit_test(test_round_trip_clip_built_in_code),
        cmocka_unit_test(test_pose_round_trip_partial_rotation_channels),
        cmocka_unit_test(test_pose_to_channels_arbitrary_pose),
        cmocka_unit_test(test_pose_to_channels_from_base),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}

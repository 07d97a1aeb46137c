/* test_fk.c - forward kinematics (src/core/fk.{h,c}).
 *
 * Small skeletons with positions worked out by hand, then every frame of
 * every shared clip against an independent implementation written here:
 * 3×3 rotation matrices built from each channel's angle in listed order,
 * composed as matrices (no quaternions), local translation = position
 * channels where present else OFFSET, global = parent_R · local.
 */
#include "support.h"

#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/bvh.h"
#include "core/fk.h"

static const double TIGHT = 1e-12;

/* ---- helpers ------------------------------------------------------------------ */

typedef struct {
    bvh_clip *clip;
    double *positions;
    double *orientations;
} posed;

static posed pose_frame(const char *text, int frame)
{
    posed p;
    p.clip = support_parse_text(text);
    p.positions = calloc((size_t)p.clip->joint_count * 3, sizeof(double));
    p.orientations = calloc((size_t)p.clip->joint_count * 4, sizeof(double));
    assert_non_null(p.positions);
    assert_non_null(p.orientations);
    assert_int_equal(fk_frame(p.clip, frame, p.positions, p.orientations), 0);
    return p;
}

static void posed_free(posed *p)
{
    bvh_clip_free(p->clip);
    free(p->positions);
    free(p->orientations);
}

static const double *joint_position(const posed *p, const char *name)
{
    int j = bvh_find_joint(p->clip, name);
    if (j < 0)
        fail_msg("no joint named %s", name);
    return p->positions + 3 * j;
}

/* ---- the course chain ----------------------------------------------------------- */

/* Joints J1 (0,0), J2 (1,0) and J3 (2,0) in the XY plane; each of J1 and
 * J2 turns about Z. Frame 0: rest. Frame 1: J1 45, J2 45. Frame 2: J1 45
 * only. Frame 3: J2 90 only. */
static const char *const CHAIN =
    "HIERARCHY\n"
    "ROOT J1\n"
    "{\n"
    "  OFFSET 0 0 0\n"
    "  CHANNELS 1 Zrotation\n"
    "  JOINT J2\n"
    "  {\n"
    "    OFFSET 1 0 0\n"
    "    CHANNELS 1 Zrotation\n"
    "    JOINT J3\n"
    "    {\n"
    "      OFFSET 1 0 0\n"
    "      CHANNELS 1 Zrotation\n"
    "      End Site\n"
    "      {\n"
    "        OFFSET 0.5 0 0\n"
    "      }\n"
    "    }\n"
    "  }\n"
    "}\n"
    "MOTION\n"
    "Frames: 4\n"
    "Frame Time: 0.1\n"
    "0 0 0\n"
    "45 45 30\n"
    "45 0 0\n"
    "0 90 0\n";

static void test_course_chain(void **state)
{
    (void)state;
    double s45 = sin(45.0 * 3.14159265358979323846 / 180.0);

    posed rest = pose_frame(CHAIN, 0);
    assert_vec3_near(joint_position(&rest, "J1"), 0, 0, 0, TIGHT);
    assert_vec3_near(joint_position(&rest, "J2"), 1, 0, 0, TIGHT);
    assert_vec3_near(joint_position(&rest, "J3"), 2, 0, 0, TIGHT);
    assert_vec3_near(joint_position(&rest, "J3_end"), 2.5, 0, 0, TIGHT);
    /* the chain is flat in Y: its height is its largest extent, 2.5 along X */
    assert_near(bvh_clip_height(rest.clip), 2.5, TIGHT);
    posed_free(&rest);

    /* J1 turns by 45: J2 swings to (cos 45, sin 45). J2 adds 45: the J2->J3
     * bone points along 90 degrees, so J3 = J2 + (0, 1) = (sin 45, 1 + sin 45).
     * J3's own 30 turns only what hangs below it: the end site points along
     * 120 degrees, J3 + 0.5 (cos 120, sin 120). */
    posed both = pose_frame(CHAIN, 1);
    assert_vec3_near(joint_position(&both, "J1"), 0, 0, 0, TIGHT);
    assert_vec3_near(joint_position(&both, "J2"), s45, s45, 0, TIGHT);
    assert_vec3_near(joint_position(&both, "J3"), s45, 1 + s45, 0, TIGHT);
    assert_vec3_near(joint_position(&both, "J3_end"), s45 - 0.25, 1 + s45 + 0.5 * sqrt(0.75), 0,
                     TIGHT);
    /* J2's global orientation is 45 + 45 about Z: (0, 0, sin 45, cos 45) */
    const double *q = both.orientations + 4 * bvh_find_joint(both.clip, "J2");
    assert_near(q[0], 0.0, TIGHT);
    assert_near(q[1], 0.0, TIGHT);
    assert_near(fabs(q[2]), s45, TIGHT);
    assert_near(fabs(q[3]), s45, TIGHT);
    posed_free(&both);

    /* J1 alone: the straight chain turns as one, J3 at 2 (cos 45, sin 45) */
    posed first = pose_frame(CHAIN, 2);
    assert_vec3_near(joint_position(&first, "J2"), s45, s45, 0, TIGHT);
    assert_vec3_near(joint_position(&first, "J3"), 2 * s45, 2 * s45, 0, TIGHT);
    posed_free(&first);

    /* J2 alone by 90: J2 stays, J3 goes to (1, 1) */
    posed second = pose_frame(CHAIN, 3);
    assert_vec3_near(joint_position(&second, "J2"), 1, 0, 0, TIGHT);
    assert_vec3_near(joint_position(&second, "J3"), 1, 1, 0, TIGHT);
    assert_vec3_near(joint_position(&second, "J3_end"), 1, 1.5, 0, TIGHT);
    posed_free(&second);
}

/* ---- rest pose and translations ------------------------------------------------- */

static void test_rest_pose_from_offsets(void **state)
{
    (void)state;
    const char *text =
        "HIERARCHY\n"
        "ROOT Hips\n{\n OFFSET 1 2 3\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
        " JOINT Spine\n {\n  OFFSET 0 10 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n"
        "  JOINT Arm\n  {\n   OFFSET 5 0 -1\n   CHANNELS 3 Zrotation Xrotation Yrotation\n"
        "   End Site\n   {\n    OFFSET 0 0 2\n   }\n  }\n }\n"
        " JOINT Leg\n {\n  OFFSET 0 -8 0\n  CHANNELS 0\n }\n}\n"
        "MOTION\nFrames: 1\nFrame Time: 0.04\n"
        "7 7 7 30 40 50 10 20 30 40 50 60\n";
    bvh_clip *clip = support_parse_text(text);
    double positions[5 * 3], orientations[5 * 4];
    fk_rest(clip, positions, orientations);
    assert_vec3_near(positions + 0, 1, 2, 3, TIGHT);
    assert_vec3_near(positions + 3, 1, 12, 3, TIGHT);
    assert_vec3_near(positions + 6, 6, 12, 2, TIGHT);
    assert_vec3_near(positions + 9, 6, 12, 4, TIGHT);
    assert_vec3_near(positions + 12, 1, -6, 3, TIGHT);
    for (int j = 0; j < 5; j++) {
        assert_near(orientations[4 * j + 3], 1.0, 0.0);
        assert_near(fabs(orientations[4 * j]) + fabs(orientations[4 * j + 1]) +
                        fabs(orientations[4 * j + 2]), 0.0, 0.0);
    }
    /* the rest pose spans Y from -6 to 12 */
    assert_near(bvh_clip_height(clip), 18.0, TIGHT);
    bvh_clip_free(clip);
}

static void test_position_channels_replace_offset(void **state)
{
    (void)state;
    /* Root OFFSET (10, 20, 30) with position channels (1, 2, 3): the root is
     * at (1, 2, 3), not (11, 22, 33). Child A has OFFSET (5, 0, 0) and
     * position channels (0, 7, 0): it sits at root + (0, 7, 0). Child B has
     * only Yposition 4 and OFFSET (5, 0, 9): the channel replaces Y alone,
     * B at root + (5, 4, 9). */
    const char *text =
        "HIERARCHY\n"
        "ROOT R\n{\n OFFSET 10 20 30\n CHANNELS 3 Xposition Yposition Zposition\n"
        " JOINT A\n {\n  OFFSET 5 0 0\n  CHANNELS 3 Xposition Yposition Zposition\n"
        "  End Site\n  {\n   OFFSET 0 1 0\n  }\n }\n"
        " JOINT B\n {\n  OFFSET 5 0 9\n  CHANNELS 1 Yposition\n"
        "  End Site\n  {\n   OFFSET 0 1 0\n  }\n }\n}\n"
        "MOTION\nFrames: 1\nFrame Time: 0.04\n"
        "1 2 3 0 7 0 4\n";
    posed p = pose_frame(text, 0);
    assert_vec3_near(joint_position(&p, "R"), 1, 2, 3, TIGHT);
    assert_vec3_near(joint_position(&p, "A"), 1, 9, 3, TIGHT);
    assert_vec3_near(joint_position(&p, "A_end"), 1, 10, 3, TIGHT);
    assert_vec3_near(joint_position(&p, "B"), 6, 6, 12, TIGHT);
    posed_free(&p);
}

static void test_translation_in_parent_frame_and_rotation_first(void **state)
{
    (void)state;
    /* Root lists rotations before positions: Zrotation 90, then position
     * (1, 2, 3). The child's position channels (1, 0, 0) are in the
     * parent's frame, turned by Rz(90) to (0, 1, 0); the child's own
     * Xrotation 90 turns its End Site offset (0, 1, 0): Rx(90) gives
     * (0, 0, 1), then Rz(90) leaves it (0, 0, 1). */
    const char *text =
        "HIERARCHY\n"
        "ROOT R\n{\n OFFSET 0 0 0\n CHANNELS 6 Zrotation Xrotation Yrotation Xposition Yposition Zposition\n"
        " JOINT C\n {\n  OFFSET 9 9 9\n  CHANNELS 6 Xposition Yposition Zposition Xrotation Yrotation Zrotation\n"
        "  End Site\n  {\n   OFFSET 0 1 0\n  }\n }\n}\n"
        "MOTION\nFrames: 1\nFrame Time: 0.04\n"
        "90 0 0 1 2 3   1 0 0 90 0 0\n";
    posed p = pose_frame(text, 0);
    assert_vec3_near(joint_position(&p, "R"), 1, 2, 3, TIGHT);
    assert_vec3_near(joint_position(&p, "C"), 1, 3, 3, TIGHT);
    assert_vec3_near(joint_position(&p, "C_end"), 1, 3, 4, TIGHT);
    posed_free(&p);
}

static void test_multiple_roots(void **state)
{
    (void)state;
    /* Two independent skeletons: the first root's rotation must not touch
     * the second. A: root at (0,0,0) turned 90 about Y, child offset (1,0,0)
     * -> (0,0,-1). B: root OFFSET (10,0,0) (no position channels), turned
     * 90 about Z, child (1,0,0) -> (10,1,0). */
    const char *text =
        "HIERARCHY\n"
        "ROOT A\n{\n OFFSET 0 0 0\n CHANNELS 1 Yrotation\n"
        " End Site\n {\n  OFFSET 1 0 0\n }\n}\n"
        "ROOT B\n{\n OFFSET 10 0 0\n CHANNELS 1 Zrotation\n"
        " JOINT B1\n {\n  OFFSET 1 0 0\n  CHANNELS 0\n }\n}\n"
        "MOTION\nFrames: 1\nFrame Time: 0.04\n"
        "90 90\n";
    posed p = pose_frame(text, 0);
    assert_int_equal(p.clip->joint_count, 4);
    assert_int_equal(p.clip->joints[bvh_find_joint(p.clip, "B")].parent, -1);
    assert_int_equal(p.clip->joints[bvh_find_joint(p.clip, "B")].channel_base, 1);
    assert_vec3_near(joint_position(&p, "A"), 0, 0, 0, TIGHT);
    assert_vec3_near(joint_position(&p, "A_end"), 0, 0, -1, TIGHT);
    assert_vec3_near(joint_position(&p, "B"), 10, 0, 0, TIGHT);
    assert_vec3_near(joint_position(&p, "B1"), 10, 1, 0, TIGHT);
    posed_free(&p);
}

static void test_frame_ranges(void **state)
{
    (void)state;
    bvh_clip *clip = support_parse_text(CHAIN);
    double positions[4 * 3 * 4], orientations[4 * 4 * 4];
    assert_int_equal(fk_frame(clip, -1, positions, orientations), BVHD_E_RANGE);
    assert_int_equal(fk_frame(clip, 4, positions, orientations), BVHD_E_RANGE);
    assert_int_equal(fk_frame(clip, 3, positions, orientations), 0);

    assert_int_equal(fk_range_count(clip, 0, 4, 1), 4);
    assert_int_equal(fk_range_count(clip, 0, 4, 3), 2);  /* 0, 3 */
    assert_int_equal(fk_range_count(clip, 1, 4, 2), 2);  /* 1, 3 */
    assert_int_equal(fk_range_count(clip, 1, 3, 5), 1);  /* 1 */
    assert_int_equal(fk_range_count(clip, 2, 2, 1), 0);
    assert_int_equal(fk_range_count(clip, 4, 4, 1), 0);
    assert_int_equal(fk_range_count(clip, 0, 4, 0), BVHD_E_RANGE);
    assert_int_equal(fk_range_count(clip, 0, 5, 1), BVHD_E_RANGE);
    assert_int_equal(fk_range_count(clip, -1, 2, 1), BVHD_E_RANGE);
    assert_int_equal(fk_range_count(clip, 3, 2, 1), BVHD_E_RANGE);

    /* fk_frames writes frames 1 and 3 back to back, each equal to fk_frame */
    int joints = clip->joint_count;
    assert_int_equal(fk_frames(clip, 1, 4, 2, positions, orientations), 2);
    for (int k = 0; k < 2; k++) {
        double one_p[4 * 3], one_q[4 * 4];
        fk_frame(clip, 1 + 2 * k, one_p, one_q);
        for (int i = 0; i < joints * 3; i++)
            assert_near(positions[k * joints * 3 + i], one_p[i], 0.0);
        for (int i = 0; i < joints * 4; i++)
            assert_near(orientations[k * joints * 4 + i], one_q[i], 0.0);
    }
    assert_int_equal(fk_frames(clip, 0, 9, 1, positions, orientations), BVHD_E_RANGE);
    bvh_clip_free(clip);
}

/* ---- accuracy against an independent implementation ------------------------------ */

static const double PI = 3.14159265358979323846;

static void matrix_multiply(double out[9], const double a[9], const double b[9])
{
    double r[9];
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < 3; k++)
            r[3 * i + k] = a[3 * i] * b[k] + a[3 * i + 1] * b[3 + k] + a[3 * i + 2] * b[6 + k];
    memcpy(out, r, sizeof r);
}

static void matrix_apply(double out[3], const double m[9], const double v[3])
{
    for (int i = 0; i < 3; i++)
        out[i] = m[3 * i] * v[0] + m[3 * i + 1] * v[1] + m[3 * i + 2] * v[2];
}

/* Rotation by `degrees` about axis 0 (X), 1 (Y) or 2 (Z), right-handed. */
static void axis_matrix(double m[9], int axis, double degrees)
{
    double r = degrees * PI / 180.0, c = cos(r), s = sin(r);
    switch (axis) {
    case 0: {
        const double x[9] = {1, 0, 0, 0, c, -s, 0, s, c};
        memcpy(m, x, sizeof x);
        break;
    }
    case 1: {
        const double y[9] = {c, 0, s, 0, 1, 0, -s, 0, c};
        memcpy(m, y, sizeof y);
        break;
    }
    default: {
        const double z[9] = {c, -s, 0, s, c, 0, 0, 0, 1};
        memcpy(m, z, sizeof z);
        break;
    }
    }
}

/* Global positions and rotation matrices of one MOTION row. */
static void reference_fk(const bvh_clip *clip, const double *row, double *positions,
                         double *rotations)
{
    for (int j = 0; j < clip->joint_count; j++) {
        const bvh_joint *joint = &clip->joints[j];
        double local[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
        double translation[3] = {joint->offset[0], joint->offset[1], joint->offset[2]};
        for (int c = 0; c < joint->channel_count; c++) {
            double value = row[joint->channel_base + c];
            int channel = joint->channels[c];
            if (channel <= BVH_ZPOSITION) {
                translation[channel] = value;
            } else {
                double axis[9];
                axis_matrix(axis, channel - BVH_XROTATION, value);
                matrix_multiply(local, local, axis);
            }
        }
        double *p = positions + 3 * j, *m = rotations + 9 * j;
        if (joint->parent < 0) {
            memcpy(p, translation, sizeof translation);
            memcpy(m, local, sizeof local);
        } else {
            const double *parent_m = rotations + 9 * joint->parent;
            double turned[3];
            matrix_apply(turned, parent_m, translation);
            for (int a = 0; a < 3; a++)
                p[a] = positions[3 * joint->parent + a] + turned[a];
            matrix_multiply(m, parent_m, local);
        }
    }
}

/* Matrix of a unit quaternion [x, y, z, w], written out here from
 * v' = q v q*, so the test does not lean on quat_to_matrix. */
static void quaternion_matrix(double m[9], const double q[4])
{
    double x = q[0], y = q[1], z = q[2], w = q[3];
    m[0] = w * w + x * x - y * y - z * z;
    m[1] = 2 * (x * y - w * z);
    m[2] = 2 * (x * z + w * y);
    m[3] = 2 * (x * y + w * z);
    m[4] = w * w - x * x + y * y - z * z;
    m[5] = 2 * (y * z - w * x);
    m[6] = 2 * (x * z - w * y);
    m[7] = 2 * (y * z + w * x);
    m[8] = w * w - x * x - y * y + z * z;
}

typedef struct {
    double position_error;     /* worst |P_fk - P_ref|, clip units */
    double orientation_error;  /* worst matrix entry difference */
    int worst_frame;
    int worst_joint;
} accuracy;

static accuracy measure_clip(const bvh_clip *clip)
{
    size_t joints = (size_t)clip->joint_count;
    double *positions = malloc(joints * 3 * sizeof(double));
    double *orientations = malloc(joints * 4 * sizeof(double));
    double *ref_positions = malloc(joints * 3 * sizeof(double));
    double *ref_rotations = malloc(joints * 9 * sizeof(double));
    assert_true(positions && orientations && ref_positions && ref_rotations);
    accuracy acc = {0.0, 0.0, -1, -1};
    for (int f = 0; f < clip->frame_count; f++) {
        assert_int_equal(fk_frame(clip, f, positions, orientations), 0);
        const double *row = clip->motion + (size_t)f * (size_t)clip->channel_count;
        reference_fk(clip, row, ref_positions, ref_rotations);
        for (size_t j = 0; j < joints; j++) {
            double d = 0.0;
            for (int a = 0; a < 3; a++) {
                double e = positions[3 * j + a] - ref_positions[3 * j + a];
                d += e * e;
            }
            d = sqrt(d);
            if (!(d <= acc.position_error)) {
                acc.position_error = isnan(d) ? INFINITY : d;
                acc.worst_frame = f;
                acc.worst_joint = (int)j;
            }
            double m[9];
            quaternion_matrix(m, orientations + 4 * j);
            for (int i = 0; i < 9; i++) {
                double e = fabs(m[i] - ref_rotations[9 * j + i]);
                if (!(e <= acc.orientation_error))
                    acc.orientation_error = isnan(e) ? INFINITY : e;
            }
        }
    }
    free(positions);
    free(orientations);
    free(ref_positions);
    free(ref_rotations);
    return acc;
}

static void test_fk_matches_reference_on_chain(void **state)
{
    (void)state;
    /* the independent implementation agrees with the hand values too */
    bvh_clip *clip = support_parse_text(CHAIN);
    double positions[4 * 3], rotations[4 * 9];
    reference_fk(clip, clip->motion + 1 * clip->channel_count, positions, rotations);
    double s45 = sqrt(0.5);
    assert_vec3_near(positions + 6, s45, 1 + s45, 0, TIGHT);
    accuracy acc = measure_clip(clip);
    assert_true(acc.position_error < TIGHT);
    assert_true(acc.orientation_error < TIGHT);
    bvh_clip_free(clip);
}

/* FK against the independent matrix implementation on every frame: 1 when
 * the clip is off by more than 1e-5 x height (or 1e-9 in orientation). */
static int check_clip_accuracy(const bvh_clip *clip, const char *name, void *context)
{
    double *worst_relative = context;
    double height = bvh_clip_height(clip);
    assert_true(height > 0.0);
    accuracy acc = measure_clip(clip);
    double relative = acc.position_error / height;
    if (relative > *worst_relative)
        *worst_relative = relative;
    print_message("  %-45s %5d frames %3d joints height %8.3f: worst position error %.3g "
                  "(%.3g x height, frame %d joint %d), worst orientation entry error %.3g\n",
                  name, clip->frame_count, clip->joint_count, height, acc.position_error,
                  relative, acc.worst_frame, acc.worst_joint, acc.orientation_error);
    if (!(acc.position_error <= 1e-5 * height) || !(acc.orientation_error <= 1e-9)) {
        print_message("  ^ FAILS: tolerance 1e-5 x height = %.3g, orientation 1e-9\n",
                      1e-5 * height);
        return 1;
    }
    return 0;
}

static void test_fk_accuracy_on_shared_corpus(void **state)
{
    (void)state;
    double worst_relative = 0.0;
    int failures = support_each_shared_clip(check_clip_accuracy, &worst_relative);
    if (failures < 0)
        skip();
    print_message("  worst over the corpus: %.3g x height\n", worst_relative);
    assert_int_equal(failures, 0);
}

/* ---- the whole-clip path ------------------------------------------------------- */

/* fk_frames on every path this CPU has gives exactly fk_frame's bits, on a
 * whole range and on a strided one (first 1, step 3). */
static int check_paths_identical(const bvh_clip *clip, const char *name, void *context)
{
    (void)context;
    size_t joints = (size_t)clip->joint_count, frames = (size_t)clip->frame_count;
    double *want_p = malloc((frames ? frames : 1) * joints * 3 * sizeof(double));
    double *want_q = malloc((frames ? frames : 1) * joints * 4 * sizeof(double));
    double *got_p = malloc((frames ? frames : 1) * joints * 3 * sizeof(double));
    double *got_q = malloc((frames ? frames : 1) * joints * 4 * sizeof(double));
    assert_true(want_p && want_q && got_p && got_q);
    int failures = 0;
    const fk_path paths[2] = {FK_PATH_SCALAR, FK_PATH_AVX2};
    const int firsts[2] = {0, 1}, steps[2] = {1, 3};
    for (int r = 0; r < 2; r++) {
        int count = fk_range_count(clip, firsts[r] < clip->frame_count ? firsts[r] : 0,
                                   clip->frame_count, steps[r]);
        int first = firsts[r] < clip->frame_count ? firsts[r] : 0;
        for (int k = 0; k < count; k++)
            fk_frame(clip, first + k * steps[r], want_p + (size_t)k * joints * 3,
                     want_q + (size_t)k * joints * 4);
        for (int p = 0; p < 2; p++) {
            if (!fk_path_available(paths[p]))
                continue;
            memset(got_p, 0, (size_t)count * joints * 3 * sizeof(double));
            assert_int_equal(fk_frames_on(paths[p], clip, first, clip->frame_count, steps[r],
                                          got_p, got_q), count);
            if (memcmp(got_p, want_p, (size_t)count * joints * 3 * sizeof(double)) ||
                memcmp(got_q, want_q, (size_t)count * joints * 4 * sizeof(double))) {
                print_message("  %s: fk_frames (%s, step %d) differs from fk_frame\n", name,
                              fk_path_name(paths[p]), steps[r]);
                failures = 1;
            }
        }
    }
    free(want_p);
    free(want_q);
    free(got_p);
    free(got_q);
    return failures;
}

static void test_whole_clip_paths_match_fk_frame(void **state)
{
    (void)state;
    print_message("  fk_frames runs %s here\n", fk_path_name(FK_PATH_AUTO));
    int failures = support_each_shared_clip(check_paths_identical, NULL);
    if (failures < 0)
        skip();
    assert_int_equal(failures, 0);
}

/* A root with two branches, one of two joints (for fk_pose_from). */
static const char MANY_TURNS_BRANCHED[] =
    "HIERARCHY\n"
    "ROOT A\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation "
    "Yrotation\n"
    "  JOINT B\n  {\n    OFFSET 0 10 0\n    CHANNELS 3 Xrotation Yrotation Zrotation\n"
    "    JOINT C\n    {\n      OFFSET 1 2 3\n      CHANNELS 3 Zrotation Xrotation Yrotation\n"
    "      End Site\n      {\n        OFFSET 3 4 5\n      }\n    }\n  }\n"
    "  JOINT D\n  {\n    OFFSET -4 1 0\n    CHANNELS 3 Yrotation Xrotation Zrotation\n"
    "    End Site\n    {\n      OFFSET 0 -2 1\n    }\n  }\n}\n"
    "MOTION\nFrames: 3\nFrame Time: 0.1\n"
    "1 2 3 10 20 30 40 50 60 -70 80 -90 15 25 35\n"
    "-1 0.5 7 -33 12.5 0 1 -2 3 45 45 45 -5 6 -7\n"
    "0 0 0 0 0 0 0 0 0 0 0 0 0 0 0\n";

/* fk_pose_from: for every mix of two frames' local poses joint by joint
 * (each joint from frame `a` or `b`), the bits of fk_pose, with frame a as
 * the base; a changed joint's children are recomputed even when their own
 * local pose is the base's. */
static void test_pose_from_matches_fk_pose(void **state)
{
    (void)state;
    bvh_clip *clip = support_parse_text(MANY_TURNS_BRANCHED);
    int n = clip->joint_count;
    assert_true(n <= 16);
    double base_r[16 * 4], base_t[16 * 3], other_r[16 * 4], other_t[16 * 3];
    double base_p[16 * 3], base_q[16 * 4], r[16 * 4], t[16 * 3];
    double want_p[16 * 3], want_q[16 * 4], got_p[16 * 3], got_q[16 * 4];
    int mixes = 0;
    for (int a = 0; a < clip->frame_count; a++) {
        assert_int_equal(bvh_clip_frame_pose(clip, a, base_r, base_t), 0);
        fk_pose(clip, base_r, base_t, base_p, base_q);
        int b = (a + 1) % clip->frame_count;
        assert_int_equal(bvh_clip_frame_pose(clip, b, other_r, other_t), 0);
        for (unsigned mask = 0; mask < 1u << n; mask++) {
            for (int j = 0; j < n; j++) {
                bool from_b = mask >> j & 1;
                memcpy(r + 4 * j, (from_b ? other_r : base_r) + 4 * j, 4 * sizeof(double));
                memcpy(t + 3 * j, (from_b ? other_t : base_t) + 3 * j, 3 * sizeof(double));
            }
            fk_pose(clip, r, t, want_p, want_q);
            memset(got_p, 0xa5, sizeof got_p);
            memset(got_q, 0xa5, sizeof got_q);
            fk_pose_from(clip, r, t, base_r, base_t, base_p, base_q, got_p, got_q);
            assert_memory_equal(got_p, want_p, (size_t)n * 3 * sizeof(double));
            assert_memory_equal(got_q, want_q, (size_t)n * 4 * sizeof(double));
            mixes++;
        }
    }
    assert_int_equal(mixes, clip->frame_count << n);
    bvh_clip_free(clip);
}

/* Angles of many turns, ties to even in the whole-degree rounding and
 * values beyond the vector path's range (redone by the scalar path): the
 * same bits on every path, and the rotation of the angle reduced modulo
 * 360 (fmod is exact) by the independent implementation. */
static const char MANY_TURNS[] =
    "HIERARCHY\n"
    "ROOT A\n{\n  OFFSET 0 0 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n"
    "  JOINT B\n  {\n    OFFSET 0 10 0\n    CHANNELS 3 Xrotation Yrotation Zrotation\n"
    "    End Site\n    {\n      OFFSET 3 4 5\n    }\n  }\n}\n"
    "MOTION\nFrames: 9\nFrame Time: 0.1\n"
    "0 180 -180 359.5 720.25 -1234.56\n"
    "1 3 -1 0.5 -0.5 1.5\n"
    "1000000000.5 -999999999.25 7200000.75 45 -45 90\n"
    "3e12 -7.25e13 1e15 10 20 30\n"
    "-179.99999 179.99999 539.999 -900.5 12345.678 -0.0\n"
    "2.5 -2.5 3.5 -3.5 4.5 -4.5\n"
    "1e300 -1e300 5e15 1 2 3\n"
    "358 -358 719 -719 721 -721\n"
    "30 60 90 120 150 210\n";

static void test_angles_of_many_turns(void **state)
{
    (void)state;
    bvh_clip *clip = support_parse_text(MANY_TURNS);
    enum { F = 9, J = 3 };
    assert_int_equal(clip->frame_count, F);
    double want_p[F * J * 3], want_q[F * J * 4], got_p[F * J * 3], got_q[F * J * 4];
    for (int f = 0; f < F; f++)
        fk_frame(clip, f, want_p + f * J * 3, want_q + f * J * 4);
    const fk_path paths[3] = {FK_PATH_AUTO, FK_PATH_SCALAR, FK_PATH_AVX2};
    for (int p = 0; p < 3; p++) {
        assert_int_equal(fk_frames_on(paths[p], clip, 0, F, 1, got_p, got_q), F);
        assert_memory_equal(got_p, want_p, sizeof want_p);
        assert_memory_equal(got_q, want_q, sizeof want_q);
    }
    double row[6], ref_p[J * 3], ref_r[J * 9];
    for (int f = 0; f < F; f++) {
        for (int c = 0; c < 6; c++)
            row[c] = fmod(clip->motion[f * 6 + c], 360.0);
        reference_fk(clip, row, ref_p, ref_r);
        for (int i = 0; i < J * 3; i++)
            assert_near(want_p[f * J * 3 + i], ref_p[i], TIGHT * 20);
    }
    bvh_clip_free(clip);
}

/* ---- the float32 whole-clip path ---------------------------------------------- */

/* fk_frames_f32 on every path this CPU has, against the independent matrix
 * implementation on every frame (whole range, and first 1 step 3 so the
 * vector blocks see strided rows and a scalar remainder): positions within
 * 1e-5 x height, rotation-matrix entries within 1e-5; positions-only output
 * (orientations NULL) is the same as with orientations. Returns 1 on a
 * failure. */
static int check_f32_accuracy(const bvh_clip *clip, const char *name, void *context)
{
    double *worst_relative = context;
    size_t joints = (size_t)clip->joint_count, frames = (size_t)clip->frame_count;
    size_t n = frames ? frames : 1;
    float *got_p = malloc(n * joints * 3 * sizeof(float));
    float *only_p = malloc(n * joints * 3 * sizeof(float));
    float *got_q = malloc(n * joints * 4 * sizeof(float));
    double *ref_p = malloc(joints * 3 * sizeof(double));
    double *ref_r = malloc(joints * 9 * sizeof(double));
    double *reduced = malloc((clip->channel_count ? (size_t)clip->channel_count : 1) *
                             sizeof(double));
    assert_true(got_p && only_p && got_q && ref_p && ref_r && reduced);
    double height = bvh_clip_height(clip);
    int failures = 0;
    const fk_path paths[4] = {FK_PATH_AUTO, FK_PATH_SCALAR, FK_PATH_AVX2, FK_PATH_AVX512};
    const int firsts[2] = {0, 1}, steps[2] = {1, 3};
    for (int s = 0; s < 2; s++) {
        int first = firsts[s] < clip->frame_count ? firsts[s] : 0;
        int count = fk_range_count(clip, first, clip->frame_count, steps[s]);
        for (int p = 0; p < 4; p++) {
            if (!fk_path_available(paths[p]))
                continue;
            assert_int_equal(fk_frames_f32_on(paths[p], clip, first, clip->frame_count,
                                              steps[s], got_p, got_q), count);
            assert_int_equal(fk_frames_f32_on(paths[p], clip, first, clip->frame_count,
                                              steps[s], only_p, NULL), count);
            double position_error = 0.0, orientation_error = 0.0;
            for (int k = 0; k < count; k++) {
                const double *row = clip->motion +
                                    (size_t)(first + k * steps[s]) * (size_t)clip->channel_count;
                /* rotation angles reduced modulo 360 (fmod is exact) for the reference */
                for (size_t j = 0; j < joints; j++)
                    for (int c = 0; c < clip->joints[j].channel_count; c++) {
                        int at = clip->joints[j].channel_base + c;
                        reduced[at] = clip->joints[j].channels[c] >= BVH_XROTATION
                                          ? fmod(row[at], 360.0) : row[at];
                    }
                reference_fk(clip, reduced, ref_p, ref_r);
                for (size_t j = 0; j < joints; j++) {
                    const float *gp = got_p + ((size_t)k * joints + j) * 3;
                    const float *gq = got_q + ((size_t)k * joints + j) * 4;
                    double d = 0.0, q[4], m[9];
                    for (int a = 0; a < 3; a++)
                        d += (gp[a] - ref_p[3 * j + a]) * (gp[a] - ref_p[3 * j + a]);
                    d = sqrt(d);
                    if (!(d <= position_error))
                        position_error = isnan(d) ? INFINITY : d;
                    for (int a = 0; a < 4; a++)
                        q[a] = gq[a];
                    quaternion_matrix(m, q);
                    for (int i = 0; i < 9; i++) {
                        double e = fabs(m[i] - ref_r[9 * j + i]);
                        if (!(e <= orientation_error))
                            orientation_error = isnan(e) ? INFINITY : e;
                    }
                }
            }
            if (memcmp(got_p, only_p, (size_t)count * joints * 3 * sizeof(float))) {
                print_message("  %s: f32 %s positions differ without orientations\n", name,
                              fk_path_name(paths[p]));
                failures = 1;
            }
            double relative = position_error / height;
            if (relative > *worst_relative)
                *worst_relative = relative;
            if (!(position_error <= 1e-5 * height) || !(orientation_error <= 1e-5)) {
                print_message("  %s: f32 %s (step %d) position error %.3g x height, "
                              "orientation entry %.3g: FAILS (1e-5)\n",
                              name, fk_path_name(paths[p]), steps[s], relative,
                              orientation_error);
                failures = 1;
            }
        }
    }
    free(got_p);
    free(only_p);
    free(got_q);
    free(ref_p);
    free(ref_r);
    free(reduced);
    return failures;
}

static void test_f32_accuracy_on_shared_corpus(void **state)
{
    (void)state;
    print_message("  fk_frames_f32 runs %s here\n", fk_path_name(fk_path_auto_f32()));
    double worst_relative = 0.0;
    int failures = support_each_shared_clip(check_f32_accuracy, &worst_relative);
    if (failures < 0)
        skip();
    print_message("  f32 worst over the corpus and paths: %.3g x height\n", worst_relative);
    assert_int_equal(failures, 0);
}

/* Many turns, NaN-free values past the polynomial's range (the scalar path
 * redoes those blocks) and a range whose length is no multiple of the
 * vector widths: within the bar of the reference on every path. */
static void test_f32_angles_of_many_turns(void **state)
{
    (void)state;
    bvh_clip *clip = support_parse_text(MANY_TURNS);
    double worst = 0.0;
    assert_int_equal(check_f32_accuracy(clip, "many turns", &worst), 0);
    bvh_clip_free(clip);
    /* 40 frames of the course chain's rows: 2 blocks of 16, 1 of 8, a tail */
    char text[4096];
    int at = snprintf(text, sizeof text, "%.*s", (int)(strstr(CHAIN, "Frames:") - CHAIN), CHAIN);
    at += snprintf(text + at, sizeof text - (size_t)at, "Frames: 43\nFrame Time: 0.1\n");
    for (int f = 0; f < 43; f++)
        at += snprintf(text + at, sizeof text - (size_t)at, "%d %g %g\n", 17 * f - 300,
                       1439.0 - 70.5 * f, (f % 7) * 51.25);
    clip = support_parse_text(text);
    assert_int_equal(check_f32_accuracy(clip, "chain", &worst), 0);
    bvh_clip_free(clip);
}

/* Every channel count from 6 to 17 (each remainder modulo 8: the vector
 * paths read a block's rows 8 channels at a time, the last group masked),
 * 40 frames (whole blocks and a tail on either width): a 6-channel root and
 * a chain of 1-channel joints, angles of a few turns either way (the root
 * moves within its height: the bar is relative to the height). */
static void test_f32_every_channel_count(void **state)
{
    (void)state;
    static const char *const axes[3] = {"Zrotation", "Xrotation", "Yrotation"};
    double worst = 0.0;
    for (int extra = 0; extra <= 11; extra++) {
        char text[16384];
        int at = snprintf(text, sizeof text,
                          "HIERARCHY\nROOT R\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition "
                          "Yposition Zposition Yrotation Xrotation Zrotation\n");
        for (int j = 0; j < extra; j++)
            at += snprintf(text + at, sizeof text - (size_t)at,
                           "JOINT J%d\n{\n  OFFSET %g %g 0.5\n  CHANNELS 1 %s\n", j,
                           1.0 + 0.25 * j, 0.5 * (j % 3), axes[j % 3]);
        at += snprintf(text + at, sizeof text - (size_t)at, "End Site\n{\n  OFFSET 0 1 0\n}\n");
        for (int j = 0; j <= extra; j++)
            at += snprintf(text + at, sizeof text - (size_t)at, "}\n");
        at += snprintf(text + at, sizeof text - (size_t)at, "MOTION\nFrames: 40\nFrame Time: 0.1\n");
        unsigned seed = 12345u + (unsigned)extra;
        for (int f = 0; f < 40; f++) {
            for (int c = 0; c < 6 + extra; c++) {
                seed = seed * 1103515245u + 12345u;
                double value = (double)(seed >> 8) / (double)(1u << 24) * 1400.0 - 700.0;
                at += snprintf(text + at, sizeof text - (size_t)at, "%s%.4f", c ? " " : "",
                               c < 3 ? value / 700.0 : value);
            }
            at += snprintf(text + at, sizeof text - (size_t)at, "\n");
        }
        assert_true(at < (int)sizeof text);
        bvh_clip *clip = support_parse_text(text);
        assert_int_equal(clip->channel_count, 6 + extra);
        assert_int_equal(check_f32_accuracy(clip, "channel counts", &worst), 0);
        bvh_clip_free(clip);
    }
}

/* A branching skeleton (a 6-channel root; a spine whose two arms take the
 * depth stack's saved slot; joints of 2 and 1 rotations; End Sites) for the
 * range tests below: 40 frames of angles within the polynomials' range. */
static bvh_clip *f32_branching_clip(void)
{
    char text[16384];
    int at = snprintf(text, sizeof text,
        "HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition "
        "Zrotation Xrotation Yrotation\nJOINT Spine\n{\nOFFSET 0 1 0\nCHANNELS 3 Xrotation "
        "Zrotation Yrotation\nJOINT LArm\n{\nOFFSET 1 0.2 0\nCHANNELS 3 Yrotation Xrotation "
        "Zrotation\nJOINT LFore\n{\nOFFSET 1 0 0.1\nCHANNELS 2 Yrotation Xrotation\nEnd Site\n"
        "{\nOFFSET 0.5 0 0\n}\n}\n}\nJOINT RArm\n{\nOFFSET -1 0.2 0\nCHANNELS 3 Yrotation "
        "Zrotation Xrotation\nJOINT RFore\n{\nOFFSET -1 0 0.1\nCHANNELS 1 Zrotation\nEnd Site\n"
        "{\nOFFSET -0.5 0 0\n}\n}\n}\n}\n}\nMOTION\nFrames: 40\nFrame Time: 0.1\n");
    uint64_t seed = 0xf32b10c5u;
    for (int f = 0; f < 40; f++) {
        for (int c = 0; c < 18; c++) {
            double value = support_random_range(&seed, -1430.0, 1430.0);
            at += snprintf(text + at, sizeof text - (size_t)at, "%s%.4f", c ? " " : "",
                           c < 3 ? value / 1430.0 : value);
        }
        at += snprintf(text + at, sizeof text - (size_t)at, "\n");
    }
    assert_true(at < (int)sizeof text);
    bvh_clip *clip = support_parse_text(text);
    assert_int_equal(clip->channel_count, 18);
    return clip;
}

enum { F32_GUARD = 32 };
static const uint32_t F32_CANARY = 0x7fa5a5a5u; /* a NaN no path writes */

/* n floats between two guards of F32_GUARD canaries (free with f32_free) */
static float *f32_guarded(size_t n)
{
    float *block = malloc((n + 2 * F32_GUARD) * sizeof(float));
    assert_non_null(block);
    for (size_t i = 0; i < n + 2 * F32_GUARD; i++)
        memcpy(block + i, &F32_CANARY, sizeof(float));
    return block + F32_GUARD;
}

static void f32_free(float *at)
{
    free(at - F32_GUARD);
}

static bool f32_is_canary(const float *at)
{
    uint32_t bits;
    memcpy(&bits, at, sizeof bits);
    return bits == F32_CANARY;
}

/* n floats of one output against the scalar path's, frame_floats per
 * frame: NULL when each is written and within `bar` (the frame `exact`: bit
 * for bit), else the reason, with the frame in *frame. */
static const char *f32_compare(const float *got, const float *want, size_t n,
                               size_t frame_floats, double bar, int exact, size_t *frame,
                               const char *unwritten, const char *off)
{
    for (size_t i = 0; i < n; i++) {
        *frame = i / frame_floats;
        bool same = memcmp(got + i, want + i, sizeof(float)) == 0;
        if (f32_is_canary(got + i))
            return unwritten;
        if ((int)*frame == exact ? !same : !(fabs(got[i] - want[i]) <= bar))
            return off;
    }
    return NULL;
}

/* fk_frames_f32 on `path` against the scalar path on one range: every
 * float inside the caller's buffers written, none outside (both guards
 * intact), each position within 1e-5 x height and each orientation entry
 * within 1e-5 of the scalar path's; the frame `exact` (or -1) bit for bit
 * the scalar path's (a frame with an angle out of range). Returns 1 on a
 * failure, after a message. */
static int f32_check_range(const bvh_clip *clip, fk_path path, int first, int end, int step,
                           int exact)
{
    size_t joints = (size_t)clip->joint_count;
    int count = fk_range_count(clip, first, end, step);
    assert_true(count >= 0);
    size_t np = (size_t)count * joints * 3, nq = (size_t)count * joints * 4;
    float *want_p = f32_guarded(np), *want_q = f32_guarded(nq);
    float *got_p = f32_guarded(np), *got_q = f32_guarded(nq);
    assert_int_equal(fk_frames_f32_on(FK_PATH_SCALAR, clip, first, end, step, want_p, want_q),
                     count);
    assert_int_equal(fk_frames_f32_on(path, clip, first, end, step, got_p, got_q), count);
    double height = bvh_clip_height(clip);
    const char *why = NULL;
    size_t at = 0;
    for (size_t i = 0; i < F32_GUARD && !why; i++)
        if (!f32_is_canary(got_p - F32_GUARD + i) || !f32_is_canary(got_p + np + i) ||
            !f32_is_canary(got_q - F32_GUARD + i) || !f32_is_canary(got_q + nq + i))
            why = "a write outside the caller's buffers";
    if (!why)
        why = f32_compare(got_p, want_p, np, joints * 3, 1e-5 * height, exact, &at,
                          "a position not written", "a position off the scalar path's");
    if (!why)
        why = f32_compare(got_q, want_q, nq, joints * 4, 1e-5, exact, &at,
                          "an orientation not written", "an orientation off the scalar path's");
    if (why)
        print_message("  f32 %s, frames %d..%d step %d (%d frames): %s (frame %zu)\n",
                      fk_path_name(path), first, end, step, count, why, at);
    f32_free(want_p);
    f32_free(want_q);
    f32_free(got_p);
    f32_free(got_q);
    return why != NULL;
}

/* The vector paths on ranges shorter than, as long as and just longer than
 * a block of either width (1-20 frames), from frames 0, 1 and 5, with
 * steps 1 and 3 (the last partial block overlaps the one before it; short
 * AVX-512 ranges take AVX2 blocks): each within the bar of the scalar path,
 * every frame of the range written and nothing outside it. */
static void test_f32_short_ranges_stay_in_their_buffers(void **state)
{
    (void)state;
    bvh_clip *clip = f32_branching_clip();
    const fk_path paths[2] = {FK_PATH_AVX2, FK_PATH_AVX512};
    const int firsts[3] = {0, 1, 5}, steps[2] = {1, 3};
    int failures = 0, ranges = 0;
    for (int p = 0; p < 2; p++) {
        if (!fk_path_available(paths[p]))
            continue;
        for (int f = 0; f < 3; f++)
            for (int s = 0; s < 2; s++)
                for (int count = 1; count <= 20; count++) {
                    int end = firsts[f] + (count - 1) * steps[s] + 1;
                    if (end > clip->frame_count)
                        break;
                    failures += f32_check_range(clip, paths[p], firsts[f], end, steps[s], -1);
                    ranges++;
                }
    }
    if (ranges == 0)
        print_message("  no vector path here: nothing to compare\n");
    assert_int_equal(failures, 0);
    bvh_clip_free(clip);
}

/* One angle out of the polynomials' range (NaN of either sign, infinities,
 * +-1440 exactly, +-1e30, a double that rounds to 1440 in float32) in one
 * frame at a block's edges or inside one (and in the overlapped tail), in
 * a rotation of a 3-rotation joint, of the 2-rotation one and of the
 * 1-rotation one: that frame is the scalar path's bit for bit (its block,
 * and the overlapping one, are redone), the others within the bar. */
static void test_f32_out_of_range_angle_in_any_lane(void **state)
{
    (void)state;
    bvh_clip *clip = f32_branching_clip();
    const double values[] = {NAN, -NAN, INFINITY, -INFINITY, 1440.0, -1440.0, 1e30, -1e30,
                             1439.99999999, -1439.99999999};
    const int frames[] = {0, 7, 8, 15, 16, 17, 31, 35, 39};
    const int channels[] = {3, 5, 8, 13, 17}; /* root Z and Y, Spine Y, LFore X, RFore Z */
    const fk_path paths[2] = {FK_PATH_AVX2, FK_PATH_AVX512};
    int failures = 0;
    for (size_t v = 0; v < sizeof values / sizeof values[0]; v++)
        for (size_t f = 0; f < sizeof frames / sizeof frames[0]; f++) {
            size_t c = (v + f) % (sizeof channels / sizeof channels[0]);
            double *slot = clip->motion + (size_t)frames[f] * 18 + (size_t)channels[c];
            double kept = *slot;
            *slot = values[v];
            for (int p = 0; p < 2; p++) {
                if (!fk_path_available(paths[p]))
                    continue;
                failures += f32_check_range(clip, paths[p], 0, 40, 1, frames[f]);
                if (frames[f] >= 1)
                    failures += f32_check_range(clip, paths[p], 1, 40, 1, frames[f] - 1);
            }
            *slot = kept;
        }
    if (failures)
        print_message("  (%d failing ranges)\n", failures);
    assert_int_equal(failures, 0);
    bvh_clip_free(clip);
}

/* A chain 70 joints deep is refused (BVHD_E_ARGUMENT, nothing written);
 * fk_frames takes it. */
static void test_f32_refuses_deep_skeletons(void **state)
{
    (void)state;
    enum { DEPTH = 70 };
    char *text = malloc(DEPTH * 64 + 256);
    assert_non_null(text);
    int at = sprintf(text, "HIERARCHY\n");
    for (int d = 0; d < DEPTH; d++)
        at += sprintf(text + at, "%s J%d\n{\n OFFSET 0 1 0\n CHANNELS 1 Zrotation\n",
                      d == 0 ? "ROOT" : "JOINT", d);
    for (int d = 0; d < DEPTH; d++)
        at += sprintf(text + at, "}\n");
    at += sprintf(text + at, "MOTION\nFrames: 1\nFrame Time: 0.1\n");
    for (int d = 0; d < DEPTH; d++)
        at += sprintf(text + at, "1 ");
    sprintf(text + at, "\n");
    bvh_clip *clip = support_parse_text(text);
    free(text);
    float p[DEPTH * 3];
    assert_int_equal(fk_frames_f32(clip, 0, 0, 1, NULL, NULL), BVHD_E_ARGUMENT);
    assert_int_equal(fk_frames_f32(clip, 0, 1, 1, p, NULL), BVHD_E_ARGUMENT);
    assert_int_equal(fk_frames_f32(clip, 0, 2, 1, p, NULL), BVHD_E_ARGUMENT);
    double dp[DEPTH * 3], dq[DEPTH * 4];
    assert_int_equal(fk_frames(clip, 0, 1, 1, dp, dq), 1);
    bvh_clip_free(clip);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_course_chain),
        cmocka_unit_test(test_rest_pose_from_offsets),
        cmocka_unit_test(test_position_channels_replace_offset),
        cmocka_unit_test(test_translation_in_parent_frame_and_rotation_first),
        cmocka_unit_test(test_multiple_roots),
        cmocka_unit_test(test_frame_ranges),
        cmocka_unit_test(test_fk_matches_reference_on_chain),
        cmocka_unit_test(test_fk_accuracy_on_shared_corpus),
        cmocka_unit_test(test_whole_clip_paths_match_fk_frame),
        cmocka_unit_test(test_pose_from_matches_fk_pose),
        cmocka_unit_test(test_angles_of_many_turns),
        cmocka_unit_test(test_f32_accuracy_on_shared_corpus),
        cmocka_unit_test(test_f32_angles_of_many_turns),
        cmocka_unit_test(test_f32_every_channel_count),
        cmocka_unit_test(test_f32_short_ranges_stay_in_their_buffers),
        cmocka_unit_test(test_f32_out_of_range_angle_in_any_lane),
        cmocka_unit_test(test_f32_refuses_deep_skeletons),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}

/* test_ik.c - inverse kinematics (src/core/ik.h: ik_chain.c and the solver
 * files ik_ccd.c, ik_fabrik.c, ik_dls.c, ik_two_bone.c).
 *
 * Targets come from FK: the chain's joints get random local rotations (a
 * seeded xorshift from support.h, so a failing run repeats), the end joint's
 * position in that pose, carried into the frame that holds still in the
 * solve, is a target the chain can reach exactly. Each solve is then checked
 * against facts the test computes itself from FK of the output pose:
 *   - the start joint does not move, nor the frame it hangs on (but for the
 *     start of a climbing path that cannot rotate, an End Site: the whole
 *     skeleton may turn about it);
 *   - joints off the chain keep their local rotations, every non-root joint
 *     keeps its local translation, and off-chain joints move rigidly with
 *     the nearest chain joint above them (or not at all);
 *   - the reported error is the FK end joint's distance to the target, the
 *     tolerance is 1e-3 x the path length, reached agrees with both, and the
 *     trace holds exactly `iterations` entries (non-increasing for CCD).
 * Success rates are printed per solver, chain and target distribution.
 *
 * Joint names: CMU (cgspeed) and COMP3360 walking skeletons, see
 * /work/shared/bvh/MANIFEST.md. Angles in degrees, quaternions [x, y, z, w].
 */
#include "support.h"

#include <math.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/bvh.h"
#include "core/fk.h"
#include "core/ik.h"
#include "core/quat.h"

enum {
    SUCCESS_ITERATIONS = 100, /* the iteration budget */
    SUCCESS_TRIALS = 2000,    /* targets per solver x chain x distribution */
    MAX_TRACE = IK_MAX_ITERATIONS, /* room in the fixture's trace buffer */
    MAX_POINTS = 64
};

static const double TRACE_SENTINEL = -12345.0;

/* ======================================================================
 * the shared clips, loaded once per run
 * ====================================================================== */

typedef struct {
    const char *file;
    bvh_clip *clip;
} cached_clip;

static cached_clip clip_cache[] = {
    {"cmu_cgspeed_01_01.bvh", NULL},
    {"cmu_cgspeed_12_01_walk.bvh", NULL},
    {"comp3360_2024_motion_walking.bvh", NULL},
};
enum { CLIP_CACHE_COUNT = sizeof clip_cache / sizeof clip_cache[0] };

/* The shared clip `file`, or NULL (after support_shared_dir's skip message)
 * when the corpus is absent; fails the test when CI=true and it is absent. */
static bvh_clip *shared_clip(const char *file)
{
    for (int i = 0; i < CLIP_CACHE_COUNT; i++) {
        if (strcmp(clip_cache[i].file, file) != 0)
            continue;
        if (clip_cache[i].clip != NULL)
            return clip_cache[i].clip;
        clip_cache[i].clip = support_load_shared(file);
        return clip_cache[i].clip;
    }
    fail_msg("%s is not in the test's clip cache", file);
    return NULL;
}

static int free_clip_cache(void **state)
{
    (void)state;
    for (int i = 0; i < CLIP_CACHE_COUNT; i++) {
        bvh_clip_free(clip_cache[i].clip);
        clip_cache[i].clip = NULL;
    }
    return 0;
}

/* ======================================================================
 * chains used by the tests, with the path the header's rules give
 * ====================================================================== */

typedef struct {
    const char *file;
    const char *start, *end;
    const char *const *path; /* expected joints, base to end, NULL-terminated */
} chain_spec;

static const char *const CMU_ARM_3[] = {"LeftArm", "LeftForeArm", "LeftHand", NULL};
static const char *const WALK_LEG_3[] = {"lHip", "lKnee", "lAnkle", NULL};
static const char *const CMU_ARM_5[] = {"LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand",
                                        "LeftFingerBase", NULL};
static const char *const CMU_LEG_5[] = {"LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase",
                                        "LeftToeBase_end", NULL};
static const char *const WALK_LEG_5[] = {"lHip", "lKnee", "lAnkle", "lToeJoint",
                                         "lToeJoint_end", NULL};
static const char *const CMU_SPINE_ARM_10[] = {"LowerBack", "Spine", "Spine1", "LeftShoulder",
                                               "LeftArm", "LeftForeArm", "LeftHand",
                                               "LeftFingerBase", "LFingers", "LFingers_end",
                                               NULL};
/* climbs from the ankle through the root and descends to the wrist */
static const char *const WALK_ANKLE_WRIST_10[] = {"lAnkle", "lKnee", "lHip", "RootJoint",
                                                  "pelvis_lowerback", "lowerback_torso",
                                                  "lTorso_Clavicle", "lShoulder", "lElbow",
                                                  "lWrist", NULL};
/* the planted foot reaching with the hand */
static const char *const WALK_TOE_WRIST_13[] = {"lToeJoint_end", "lToeJoint", "lAnkle", "lKnee",
                                                "lHip", "RootJoint", "pelvis_lowerback",
                                                "lowerback_torso", "lTorso_Clavicle",
                                                "lShoulder", "lElbow", "lWrist", "lWrist_end",
                                                NULL};
/* climbs to Spine1, not the root: the root is off the chain yet moves */
static const char *const CMU_HAND_HAND_9[] = {"LeftHand", "LeftForeArm", "LeftArm",
                                              "LeftShoulder", "Spine1", "RightShoulder",
                                              "RightArm", "RightForeArm", "RightHand", NULL};

static const chain_spec CHAIN_CMU01_ARM_3 = {"cmu_cgspeed_01_01.bvh", "LeftArm", "LeftHand",
                                             CMU_ARM_3};
static const chain_spec CHAIN_CMU12_ARM_3 = {"cmu_cgspeed_12_01_walk.bvh", "LeftArm", "LeftHand",
                                             CMU_ARM_3};
static const chain_spec CHAIN_WALK_LEG_3 = {"comp3360_2024_motion_walking.bvh", "lHip", "lAnkle",
                                            WALK_LEG_3};
static const chain_spec CHAIN_CMU01_ARM_5 = {"cmu_cgspeed_01_01.bvh", "LeftShoulder",
                                             "LeftFingerBase", CMU_ARM_5};
static const chain_spec CHAIN_CMU01_LEG_5 = {"cmu_cgspeed_01_01.bvh", "LeftUpLeg",
                                             "LeftToeBase_end", CMU_LEG_5};
static const chain_spec CHAIN_WALK_LEG_5 = {"comp3360_2024_motion_walking.bvh", "lHip",
                                            "lToeJoint_end", WALK_LEG_5};
static const chain_spec CHAIN_CMU01_SPINE_ARM_10 = {"cmu_cgspeed_01_01.bvh", "LowerBack",
                                                    "LFingers_end", CMU_SPINE_ARM_10};
static const chain_spec CHAIN_WALK_ANKLE_WRIST_10 = {"comp3360_2024_motion_walking.bvh",
                                                     "lAnkle", "lWrist", WALK_ANKLE_WRIST_10};
static const chain_spec CHAIN_WALK_TOE_WRIST_13 = {"comp3360_2024_motion_walking.bvh",
                                                   "lToeJoint_end", "lWrist_end",
                                                   WALK_TOE_WRIST_13};
static const chain_spec CHAIN_CMU01_HAND_HAND_9 = {"cmu_cgspeed_01_01.bvh", "LeftHand",
                                                   "RightHand", CMU_HAND_HAND_9};

/* ======================================================================
 * small math of the test's own
 * ====================================================================== */

static bool all_finite(const double *values, size_t count)
{
    for (size_t i = 0; i < count; i++)
        if (!isfinite(values[i]))
            return false;
    return true;
}

/* Two unit quaternions describe the same rotation (q and -q), componentwise. */
static bool same_rotation(const double a[4], const double b[4], double tolerance)
{
    double plus = 0.0, minus = 0.0;
    for (int k = 0; k < 4; k++) {
        plus = fmax(plus, fabs(a[k] - b[k]));
        minus = fmax(minus, fabs(a[k] + b[k]));
    }
    return fmin(plus, minus) <= tolerance;
}

/* Angle of a unit quaternion's rotation from the identity, degrees. */
static double rotation_angle_deg(const double q[4])
{
    double s = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]);
    return 2.0 * atan2(s, fabs(q[3])) * BVHD_RAD_TO_DEG;
}

/* Angle between vectors a and b, degrees (0 when either is zero). */
static double angle_between_deg(const double a[3], const double b[3])
{
    double c[3];
    vec3_cross(c, a, b);
    return atan2(vec3_length(c), vec3_dot(a, b)) * BVHD_RAD_TO_DEG;
}

/* Rotation matrix of a unit quaternion, written out here (row-major). */
static void matrix_of_quaternion(double m[9], const double q[4])
{
    double x = q[0], y = q[1], z = q[2], w = q[3];
    m[0] = 1 - 2 * (y * y + z * z); m[1] = 2 * (x * y - w * z);     m[2] = 2 * (x * z + w * y);
    m[3] = 2 * (x * y + w * z);     m[4] = 1 - 2 * (x * x + z * z); m[5] = 2 * (y * z - w * x);
    m[6] = 2 * (x * z - w * y);     m[7] = 2 * (y * z + w * x);     m[8] = 1 - 2 * (x * x + y * y);
}

/* Matrix of a rotation by angle_deg about axis 0, 1 or 2 (X, Y, Z). */
static void matrix_about_axis(double m[9], int axis, double angle_deg)
{
    double c = cos(angle_deg * BVHD_DEG_TO_RAD), s = sin(angle_deg * BVHD_DEG_TO_RAD);
    for (int k = 0; k < 9; k++)
        m[k] = 0.0;
    int a = (axis + 1) % 3, b = (axis + 2) % 3;
    m[4 * axis] = 1.0;
    m[3 * a + a] = c; m[3 * a + b] = -s;
    m[3 * b + a] = s; m[3 * b + b] = c;
}

static void matrix_multiply(double out[9], const double a[9], const double b[9])
{
    double t[9];
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 3; c++)
            t[3 * r + c] = a[3 * r] * b[c] + a[3 * r + 1] * b[3 + c] + a[3 * r + 2] * b[6 + c];
    memcpy(out, t, sizeof t);
}

/* The joint's rotation axes in channel order (all three of these joints). */
static euler_order channel_order(const bvh_joint *joint)
{
    euler_order order = {{0, 1, 2}};
    int axes = 0;
    for (int c = 0; c < joint->channel_count && axes < 3; c++)
        if (joint->channels[c] >= BVH_XROTATION)
            order.axis[axes++] = (unsigned char)(joint->channels[c] - BVH_XROTATION);
    assert_int_equal(axes, 3);
    return order;
}

/* Euler angles of q in the joint's channel order, checked by composing
 * them back with the test's own matrices. */
static void euler_in_channel_order(const bvh_joint *joint, const double q[4], double angles[3])
{
    euler_order order = channel_order(joint);
    quat_to_euler_deg(angles, q, &order);
    double m[9], step[9], expected[9];
    matrix_about_axis(m, order.axis[0], angles[0]);
    matrix_about_axis(step, order.axis[1], angles[1]);
    matrix_multiply(m, m, step);
    matrix_about_axis(step, order.axis[2], angles[2]);
    matrix_multiply(m, m, step);
    matrix_of_quaternion(expected, q);
    for (int k = 0; k < 9; k++)
        assert_near(m[k], expected[k], 1e-9);
}

/* A random rotation: Euler XYZ angles uniform in [-range, range] degrees. */
static void random_rotation(double q[4], uint64_t *rng, double range_deg)
{
    static const euler_order xyz = {{0, 1, 2}};
    double angles[3];
    for (int k = 0; k < 3; k++)
        angles[k] = support_random_range(rng, -range_deg, range_deg);
    quat_from_euler_deg(q, &xyz, angles);
}

static void random_direction(double d[3], uint64_t *rng)
{
    double length;
    do {
        for (int k = 0; k < 3; k++)
            d[k] = support_random_range(rng, -1.0, 1.0);
        length = vec3_length(d);
    } while (length < 0.1 || length > 1.0);
    vec3_scale(d, d, 1.0 / length);
}


/* ======================================================================
 * the fixture: one chain, its input pose and the buffers of a solve
 * ====================================================================== */

typedef struct {
    const bvh_clip *clip;
    ik_chain *chain;
    char label[160];     /* "file start..end (n joints)", for messages */
    int joint_count;
    int start, end;
    const int *path;
    int path_count;
    int turn;            /* path index of the turning point (0: the path only descends) */
    int anchor;          /* joint whose frame holds still: the start when climbing (none, -1,
                          * when the start cannot rotate), else its parent (-1: the world) */
    int point_count;     /* pivots (by ik.h's rule) and then the end joint */
    int points[MAX_POINTS];
    int *follow;         /* per joint: -2 on the path, -1 fixed, else the joint it moves with */
    double length;       /* the path's length in the input pose, computed here */
    double *rest_rot, *rest_tr;
    double *in_rot, *in_tr, *in_pos, *in_ori;
    double *out_rot, *out_tr, *out_pos, *out_ori;
    double *work_rot, *work_pos, *work_ori;
    double *trace;       /* MAX_TRACE + 1 entries, the last never written */
} fixture;

static double *alloc_doubles(size_t count)
{
    double *p = calloc(count ? count : 1, sizeof *p);
    assert_non_null(p);
    return p;
}

static bool on_path(const fixture *f, int joint)
{
    return f->follow[joint] == -2;
}

/* Build the chain start..end of clip, check its path against `expected`
 * (NULL: no check), derive the pivots, the anchor and what follows what. */
static void fixture_open(fixture *f, const bvh_clip *clip, const char *start_name,
                         const char *end_name, const char *const *expected, const char *label)
{
    memset(f, 0, sizeof *f);
    f->clip = clip;
    snprintf(f->label, sizeof f->label, "%s", label);
    int joints = clip->joint_count;
    f->joint_count = joints;
    f->start = bvh_find_joint(clip, start_name);
    f->end = bvh_find_joint(clip, end_name);
    if (f->start < 0 || f->end < 0)
        fail_msg("%s: no joint %s or %s", label, start_name, end_name);
    bvhd_error err = {0};
    int rc = ik_chain_new(clip, f->start, f->end, &f->chain, &err);
    if (rc != 0)
        fail_msg("%s: ik_chain_new failed: %d %s", label, rc, err.message);
    f->path = ik_chain_joints(f->chain, &f->path_count);
    if (expected != NULL) {
        int n = 0;
        while (expected[n] != NULL)
            n++;
        if (f->path_count != n)
            fail_msg("%s: path has %d joints, expected %d", label, f->path_count, n);
        for (int k = 0; k < n; k++)
            if (strcmp(clip->joints[f->path[k]].name, expected[k]) != 0)
                fail_msg("%s: path joint %d is %s, expected %s", label, k,
                         clip->joints[f->path[k]].name, expected[k]);
    }
    assert_int_equal(f->path[0], f->start);
    assert_int_equal(f->path[f->path_count - 1], f->end);

    /* the path climbs while each next joint is the parent of the last */
    int n = f->path_count;
    f->turn = 0;
    while (f->turn < n - 1 && clip->joints[f->path[f->turn]].parent == f->path[f->turn + 1])
        f->turn++;
    bool climbs = f->turn > 0;
    /* a climbing path's start that cannot rotate itself (an End Site) is
     * still a pivot when the root can turn: the whole skeleton may swing
     * about it, so no frame holds still */
    int root = f->start;
    while (clip->joints[root].parent >= 0)
        root = clip->joints[root].parent;
    bool free_start = climbs && !bvh_joint_rotates_fully(&clip->joints[f->start]) &&
                      bvh_joint_rotates_fully(&clip->joints[root]);
    f->anchor = !climbs ? clip->joints[f->start].parent : free_start ? -1 : f->start;

    /* pivots: a full rotation (or the free start), not the end, not the
     * turning point of a climbing-then-descending path */
    f->point_count = 0;
    for (int k = 0; k < n - 1; k++) {
        bool middle_turn = k == f->turn && k > 0;
        if ((k == 0 && free_start) ||
            (!middle_turn && bvh_joint_rotates_fully(&clip->joints[f->path[k]]))) {
            assert_true(f->point_count < MAX_POINTS - 1);
            f->points[f->point_count++] = f->path[k];
        }
    }
    assert_int_equal(ik_chain_pivot_count(f->chain), f->point_count);
    f->points[f->point_count++] = f->end;

    f->follow = calloc((size_t)joints, sizeof *f->follow);
    assert_non_null(f->follow);
    for (int j = 0; j < joints; j++)
        f->follow[j] = -3;
    for (int k = 0; k < n; k++)
        f->follow[f->path[k]] = -2;
    for (int j = 0; j < joints; j++) {
        if (f->follow[j] == -2)
            continue;
        int a = clip->joints[j].parent;
        while (a >= 0 && f->follow[a] != -2)
            a = clip->joints[a].parent;
        f->follow[j] = a >= 0 ? a : climbs ? f->path[f->turn] : -1;
    }

    size_t r = (size_t)joints * 4, t = (size_t)joints * 3;
    f->rest_rot = alloc_doubles(r);
    f->rest_tr = alloc_doubles(t);
    for (int j = 0; j < joints; j++) {
        quat_identity(f->rest_rot + 4 * j);
        vec3_copy(f->rest_tr + 3 * j, clip->joints[j].offset);
    }
    f->in_rot = alloc_doubles(r);
    f->in_tr = alloc_doubles(t);
    f->in_pos = alloc_doubles(t);
    f->in_ori = alloc_doubles(r);
    f->out_rot = alloc_doubles(r);
    f->out_tr = alloc_doubles(t);
    f->out_pos = alloc_doubles(t);
    f->out_ori = alloc_doubles(r);
    f->work_rot = alloc_doubles(r);
    f->work_pos = alloc_doubles(t);
    f->work_ori = alloc_doubles(r);
    f->trace = alloc_doubles(MAX_TRACE + 1);
}

/* Open a chain of the shared corpus; false when the corpus is absent. */
static bool fixture_open_spec(fixture *f, const chain_spec *spec)
{
    bvh_clip *clip = shared_clip(spec->file);
    if (clip == NULL)
        return false;
    char label[128];
    snprintf(label, sizeof label, "%s %s..%s", spec->file, spec->start, spec->end);
    fixture_open(f, clip, spec->start, spec->end, spec->path, label);
    snprintf(f->label, sizeof f->label, "%.128s (%d joints)", label, f->path_count);
    return true;
}

static void fixture_close(fixture *f)
{
    ik_chain_free(f->chain);
    free(f->follow);
    free(f->rest_rot);
    free(f->rest_tr);
    free(f->in_rot);
    free(f->in_tr);
    free(f->in_pos);
    free(f->in_ori);
    free(f->out_rot);
    free(f->out_tr);
    free(f->out_pos);
    free(f->out_ori);
    free(f->work_rot);
    free(f->work_pos);
    free(f->work_ori);
    free(f->trace);
    memset(f, 0, sizeof *f);
}

/* Make (rotations, translations) the input pose; FK and the path length. */
static void fixture_set_input(fixture *f, const double *rotations, const double *translations)
{
    memcpy(f->in_rot, rotations, (size_t)f->joint_count * 4 * sizeof(double));
    memcpy(f->in_tr, translations, (size_t)f->joint_count * 3 * sizeof(double));
    fk_pose(f->clip, f->in_rot, f->in_tr, f->in_pos, f->in_ori);
    f->length = 0.0;
    for (int k = 0; k + 1 < f->path_count; k++)
        f->length += vec3_distance(f->in_pos + 3 * f->path[k], f->in_pos + 3 * f->path[k + 1]);
}

static void fixture_set_rest(fixture *f)
{
    fixture_set_input(f, f->rest_rot, f->rest_tr);
}

static void fixture_set_frame(fixture *f, int frame)
{
    /* through the scratch pose: fixture_set_input copies into in_rot / in_tr */
    assert_int_equal(bvh_clip_frame_pose(f->clip, frame, f->work_rot, f->work_pos), 0);
    fixture_set_input(f, f->work_rot, f->work_pos);
}

static void fixture_set_random_frame(fixture *f, uint64_t *rng)
{
    fixture_set_frame(f, (int)(support_random_u64(rng) % (uint64_t)f->clip->frame_count));
}

/* A reachable target: the input pose with every path joint but the end
 * given a random local rotation (Euler angles within +-range_deg), FK, and
 * the end joint's position carried into the frame that holds still in the
 * solve (the anchor's frame, at the start joint; the world when no frame
 * holds still). */
static void fixture_fk_target(fixture *f, uint64_t *rng, double range_deg, double target[3])
{
    memcpy(f->work_rot, f->in_rot, (size_t)f->joint_count * 4 * sizeof(double));
    for (int k = 0; k + 1 < f->path_count; k++)
        random_rotation(f->work_rot + 4 * f->path[k], rng, range_deg);
    fk_pose(f->clip, f->work_rot, f->in_tr, f->work_pos, f->work_ori);
    double rel[3];
    vec3_sub(rel, f->work_pos + 3 * f->end, f->work_pos + 3 * f->start);
    if (f->anchor >= 0) {
        double inv[4], carry[4];
        quat_conjugate(inv, f->work_ori + 4 * f->anchor);
        quat_mul(carry, f->in_ori + 4 * f->anchor, inv);
        quat_rotate(rel, carry, rel);
    }
    vec3_add(target, f->in_pos + 3 * f->start, rel);
}

/* ======================================================================
 * one solve and everything that must hold after it
 * ====================================================================== */

static int fixture_solve_raw(fixture *f, const ik_options *options, const double target[3],
                             ik_result *result, bvhd_error *err)
{
    for (int k = 0; k <= MAX_TRACE; k++)
        f->trace[k] = TRACE_SENTINEL;
    memset(result, 0, sizeof *result);
    result->trace = f->trace;
    return ik_solve(f->chain, options, f->in_rot, f->in_tr, target, f->out_rot, f->out_tr,
                    result, err);
}

/* Solve and check the invariants; returns result->reached. */
static bool fixture_solve(fixture *f, const ik_options *options, const double target[3],
                          ik_result *result)
{
    int max_iterations = options->max_iterations ? options->max_iterations
                                                 : IK_DEFAULT_ITERATIONS;
    assert_true(max_iterations <= MAX_TRACE);
    bvhd_error err = {0};
    int rc = fixture_solve_raw(f, options, target, result, &err);
    if (rc != 0)
        fail_msg("%s, %s: ik_solve returned %d: %s", f->label, ik_solver_name(options->solver),
                 rc, err.message);
    const char *who = ik_solver_name(options->solver);
    int joints = f->joint_count;
    if (!all_finite(f->out_rot, (size_t)joints * 4) || !all_finite(f->out_tr, (size_t)joints * 3))
        fail_msg("%s, %s: non-finite output pose", f->label, who);
    if (!isfinite(result->error))
        fail_msg("%s, %s: non-finite error", f->label, who);
    fk_pose(f->clip, f->out_rot, f->out_tr, f->out_pos, f->out_ori);

    double scale = f->length > 0.0 ? f->length : 1.0;
    double tight = 1e-9 * scale;

    /* the start and the frame it hangs on hold still */
    double moved = vec3_distance(f->out_pos + 3 * f->start, f->in_pos + 3 * f->start);
    if (!(moved <= tight))
        fail_msg("%s, %s: the start joint moved by %g (chain length %g)", f->label, who, moved,
                 f->length);
    if (f->anchor >= 0 &&
        !same_rotation(f->out_ori + 4 * f->anchor, f->in_ori + 4 * f->anchor, 1e-9))
        fail_msg("%s, %s: the frame of %s turned", f->label, who,
                 f->clip->joints[f->anchor].name);

    /* off the chain: local rotations kept (but a root under a climbing path),
     * translations of every non-root joint kept, rigid motion with the
     * joint followed */
    for (int j = 0; j < joints; j++) {
        const bvh_joint *joint = &f->clip->joints[j];
        if (joint->parent >= 0)
            for (int k = 0; k < 3; k++)
                if (f->out_tr[3 * j + k] != f->in_tr[3 * j + k])
                    fail_msg("%s, %s: local translation of %s changed", f->label, who,
                             joint->name);
        if (on_path(f, j)) {
            /* a joint that cannot rotate keeps its local rotation, on the
             * chain too (an End Site start swings with its parent) */
            if (joint->parent >= 0 && !bvh_joint_rotates_fully(joint) &&
                !same_rotation(f->out_rot + 4 * j, f->in_rot + 4 * j, 1e-12))
                fail_msg("%s, %s: %s, which cannot rotate, changed its local rotation",
                         f->label, who, joint->name);
            continue;
        }
        bool moving_root = joint->parent < 0 && f->turn > 0;
        if (!moving_root && !same_rotation(f->out_rot + 4 * j, f->in_rot + 4 * j, 1e-12))
            fail_msg("%s, %s: off-chain joint %s changed its local rotation", f->label, who,
                     joint->name);
        int a = f->follow[j];
        double expected[3];
        double q_expected[4];
        if (a < 0) {
            vec3_copy(expected, f->in_pos + 3 * j);
            quat_copy(q_expected, f->in_ori + 4 * j);
        } else {
            double inv[4], carry[4], rel[3];
            quat_conjugate(inv, f->in_ori + 4 * a);
            quat_mul(carry, f->out_ori + 4 * a, inv);
            vec3_sub(rel, f->in_pos + 3 * j, f->in_pos + 3 * a);
            quat_rotate(rel, carry, rel);
            vec3_add(expected, f->out_pos + 3 * a, rel);
            quat_mul(q_expected, carry, f->in_ori + 4 * j);
        }
        double off = vec3_distance(f->out_pos + 3 * j, expected);
        if (!(off <= tight) || !same_rotation(f->out_ori + 4 * j, q_expected, 1e-9))
            fail_msg("%s, %s: off-chain joint %s does not follow %s rigidly (off by %g)",
                     f->label, who, joint->name, a >= 0 ? f->clip->joints[a].name : "the world",
                     off);
    }

    /* error, tolerance, reached */
    double tolerance = options->tolerance > 0.0 ? options->tolerance : 1e-3 * f->length;
    assert_near(result->tolerance, tolerance, 1e-12 * scale);
    double distance = vec3_distance(f->out_pos + 3 * f->end, target);
    if (!(fabs(distance - result->error) <= tight))
        fail_msg("%s, %s: reported error %.17g, FK end joint is %.17g from the target",
                 f->label, who, result->error, distance);
    if (result->reached != (result->error <= result->tolerance))
        fail_msg("%s, %s: reached %d with error %g and tolerance %g", f->label, who,
                 result->reached, result->error, result->tolerance);

    /* the trace: exactly `iterations` entries, the last one the error */
    int iterations = result->iterations;
    if (options->solver == IK_TWO_BONE)
        assert_int_equal(iterations, 1);
    assert_true(iterations >= 0 && iterations <= max_iterations);
    if (iterations == 0)
        assert_true(result->reached);
    for (int k = 0; k < iterations; k++)
        if (!(isfinite(f->trace[k]) && f->trace[k] >= 0.0))
            fail_msg("%s, %s: trace[%d] = %g", f->label, who, k, f->trace[k]);
    for (int k = iterations; k <= MAX_TRACE; k++)
        if (f->trace[k] != TRACE_SENTINEL)
            fail_msg("%s, %s: trace[%d] written past %d iterations", f->label, who, k,
                     iterations);
    if (iterations > 0)
        assert_true(f->trace[iterations - 1] == result->error);

    /* CCD never moves the end away from the target without limits */
    if (options->solver == IK_CCD && options->limit_count == 0) {
        double previous = vec3_distance(f->in_pos + 3 * f->end, target);
        for (int k = 0; k < iterations; k++) {
            if (!(f->trace[k] <= previous + 1e-12 * scale))
                fail_msg("%s, ccd: trace rises at iteration %d: %.17g after %.17g", f->label, k,
                         f->trace[k], previous);
            previous = f->trace[k];
        }
    }
    return result->reached;
}

/* ======================================================================
 * names and argument errors (own small skeletons, no corpus needed)
 * ====================================================================== */

/* Hips (6 channels) - Thigh - Shin - Foot - Foot_end, a leg along -Y. */
static const char *const LEG =
    "HIERARCHY\n"
    "ROOT Hips\n{\n OFFSET 0 0 0\n"
    " CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
    " JOINT Thigh\n {\n  OFFSET 1 0 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n"
    "  JOINT Shin\n  {\n   OFFSET 0 -4 0\n   CHANNELS 3 Zrotation Xrotation Yrotation\n"
    "   JOINT Foot\n   {\n    OFFSET 0 -4 0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n"
    "    End Site\n    {\n     OFFSET 0 0 1\n    }\n   }\n  }\n }\n}\n"
    "ROOT Other\n{\n OFFSET 5 0 0\n CHANNELS 3 Zrotation Xrotation Yrotation\n"
    " End Site\n {\n  OFFSET 0 1 0\n }\n}\n"
    "MOTION\nFrames: 1\nFrame Time: 0.1\n"
    "0 8 0 0 0 0 0 0 0 10 0 0 0 0 0 0 0 0\n";

/* Zero-length bones: A - B at A, C one unit up, D at C, D_end at D. */
static const char *const ZERO_BONES =
    "HIERARCHY\n"
    "ROOT Base\n{\n OFFSET 0 0 0\n"
    " CHANNELS 6 Xposition Yposition Zposition Xrotation Yrotation Zrotation\n"
    " JOINT A\n {\n  OFFSET 0 1 0\n  CHANNELS 3 Xrotation Yrotation Zrotation\n"
    "  JOINT B\n  {\n   OFFSET 0 0 0\n   CHANNELS 3 Xrotation Yrotation Zrotation\n"
    "   JOINT C\n   {\n    OFFSET 0 1 0\n    CHANNELS 3 Xrotation Yrotation Zrotation\n"
    "    JOINT D\n    {\n     OFFSET 0 0 0\n     CHANNELS 3 Xrotation Yrotation Zrotation\n"
    "     End Site\n     {\n      OFFSET 0 0 0\n     }\n    }\n   }\n  }\n }\n}\n"
    "MOTION\nFrames: 1\nFrame Time: 0.1\n"
    "0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0\n";

static void test_solver_names(void **state)
{
    (void)state;
    static const char *const names[IK_SOLVER_COUNT] = {"ccd", "fabrik", "dls", "two_bone"};
    for (int s = 0; s < IK_SOLVER_COUNT; s++) {
        assert_string_equal(ik_solver_name((ik_solver)s), names[s]);
        assert_int_equal(ik_solver_parse(names[s]), s);
    }
    assert_int_equal(ik_solver_parse("jacobian"), -1);
    assert_int_equal(ik_solver_parse(""), -1);
    assert_int_equal(ik_solver_parse("CCD"), -1);
}

static void expect_chain_error(const bvh_clip *clip, int start, int end, int code)
{
    int sentinel;
    ik_chain *chain = (ik_chain *)(void *)&sentinel; /* must be reset to NULL */
    bvhd_error err = {0};
    int rc = ik_chain_new(clip, start, end, &chain, &err);
    if (rc != code)
        fail_msg("ik_chain_new(%d, %d) returned %d, expected %d", start, end, rc, code);
    assert_null(chain);
    assert_int_equal(err.code, code);
    assert_true(err.message[0] != '\0');
}

static void test_chain_argument_errors(void **state)
{
    (void)state;
    bvh_clip *clip = support_parse_text(LEG);
    int hips = bvh_find_joint(clip, "Hips"), shin = bvh_find_joint(clip, "Shin");
    int other = bvh_find_joint(clip, "Other");
    assert_true(hips >= 0 && shin >= 0 && other >= 0);
    expect_chain_error(clip, -1, shin, BVHD_E_NOT_FOUND);
    expect_chain_error(clip, hips, -1, BVHD_E_NOT_FOUND);
    expect_chain_error(clip, hips, clip->joint_count, BVHD_E_NOT_FOUND);
    expect_chain_error(clip, clip->joint_count + 7, hips, BVHD_E_NOT_FOUND);
    expect_chain_error(clip, shin, shin, BVHD_E_ARGUMENT);
    expect_chain_error(clip, hips, other, BVHD_E_ARGUMENT); /* two skeletons */
    bvh_clip_free(clip);
}

static void test_solve_argument_errors(void **state)
{
    (void)state;
    bvh_clip *clip = support_parse_text(LEG);
    fixture f;
    fixture_open(&f, clip, "Thigh", "Foot", NULL, "leg Thigh..Foot");
    fixture_set_frame(&f, 0);
    fixture four;
    fixture_open(&four, clip, "Thigh", "Foot_end", NULL, "leg Thigh..Foot_end");
    fixture_set_frame(&four, 0);
    fixture two;
    fixture_open(&two, clip, "Thigh", "Shin", NULL, "leg Thigh..Shin");
    fixture_set_frame(&two, 0);

    const double bad_targets[][3] = {
        {NAN, 0, 0}, {0, INFINITY, 0}, {0, 0, -INFINITY}, {NAN, NAN, NAN},
    };
    for (int s = 0; s < IK_SOLVER_COUNT; s++) {
        ik_options options = {.solver = (ik_solver)s};
        for (size_t t = 0; t < sizeof bad_targets / sizeof bad_targets[0]; t++) {
            ik_result result;
            bvhd_error err = {0};
            int rc = fixture_solve_raw(&f, &options, bad_targets[t], &result, &err);
            if (rc != BVHD_E_ARGUMENT)
                fail_msg("%s: non-finite target %zu gave %d", ik_solver_name(options.solver), t,
                         rc);
            assert_int_equal(err.code, BVHD_E_ARGUMENT);
        }
        /* a finite target on the same chain is fine */
        double target[3] = {1.5, 1.0, 0.5};
        ik_result result;
        fixture_solve(&f, &options, target, &result);
    }

    /* a non-finite pole, iteration counts out of range, bad numbers */
    double target[3] = {1.0, 3.0, 1.0};
    ik_result result;
    bvhd_error err = {0};
    const ik_options bad_options[] = {
        {.solver = IK_TWO_BONE, .has_pole = true, .pole = {0, NAN, 0}},
        {.solver = IK_CCD, .has_pole = true, .pole = {INFINITY, 0, 0}},
        {.solver = IK_CCD, .max_iterations = -1},
        {.solver = IK_FABRIK, .max_iterations = IK_MAX_ITERATIONS + 1},
        {.solver = IK_DLS, .damping = -0.1},
        {.solver = IK_DLS, .damping = NAN},
        {.solver = IK_CCD, .tolerance = NAN},
        {.solver = (ik_solver)IK_SOLVER_COUNT},
    };
    for (size_t o = 0; o < sizeof bad_options / sizeof bad_options[0]; o++) {
        memset(&err, 0, sizeof err);
        int rc = fixture_solve_raw(&f, &bad_options[o], target, &result, &err);
        if (rc != BVHD_E_ARGUMENT || err.code != BVHD_E_ARGUMENT)
            fail_msg("bad options %zu gave %d", o, rc);
    }
    /* NULL options are the defaults (CCD, 20 iterations) */
    memset(&err, 0, sizeof err);
    assert_int_equal(fixture_solve_raw(&f, NULL, target, &result, &err), 0);
    assert_true(result.iterations >= 1 && result.iterations <= IK_DEFAULT_ITERATIONS);

    /* two_bone wants exactly three joints */
    ik_options two_bone = {.solver = IK_TWO_BONE};
    memset(&err, 0, sizeof err);
    assert_int_equal(fixture_solve_raw(&four, &two_bone, target, &result, &err), BVHD_E_ARGUMENT);
    assert_int_equal(err.code, BVHD_E_ARGUMENT);
    assert_true(err.message[0] != '\0');
    memset(&err, 0, sizeof err);
    assert_int_equal(fixture_solve_raw(&two, &two_bone, target, &result, &err), BVHD_E_ARGUMENT);
    assert_int_equal(err.code, BVHD_E_ARGUMENT);
    /* ...and the other solvers take those chains */
    for (int s = 0; s < IK_SOLVER_COUNT; s++) {
        if (s == IK_TWO_BONE)
            continue;
        ik_options options = {.solver = (ik_solver)s};
        fixture_solve(&four, &options, target, &result);
        fixture_solve(&two, &options, target, &result);
    }

    fixture_close(&f);
    fixture_close(&four);
    fixture_close(&two);
    bvh_clip_free(clip);
}

/* ======================================================================
 * success rates on FK targets
 * ====================================================================== */

typedef struct {
    const char *label;
    double range_deg;
    bool from_frame; /* start from a random clip frame, else the rest pose */
} target_distribution;

static const target_distribution DISTRIBUTIONS[] = {
    {"rest pose, Euler +-45", 45.0, false},
    {"rest pose, Euler +-90", 90.0, false},
    {"clip frame, Euler +-45", 45.0, true},
    {"clip frame, Euler +-90", 90.0, true},
};
enum { DISTRIBUTION_COUNT = sizeof DISTRIBUTIONS / sizeof DISTRIBUTIONS[0] };

/* Set the input pose `dist` starts from (the rest pose or a random clip
 * frame) and draw a reachable target from it. */
static void fixture_draw_target(fixture *f, const target_distribution *dist, uint64_t *rng,
                                double target[3])
{
    if (dist->from_frame)
        fixture_set_random_frame(f, rng);
    else
        fixture_set_rest(f);
    fixture_fk_target(f, rng, dist->range_deg, target);
}

static const chain_spec *const SUCCESS_CHAINS[] = {
    &CHAIN_CMU01_ARM_3,        &CHAIN_CMU12_ARM_3,         &CHAIN_WALK_LEG_3,
    &CHAIN_CMU01_ARM_5,        &CHAIN_CMU01_LEG_5,         &CHAIN_WALK_LEG_5,
    &CHAIN_CMU01_SPINE_ARM_10, &CHAIN_WALK_ANKLE_WRIST_10,
};
enum { SUCCESS_CHAIN_COUNT = sizeof SUCCESS_CHAINS / sizeof SUCCESS_CHAINS[0] };

/* The bar: 99% of the targets within 100 iterations for fabrik and dls,
 * 100% in one pass for two_bone, and for ccd 99% within
 * CONVERGED_ITERATIONS. CCD converges slowly where the chain is nearly
 * straight toward the target (each sweep shrinks the error by about cos^2
 * of the angle between the last link and the pivot->target ray), so its
 * rate within 100 iterations is printed, not asserted. Measured with 4000
 * targets per distribution (rest/frame x Euler +-45/+-90), in 100:
 *   CMU LeftArm..LeftHand (01_01)       92.3 / 98.1 / 92.7 / 98.0 %
 *   CMU LeftArm..LeftHand (12_01)       95.1 / 98.7 / 94.6 / 98.8 %
 *   walking lHip..lAnkle                86.6 / 93.3 / 86.2 / 92.9 %
 *   CMU LeftShoulder..LeftFingerBase    89.0 / 98.8 / 95.3 / 99.4 %
 *   CMU LowerBack..LFingers_end         98.6 / 99.8 / 99.0 / 99.7 %
 * For every solver but two_bone the test also asserts 99% within
 * CONVERGED_ITERATIONS (the misses converge, they do not stall).
 * test_ccd_is_textbook_ccd shows that an independent textbook CCD on the
 * chain's points misses exactly the same targets, and that on two-pivot
 * chains the misses converge at exactly that cos^2 rate. */
enum { CONVERGED_ITERATIONS = 1000 };

/* The rate a solver must reach within SUCCESS_ITERATIONS; false when that
 * rate is only reported (ccd: its bar is at CONVERGED_ITERATIONS). */
static bool required_rate(ik_solver solver, double *rate_out)
{
    *rate_out = solver == IK_TWO_BONE ? 1.0 : 0.99;
    return solver != IK_CCD;
}

/* Print one failed expectation and count it, so a test reports them all
 * before failing (cmocka truncates long failure messages). */
static void report_failure(int *failures, const char *format, ...)
    __attribute__((format(printf, 2, 3)));
static void report_failure(int *failures, const char *format, ...)
{
    char line[512];
    va_list args;
    va_start(args, format);
    vsnprintf(line, sizeof line, format, args);
    va_end(args);
    print_message("FAILED: %s\n", line);
    (*failures)++;
}

static void run_success_rates(ik_solver solver, uint64_t seed)
{
    int failures = 0;
    int cells = 0;
    for (int c = 0; c < SUCCESS_CHAIN_COUNT; c++) {
        fixture f;
        if (!fixture_open_spec(&f, SUCCESS_CHAINS[c]))
            skip();
        if (solver == IK_TWO_BONE && f.path_count != 3) {
            fixture_close(&f);
            continue;
        }
        double required;
        bool asserted = required_rate(solver, &required);
        for (int d = 0; d < DISTRIBUTION_COUNT; d++) {
            const target_distribution *dist = &DISTRIBUTIONS[d];
            uint64_t rng = seed ^ ((uint64_t)(c + 1) << 32) ^ (uint64_t)(d + 1) * 0x9e3779b9u;
            int reached = 0, converged = 0;
            double worst = 0.0;
            for (int trial = 0; trial < SUCCESS_TRIALS; trial++) {
                double target[3];
                fixture_draw_target(&f, dist, &rng, target);
                ik_options options = {.solver = solver, .max_iterations = SUCCESS_ITERATIONS};
                ik_result result;
                if (fixture_solve(&f, &options, target, &result)) {
                    reached++;
                    converged++;
                    continue;
                }
                worst = fmax(worst, result.error / result.tolerance);
                if (solver == IK_TWO_BONE)
                    continue;
                options.max_iterations = CONVERGED_ITERATIONS;
                if (fixture_solve(&f, &options, target, &result))
                    converged++;
            }
            double rate = (double)reached / SUCCESS_TRIALS;
            double converged_rate = (double)converged / SUCCESS_TRIALS;
            char need[32];
            if (asserted)
                snprintf(need, sizeof need, "need %.0f%%", 100.0 * required);
            else
                snprintf(need, sizeof need, "reported only");
            print_message("%-8s %2d joints  %-60s %-22s %5.2f%% in %d iterations (%s), "
                          "%6.2f%% in %d; worst miss %.3g x tolerance\n",
                          ik_solver_name(solver), f.path_count, f.label, dist->label,
                          100.0 * rate, SUCCESS_ITERATIONS, need, 100.0 * converged_rate,
                          CONVERGED_ITERATIONS, worst);
            cells++;
            if (asserted && rate < required)
                report_failure(&failures, "%s %s, %s: %.2f%% < %.0f%% in %d iterations",
                               ik_solver_name(solver), f.label, dist->label, 100.0 * rate,
                               100.0 * required, SUCCESS_ITERATIONS);
            if (solver != IK_TWO_BONE && converged_rate < 0.99)
                report_failure(&failures, "%s %s, %s: %.2f%% < 99%% in %d iterations",
                               ik_solver_name(solver), f.label, dist->label,
                               100.0 * converged_rate, CONVERGED_ITERATIONS);
        }
        fixture_close(&f);
    }
    assert_true(cells > 0);
    if (failures > 0)
        fail_msg("%s misses its success rate in %d of %d cells (listed above)",
                 ik_solver_name(solver), failures, cells);
}

static void test_ccd_reaches_fk_targets(void **state)
{
    (void)state;
    run_success_rates(IK_CCD, UINT64_C(0x243f6a8885a308d3));
}

static void test_fabrik_reaches_fk_targets(void **state)
{
    (void)state;
    run_success_rates(IK_FABRIK, UINT64_C(0x13198a2e03707344));
}

static void test_dls_reaches_fk_targets(void **state)
{
    (void)state;
    run_success_rates(IK_DLS, UINT64_C(0xa4093822299f31d0));
}

static void test_two_bone_reaches_fk_targets(void **state)
{
    (void)state;
    run_success_rates(IK_TWO_BONE, UINT64_C(0x082efa98ec4e6c89));
}

/* ======================================================================
 * CCD against an independent textbook CCD, and its rate of convergence
 * ====================================================================== */

/* Turn point x about `pivot` by `angle` radians about the unit `axis`
 * (Rodrigues' formula). */
static void rotate_about(double x[3], const double pivot[3], const double axis[3], double angle)
{
    double v[3], kxv[3];
    vec3_sub(v, x, pivot);
    vec3_cross(kxv, axis, v);
    double kv = vec3_dot(axis, v), c = cos(angle), s = sin(angle);
    for (int k = 0; k < 3; k++)
        x[k] = pivot[k] + v[k] * c + kxv[k] * s + axis[k] * kv * (1.0 - c);
}

/* Textbook CCD on points alone: p[0..n-1] are the pivots, p[n] the end.
 * Each sweep turns everything past pivot i rigidly about it, end to base,
 * by the smallest rotation taking pivot->end onto pivot->target. Writes
 * the end's distance to the target after each sweep into trace. */
static void reference_ccd(double (*p)[3], int n, const double target[3], int sweeps,
                          double *trace)
{
    for (int s = 0; s < sweeps; s++) {
        for (int i = n - 1; i >= 0; i--) {
            double u[3], v[3], axis[3];
            vec3_sub(u, p[n], p[i]);
            vec3_sub(v, target, p[i]);
            double lu = vec3_length(u), lv = vec3_length(v);
            if (lu < 1e-12 || lv < 1e-12)
                continue;
            vec3_cross(axis, u, v);
            double sine = vec3_length(axis), cosine = vec3_dot(u, v);
            if (sine <= 1e-15 * lu * lv) {
                if (cosine > 0.0)
                    continue;
                /* opposite: any axis perpendicular to u */
                double other[3] = {1.0, 0.0, 0.0};
                if (fabs(u[0]) > 0.9 * lu)
                    other[0] = 0.0, other[1] = 1.0;
                vec3_cross(axis, u, other);
                sine = vec3_length(axis);
            }
            vec3_scale(axis, axis, 1.0 / sine);
            double angle = atan2(sine, cosine);
            for (int k = i + 1; k <= n; k++)
                rotate_about(p[k], p[i], axis, angle);
        }
        trace[s] = vec3_distance(p[n], target);
    }
}

/* Our CCD, through the skeleton, bodies and quaternions, gives the same
 * error after every iteration as reference_ccd on the chain's points, so
 * the misses that test_ccd_reaches_fk_targets allows are textbook CCD's,
 * not ours. On chains with two pivots the misses converge at the rate the
 * algorithm has there: each sweep multiplies the error by cos^2(psi), psi
 * the angle between the last link and the base->target ray. */
static void test_ccd_is_textbook_ccd(void **state)
{
    (void)state;
    enum { TARGETS = 500 };
    uint64_t rng = UINT64_C(0x452821e638d01377);
    int cells = 0;
    for (int c = 0; c < SUCCESS_CHAIN_COUNT; c++) {
        fixture f;
        if (!fixture_open_spec(&f, SUCCESS_CHAINS[c]))
            skip();
        int n = f.point_count - 1;
        double (*p)[3] = calloc((size_t)f.point_count, sizeof *p);
        double *reference = alloc_doubles(SUCCESS_ITERATIONS);
        assert_non_null(p);
        for (int d = 0; d < DISTRIBUTION_COUNT; d++) {
            const target_distribution *dist = &DISTRIBUTIONS[d];
            int ours_reached = 0, reference_reached = 0, misses = 0;
            double worst_trace = 0.0, worst_rate = 0.0;
            for (int trial = 0; trial < TARGETS; trial++) {
                double target[3];
                fixture_draw_target(&f, dist, &rng, target);
                ik_options options = {.solver = IK_CCD, .max_iterations = SUCCESS_ITERATIONS};
                ik_result result;
                bool reached = fixture_solve(&f, &options, target, &result);
                ours_reached += reached;
                for (int k = 0; k < f.point_count; k++)
                    vec3_copy(p[k], f.in_pos + 3 * f.points[k]);
                reference_ccd(p, n, target, SUCCESS_ITERATIONS, reference);
                int reference_iterations = SUCCESS_ITERATIONS;
                for (int k = 0; k < SUCCESS_ITERATIONS; k++)
                    if (reference[k] <= result.tolerance) {
                        reference_iterations = k + 1;
                        reference_reached++;
                        break;
                    }
                for (int k = 0; k < result.iterations; k++)
                    worst_trace = fmax(worst_trace, fabs(f.trace[k] - reference[k]) / f.length);
                if (reference_iterations < SUCCESS_ITERATIONS)
                    continue;
                misses++;
                if (n != 2)
                    continue;
                double last[3], ray[3];
                vec3_sub(last, p[2], p[1]);
                vec3_sub(ray, target, p[0]);
                double cos_psi = vec3_dot(last, ray) / (vec3_length(last) * vec3_length(ray));
                double rate = reference[SUCCESS_ITERATIONS - 1] / reference[SUCCESS_ITERATIONS - 2];
                worst_rate = fmax(worst_rate, fabs(rate - cos_psi * cos_psi));
            }
            char rate_note[64] = "";
            if (n == 2 && misses > 0)
                snprintf(rate_note, sizeof rate_note, ", converging within %.2g of cos^2 psi",
                         worst_rate);
            print_message("ccd vs textbook %-60s %-22s reached %d / %d of %d, trace differs by "
                          "<= %.2g x length; %d misses%s\n",
                          f.label, dist->label, ours_reached, reference_reached, TARGETS,
                          worst_trace, misses, rate_note);
            cells++;
            if (worst_trace > 1e-9)
                fail_msg("%s, %s: ccd's trace is %g x length from textbook CCD's", f.label,
                         dist->label, worst_trace);
            if (ours_reached != reference_reached)
                fail_msg("%s, %s: ccd reached %d targets, textbook CCD %d", f.label,
                         dist->label, ours_reached, reference_reached);
            if (worst_rate > 1e-3)
                fail_msg("%s, %s: a miss converges at a rate %g from cos^2 psi", f.label,
                         dist->label, worst_rate);
        }
        free(reference);
        free(p);
        fixture_close(&f);
    }
    assert_true(cells > 0);
}

/* ======================================================================
 * the fixed start, chains through the root, off-chain joints
 * ====================================================================== */

/* The planted foot reaching with the hand: the root's position and
 * rotation change, the toe end and the toe's frame do not (checked in
 * fixture_solve with every other invariant). */
static void test_chain_through_root_keeps_start_planted(void **state)
{
    (void)state;
    const chain_spec *const specs[] = {&CHAIN_WALK_TOE_WRIST_13, &CHAIN_WALK_ANKLE_WRIST_10,
                                       &CHAIN_CMU01_HAND_HAND_9};
    uint64_t rng = UINT64_C(0x452821e638d01377);
    for (size_t c = 0; c < sizeof specs / sizeof specs[0]; c++) {
        fixture f;
        if (!fixture_open_spec(&f, specs[c]))
            skip();
        assert_true(f.turn > 0); /* these paths climb */
        int root = 0;
        while (f.clip->joints[root].parent >= 0)
            root = f.clip->joints[root].parent;
        int moved_roots = 0, solves = 0;
        for (int solver = 0; solver < IK_SOLVER_COUNT; solver++) {
            if (solver == IK_TWO_BONE)
                continue;
            for (int trial = 0; trial < 20; trial++) {
                if (trial % 2)
                    fixture_set_random_frame(&f, &rng);
                else
                    fixture_set_rest(&f);
                double target[3];
                fixture_fk_target(&f, &rng, 60.0, target);
                ik_options options = {.solver = (ik_solver)solver, .max_iterations = 100};
                ik_result result;
                fixture_solve(&f, &options, target, &result);
                solves++;
                double root_moved = vec3_distance(f.out_pos + 3 * root, f.in_pos + 3 * root);
                bool root_turned = !same_rotation(f.out_rot + 4 * root, f.in_rot + 4 * root, 1e-6);
                if (root_moved > 1e-6 * f.length && root_turned)
                    moved_roots++;
            }
        }
        /* a chain through (or climbing above) the root carries it along */
        if (moved_roots != solves)
            fail_msg("%s: the root moved and turned in only %d of %d solves", f.label,
                     moved_roots, solves);
        fixture_close(&f);
    }
}

/* A chain that only descends leaves everything above and beside it alone,
 * and whatever hangs on a chain joint (fingers, thumb) rides along. */
static void test_descending_chain_moves_only_its_subtree(void **state)
{
    (void)state;
    fixture f;
    if (!fixture_open_spec(&f, &CHAIN_CMU01_SPINE_ARM_10))
        skip();
    int thumb = bvh_find_joint(f.clip, "LThumb"), head = bvh_find_joint(f.clip, "Head");
    int right_hand = bvh_find_joint(f.clip, "RightHand");
    int hips = bvh_find_joint(f.clip, "Hips");
    assert_true(thumb >= 0 && head >= 0 && right_hand >= 0 && hips >= 0);
    /* followers the rule gives, spelled out for this skeleton */
    assert_int_equal(f.follow[thumb], bvh_find_joint(f.clip, "LeftHand"));
    assert_int_equal(f.follow[head], bvh_find_joint(f.clip, "Spine1"));
    assert_int_equal(f.follow[right_hand], bvh_find_joint(f.clip, "Spine1"));
    assert_int_equal(f.follow[hips], -1);
    uint64_t rng = UINT64_C(0xbe5466cf34e90c6c);
    for (int solver = 0; solver < IK_SOLVER_COUNT; solver++) {
        if (solver == IK_TWO_BONE)
            continue;
        for (int trial = 0; trial < 10; trial++) {
            fixture_set_random_frame(&f, &rng);
            double target[3];
            fixture_fk_target(&f, &rng, 60.0, target);
            ik_options options = {.solver = (ik_solver)solver, .max_iterations = 100};
            ik_result result;
            fixture_solve(&f, &options, target, &result);
            /* the head moves with the spine, which the chain bends */
            assert_true(vec3_distance(f.out_pos + 3 * head, f.in_pos + 3 * head) > 0.0);
            for (int k = 0; k < 3; k++)
                assert_true(f.out_pos[3 * hips + k] == f.in_pos[3 * hips + k]);
        }
    }
    fixture_close(&f);
}

/* ======================================================================
 * unreachable targets
 * ====================================================================== */

/* Largest angle (degrees) of a pivot or the end off the ray from the first
 * pivot toward the target. */
static double straightness_deg(const fixture *f, const double target[3])
{
    const double *base = f->out_pos + 3 * f->points[0];
    double ray[3];
    vec3_sub(ray, target, base);
    double worst = 0.0;
    for (int i = 1; i < f->point_count; i++) {
        double arm[3];
        vec3_sub(arm, f->out_pos + 3 * f->points[i], base);
        if (vec3_length(arm) < 1e-9 * f->length)
            continue; /* a pivot on the base (zero-length link) has no direction */
        worst = fmax(worst, angle_between_deg(arm, ray));
    }
    return worst;
}

/* The pivot-to-pivot distances of the input pose (each is rigid). */
static double straight_reach(const fixture *f)
{
    double reach = 0.0;
    for (int i = 0; i + 1 < f->point_count; i++)
        reach += vec3_distance(f->in_pos + 3 * f->points[i], f->in_pos + 3 * f->points[i + 1]);
    return reach;
}

typedef struct {
    ik_solver solver;
    double damping;    /* 0: the default */
    int iterations;
    double allowed_deg;
} unreachable_case;

/* Degrees off the line allowed, measured with 20 targets on each chain:
 * FABRIK puts the chain on the line directly (worst ~1e-13); two_bone too,
 * but through sin = sqrt(1 - cos^2) of a cosine within 1e-16 of -1, which
 * leaves a bend of ~1e-8 rad (worst 7e-7 deg);
 * CCD and DLS get there iteratively and stop when an iteration no longer
 * changes the error (1e-14 x chain length): measured worst 7.7e-5 deg (CCD)
 * and 4.2e-4 deg (DLS, either damping) off the line, with the error within
 * 2e-11 x length of the straight chain's. (Before the stall stop they ran
 * all 1000 iterations and came within 2e-6 deg; before DLS's step control
 * it oscillated and never settled.) Since the End Site start of
 * lToeJoint_end..lWrist_end is a pivot, its first arm (to lToeJoint) is
 * 0.061 of a 2.18 chain, and DLS (damping 0.5) leaves that short arm up to
 * 1.14e-3 deg off the line, its end 1.2e-6 off it; hence 2e-3 for DLS. */
static const unreachable_case UNREACHABLE_CASES[] = {
    {IK_CCD, 0.0, 1000, 1e-3},
    {IK_FABRIK, 0.0, 100, 1e-9},
    {IK_DLS, 0.0, 1000, 2e-3},
    {IK_DLS, 0.5, 1000, 2e-3},
    {IK_TWO_BONE, 0.0, 1, 1e-5},
};
enum { UNREACHABLE_CASE_COUNT = sizeof UNREACHABLE_CASES / sizeof UNREACHABLE_CASES[0] };

static void test_unreachable_target_straightens_chain(void **state)
{
    (void)state;
    const chain_spec *const specs[] = {
        &CHAIN_CMU01_ARM_3, &CHAIN_WALK_LEG_3, &CHAIN_CMU01_ARM_5, &CHAIN_CMU01_LEG_5,
        &CHAIN_WALK_LEG_5, &CHAIN_CMU01_SPINE_ARM_10, &CHAIN_WALK_ANKLE_WRIST_10,
        &CHAIN_WALK_TOE_WRIST_13,
    };
    int failures = 0;
    for (int u = 0; u < UNREACHABLE_CASE_COUNT; u++) {
        const unreachable_case *uc = &UNREACHABLE_CASES[u];
        for (size_t c = 0; c < sizeof specs / sizeof specs[0]; c++) {
            fixture f;
            if (!fixture_open_spec(&f, specs[c]))
                skip();
            if (uc->solver == IK_TWO_BONE && f.path_count != 3) {
                fixture_close(&f);
                continue;
            }
            uint64_t rng = UINT64_C(0x3f84d5b5b5470917) + c;
            double worst_deg = 0.0, worst_gap = 0.0;
            for (int trial = 0; trial < 20; trial++) {
                if (trial % 2)
                    fixture_set_random_frame(&f, &rng);
                else
                    fixture_set_rest(&f);
                double direction[3], target[3];
                random_direction(direction, &rng);
                vec3_scale(direction, direction, 3.0 * f.length);
                vec3_add(target, f.in_pos + 3 * f.points[0], direction);
                ik_options options = {.solver = uc->solver, .max_iterations = uc->iterations,
                                      .damping = uc->damping};
                ik_result result;
                if (fixture_solve(&f, &options, target, &result))
                    fail_msg("%s, %s: reached a target 3 chain lengths away", f.label,
                             ik_solver_name(uc->solver));
                worst_deg = fmax(worst_deg, straightness_deg(&f, target));
                /* a straight chain's end is as close as the chain allows */
                double best = vec3_distance(target, f.in_pos + 3 * f.points[0]) - straight_reach(&f);
                worst_gap = fmax(worst_gap, fabs(result.error - best) / f.length);
            }
            /* the end's excess distance of a chain bent by angle a at most */
            double allowed_gap = 1.0 - cos(uc->allowed_deg * BVHD_DEG_TO_RAD) + 1e-12;
            print_message("unreachable, %-8s damping %.2f, %4d iterations, %-60s worst %.3g deg "
                          "off the line (allowed %g), error %.3g x length above straight\n",
                          ik_solver_name(uc->solver), uc->damping, uc->iterations, f.label,
                          worst_deg, uc->allowed_deg, worst_gap);
            if (!(worst_deg <= uc->allowed_deg) || !(worst_gap <= allowed_gap))
                report_failure(&failures, "%s (damping %g, %d iterations) on %s: chain up to "
                               "%.3g deg off the line to an unreachable target (allowed %g), "
                               "error %.3g x length above the straight chain's",
                               ik_solver_name(uc->solver), uc->damping, uc->iterations, f.label,
                               worst_deg, uc->allowed_deg, worst_gap);
            fixture_close(&f);
        }
    }
    if (failures > 0)
        fail_msg("%d solver/chain cases do not straighten toward unreachable targets "
                 "(listed above)", failures);
}

/* ======================================================================
 * unreachable targets against a numerical optimum
 * ====================================================================== */

/* The test's own minimiser of F(θ) = ½‖f(θ) − x′‖², independent of the
 * solvers: θ holds a rotation vector (radians, in the parent's frame) for
 * each joint on the path that has a full rotation, but the end; when the
 * path climbs, also for the root (its rotation turns the whole skeleton,
 * which a planted start then carries along). f(θ) is FK of the input pose
 * with those local rotations turned by exp(θ_j); when the path climbs, the
 * skeleton is then moved so the start is back where it was:
 *     f(θ) = FK_end(θ) − FK_start(θ) + FK_start(0).
 * The gradient comes from central differences of F, the minimum from BFGS
 * with a backtracking (Armijo) line search. */
typedef struct {
    const bvh_clip *clip;
    int start, end;
    bool climbs;
    int dof_count;
    int dof_joint[MAX_POINTS];
    const double *rot0, *tr; /* the input pose */
    double *rot, *pos, *ori; /* scratch */
    double start0[3];
    double target[3];
} optimum_problem;

static double optimum_objective(optimum_problem *op, const double *theta)
{
    int joints = op->clip->joint_count;
    memcpy(op->rot, op->rot0, (size_t)joints * 4 * sizeof(double));
    for (int d = 0; d < op->dof_count; d++) {
        const double *w = theta + 3 * d;
        double angle = vec3_length(w), turn[4];
        if (angle > 0.0) {
            double axis[3];
            vec3_scale(axis, w, 1.0 / angle);
            quat_from_axis_angle(turn, axis, angle);
        } else {
            quat_identity(turn);
        }
        double *q = op->rot + 4 * op->dof_joint[d];
        quat_mul(q, turn, q);
    }
    fk_pose(op->clip, op->rot, op->tr, op->pos, op->ori);
    double end[3];
    vec3_copy(end, op->pos + 3 * op->end);
    if (op->climbs) {
        vec3_sub(end, end, op->pos + 3 * op->start);
        vec3_add(end, end, op->start0);
    }
    double r[3];
    vec3_sub(r, end, op->target);
    return 0.5 * vec3_dot(r, r);
}

static void optimum_gradient(optimum_problem *op, double *theta, double *gradient)
{
    const double h = 1e-5;
    for (int k = 0; k < 3 * op->dof_count; k++) {
        double keep = theta[k];
        theta[k] = keep + h;
        double plus = optimum_objective(op, theta);
        theta[k] = keep - h;
        double minus = optimum_objective(op, theta);
        theta[k] = keep;
        gradient[k] = (plus - minus) / (2.0 * h);
    }
}

/* The least distance from the end to `target` over the problem's
 * rotations, starting from the input pose (rotations, translations). */
static double numerical_optimum(const bvh_clip *clip, int start, int end, const double *rotations,
                                const double *translations, const double target[3])
{
    int joints = clip->joint_count;
    optimum_problem op = {.clip = clip, .start = start, .end = end, .rot0 = rotations,
                          .tr = translations};
    op.rot = alloc_doubles((size_t)joints * 4);
    op.pos = alloc_doubles((size_t)joints * 3);
    op.ori = alloc_doubles((size_t)joints * 4);
    vec3_copy(op.target, target);
    /* the path: climb from the start until an ancestor of the end */
    bool *above_end = calloc((size_t)joints, sizeof *above_end);
    assert_non_null(above_end);
    for (int a = end; a >= 0; a = clip->joints[a].parent)
        above_end[a] = true;
    int root = start;
    while (clip->joints[root].parent >= 0)
        root = clip->joints[root].parent;
    op.climbs = !above_end[start];
    int turn = start;
    for (; !above_end[turn]; turn = clip->joints[turn].parent)
        if (bvh_joint_rotates_fully(&clip->joints[turn]))
            op.dof_joint[op.dof_count++] = turn;
    for (int a = end; a != turn; a = clip->joints[a].parent)
        if (a != end && bvh_joint_rotates_fully(&clip->joints[a]))
            op.dof_joint[op.dof_count++] = a;
    if (turn != end && bvh_joint_rotates_fully(&clip->joints[turn]))
        op.dof_joint[op.dof_count++] = turn;
    bool root_listed = false;
    for (int d = 0; d < op.dof_count; d++)
        root_listed |= op.dof_joint[d] == root;
    if (op.climbs && !root_listed && bvh_joint_rotates_fully(&clip->joints[root]))
        op.dof_joint[op.dof_count++] = root;
    assert_true(op.dof_count > 0 && op.dof_count <= MAX_POINTS);
    free(above_end);

    int n = 3 * op.dof_count;
    double *theta = alloc_doubles((size_t)n), *g = alloc_doubles((size_t)n);
    double *trial = alloc_doubles((size_t)n), *g_trial = alloc_doubles((size_t)n);
    double *dir = alloc_doubles((size_t)n), *s = alloc_doubles((size_t)n);
    double *y = alloc_doubles((size_t)n), *hy = alloc_doubles((size_t)n);
    double *h_inv = alloc_doubles((size_t)n * (size_t)n);
    fk_pose(clip, rotations, translations, op.pos, op.ori);
    vec3_copy(op.start0, op.pos + 3 * start);

    double value = optimum_objective(&op, theta);
    optimum_gradient(&op, theta, g);
    bool reset = true;
    for (int iteration = 0; iteration < 2000; iteration++) {
        double g_norm = 0.0;
        for (int k = 0; k < n; k++)
            g_norm += g[k] * g[k];
        g_norm = sqrt(g_norm);
        if (g_norm <= 1e-13 * (1.0 + value))
            break;
        if (reset) {
            /* steepest descent, a first step of 0.1 rad */
            for (int k = 0; k < n * n; k++)
                h_inv[k] = 0.0;
            for (int k = 0; k < n; k++)
                h_inv[k * n + k] = 0.1 / g_norm;
        }
        double slope = 0.0;
        for (int r = 0; r < n; r++) {
            dir[r] = 0.0;
            for (int c = 0; c < n; c++)
                dir[r] -= h_inv[r * n + c] * g[c];
            slope += dir[r] * g[r];
        }
        if (!(slope < 0.0)) {
            if (reset)
                break;
            reset = true;
            continue;
        }
        double step = 1.0, trial_value = value;
        bool accepted = false;
        for (int halving = 0; halving < 60; halving++, step *= 0.5) {
            for (int k = 0; k < n; k++)
                trial[k] = theta[k] + step * dir[k];
            trial_value = optimum_objective(&op, trial);
            if (trial_value <= value + 1e-4 * step * slope) {
                accepted = true;
                break;
            }
        }
        if (!accepted) {
            if (reset)
                break; /* no descent left at double precision */
            reset = true;
            continue;
        }
        optimum_gradient(&op, trial, g_trial);
        double ys = 0.0, yy = 0.0;
        for (int k = 0; k < n; k++) {
            s[k] = trial[k] - theta[k];
            y[k] = g_trial[k] - g[k];
            ys += y[k] * s[k];
            yy += y[k] * y[k];
        }
        bool stalled = value - trial_value <= 1e-15 * value;
        memcpy(theta, trial, (size_t)n * sizeof *theta);
        memcpy(g, g_trial, (size_t)n * sizeof *g);
        value = trial_value;
        if (ys > 1e-12 * sqrt(yy) * sqrt(ys > 0.0 ? ys : 0.0) && ys > 0.0) {
            if (reset) {
                /* scale the first Hessian guess by the measured curvature */
                for (int k = 0; k < n * n; k++)
                    h_inv[k] = 0.0;
                for (int k = 0; k < n; k++)
                    h_inv[k * n + k] = ys / yy;
            }
            /* inverse BFGS update: H += (1 + yHy/ys) ss/ys − (Hy s + s Hy)/ys */
            double yhy = 0.0;
            for (int r = 0; r < n; r++) {
                hy[r] = 0.0;
                for (int c = 0; c < n; c++)
                    hy[r] += h_inv[r * n + c] * y[c];
                yhy += y[r] * hy[r];
            }
            for (int r = 0; r < n; r++)
                for (int c = 0; c < n; c++)
                    h_inv[r * n + c] += (1.0 + yhy / ys) * s[r] * s[c] / ys -
                                        (hy[r] * s[c] + s[r] * hy[c]) / ys;
            reset = false;
        } else {
            reset = true;
        }
        if (stalled && reset)
            break;
    }
    free(theta); free(g); free(trial); free(g_trial); free(dir); free(s); free(y); free(hy);
    free(h_inv);
    free(op.rot); free(op.pos); free(op.ori);
    return sqrt(2.0 * value);
}

/* A skeleton of the test's own for chains that start at an End Site or at
 * a joint that cannot rotate fully: two legs on a root; the right foot is
 * a hinge (one rotation channel). */
static const char *const TWO_LEGS =
    "HIERARCHY\n"
    "ROOT Hips\n{\n OFFSET 0 0 0\n"
    " CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
    " JOINT LThigh\n {\n  OFFSET 1 0 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n"
    "  JOINT LShin\n  {\n   OFFSET 0 -4 0\n   CHANNELS 3 Zrotation Xrotation Yrotation\n"
    "   JOINT LFoot\n   {\n    OFFSET 0 -4 0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n"
    "    End Site\n    {\n     OFFSET 0 -1 2\n    }\n   }\n  }\n }\n"
    " JOINT RThigh\n {\n  OFFSET -1 0 0\n  CHANNELS 3 Xrotation Yrotation Zrotation\n"
    "  JOINT RShin\n  {\n   OFFSET 0 -4 0\n   CHANNELS 3 Xrotation Yrotation Zrotation\n"
    "   JOINT RFoot\n   {\n    OFFSET 0 -4 0.5\n    CHANNELS 1 Xrotation\n"
    "    End Site\n    {\n     OFFSET 0 -0.5 1.5\n    }\n   }\n  }\n }\n}\n"
    "MOTION\nFrames: 1\nFrame Time: 0.1\n"
    "0 8 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0\n";

typedef struct {
    const char *file; /* NULL: TWO_LEGS */
    const char *start, *end;
} optimum_chain;

static const optimum_chain OPTIMUM_CHAINS[] = {
    /* the reported End Site starts */
    {"comp3360_2024_motion_walking.bvh", "lToeJoint_end", "lKnee"},
    {"comp3360_2024_motion_walking.bvh", "lToeJoint_end", "lHip"},
    {"comp3360_2024_motion_walking.bvh", "lToeJoint_end", "lWrist_end"},
    {"comp3360_2024_motion_walking.bvh", "lWrist_end", "lShoulder"},
    {"cmu_cgspeed_12_01_walk.bvh", "LeftToeBase_end", "RightHandIndex1_end"},
    /* chains from a joint, which were right */
    {"comp3360_2024_motion_walking.bvh", "lAnkle", "lHip"},
    {"comp3360_2024_motion_walking.bvh", "lWrist", "lTorso_Clavicle"},
    {"comp3360_2024_motion_walking.bvh", "lAnkle", "lWrist_end"},
    /* synthetic: End Site starts climbing to a joint, to the root, through
     * the root; a hinge (one channel) start; a descending chain */
    {NULL, "LFoot_end", "LThigh"},
    {NULL, "LFoot_end", "LShin"}, /* two links, two pivots: two_bone too */
    {NULL, "LFoot_end", "Hips"},
    {NULL, "LFoot_end", "RFoot_end"},
    {NULL, "RFoot", "LFoot_end"},
    {NULL, "RFoot_end", "RThigh"},
    {NULL, "Hips", "LFoot_end"},
};
enum { OPTIMUM_CHAIN_COUNT = sizeof OPTIMUM_CHAINS / sizeof OPTIMUM_CHAINS[0] };

/* A target three chain lengths from the start is out of reach: with
 * enough iterations ccd and fabrik (and two_bone, on a chain of two links
 * and two pivots) end as close to it as the chain's rotations allow, within
 * 1e-3 x the chain length of the numerical optimum. (An End Site start cannot turn, but its parent can, and on a
 * climbing path that turns the first link about the start.) */
static void test_unreachable_target_matches_numerical_optimum(void **state)
{
    (void)state;
    enum { POSES = 3 };
    static const ik_solver solvers[] = {IK_CCD, IK_FABRIK, IK_TWO_BONE};
    enum { SOLVERS = sizeof solvers / sizeof solvers[0] };
    bvh_clip *two_legs = support_parse_text(TWO_LEGS);
    int failures = 0;
    for (int c = 0; c < OPTIMUM_CHAIN_COUNT; c++) {
        const optimum_chain *oc = &OPTIMUM_CHAINS[c];
        bvh_clip *clip = two_legs;
        if (oc->file != NULL && (clip = shared_clip(oc->file)) == NULL) {
            bvh_clip_free(two_legs);
            skip();
        }
        int start = bvh_find_joint(clip, oc->start), end = bvh_find_joint(clip, oc->end);
        if (start < 0 || end < 0)
            fail_msg("no joint %s or %s in %s", oc->start, oc->end, oc->file);
        ik_chain *chain = NULL;
        bvhd_error err = {0};
        if (ik_chain_new(clip, start, end, &chain, &err) != 0)
            fail_msg("%s..%s: %s", oc->start, oc->end, err.message);
        int joints = clip->joint_count;
        double *rot = alloc_doubles((size_t)joints * 4), *tr = alloc_doubles((size_t)joints * 3);
        double *out_rot = alloc_doubles((size_t)joints * 4);
        double *out_tr = alloc_doubles((size_t)joints * 3);
        double *pos = alloc_doubles((size_t)joints * 3), *ori = alloc_doubles((size_t)joints * 4);
        uint64_t rng = UINT64_C(0x9216d5d98979fb1b) + (uint64_t)c;
        int path_count;
        const int *path = ik_chain_joints(chain, &path_count);
        bool two_bone = path_count == 3 && ik_chain_pivot_count(chain) == 2;
        double worst[SOLVERS] = {0}, first[SOLVERS] = {0}, first_optimum = 0.0;
        for (int pose = 0; pose < POSES; pose++) {
            /* a clip frame, or for TWO_LEGS random local rotations */
            int frame = (int)((uint64_t)pose * (uint64_t)clip->frame_count / POSES);
            assert_int_equal(bvh_clip_frame_pose(clip, frame, rot, tr), 0);
            if (oc->file == NULL)
                for (int j = 0; j < joints; j++)
                    if (bvh_joint_rotates_fully(&clip->joints[j]))
                        random_rotation(rot + 4 * j, &rng, 60.0);
            fk_pose(clip, rot, tr, pos, ori);
            double length = 0.0;
            for (int k = 0; k + 1 < path_count; k++)
                length += vec3_distance(pos + 3 * path[k], pos + 3 * path[k + 1]);
            double direction[3], target[3];
            random_direction(direction, &rng);
            vec3_scale(direction, direction, 3.0 * length);
            vec3_add(target, pos + 3 * start, direction);
            double optimum = numerical_optimum(clip, start, end, rot, tr, target);
            if (pose == 0)
                first_optimum = optimum / length;
            for (int s = 0; s < SOLVERS; s++) {
                if (solvers[s] == IK_TWO_BONE && !two_bone)
                    continue;
                ik_options options = {.solver = solvers[s], .max_iterations = 1000};
                ik_result result = {0};
                int rc = ik_solve(chain, &options, rot, tr, target, out_rot, out_tr, &result,
                                  &err);
                if (rc != 0)
                    fail_msg("%s..%s, %s: %s", oc->start, oc->end, ik_solver_name(solvers[s]),
                             err.message);
                /* the solver's own error is FK's (checked elsewhere); use FK here */
                fk_pose(clip, out_rot, out_tr, pos, ori);
                double error = vec3_distance(pos + 3 * end, target);
                if (pose == 0)
                    first[s] = error / length;
                worst[s] = fmax(worst[s], fabs(error - optimum) / length);
            }
        }
        char two_bone_note[64] = "";
        if (two_bone)
            snprintf(two_bone_note, sizeof two_bone_note, "; two_bone %.4f L, gap %.2g L",
                     first[2], worst[2]);
        print_message("unreachable vs optimum %-34s %-20s..%-20s first pose: optimum %.4f L, "
                      "ccd %.4f L, fabrik %.4f L; worst gap ccd %.2g L, fabrik %.2g L%s\n",
                      oc->file ? oc->file : "(two legs)", oc->start, oc->end, first_optimum,
                      first[0], first[1], worst[0], worst[1], two_bone_note);
        for (int s = 0; s < SOLVERS; s++)
            if (!(worst[s] <= 1e-3))
                report_failure(&failures, "%s %s..%s: %s ends up to %.4g L from the numerical "
                               "optimum (allowed 1e-3 L)", oc->file ? oc->file : "two legs",
                               oc->start, oc->end, ik_solver_name(solvers[s]), worst[s]);
        free(rot); free(tr); free(out_rot); free(out_tr); free(pos); free(ori);
        ik_chain_free(chain);
    }
    bvh_clip_free(two_legs);
    if (failures > 0)
        fail_msg("%d chain/solver cases miss the numerical optimum (listed above)", failures);
}

/* ======================================================================
 * degenerate input: target at the base, zero-length bones, straight chains
 * ====================================================================== */

/* Solve toward each target with every solver that takes the chain; all
 * invariants hold and nothing is NaN (fixture_solve checks both). */
static void solve_all(fixture *f, const double (*targets)[3], int target_count)
{
    for (int solver = 0; solver < IK_SOLVER_COUNT; solver++) {
        if (solver == IK_TWO_BONE && (f->path_count != 3 || f->point_count != 3))
            continue;
        for (int t = 0; t < target_count; t++) {
            for (int iterations = 1; iterations <= 100; iterations *= 100) {
                ik_options options = {.solver = (ik_solver)solver, .max_iterations = iterations};
                ik_result result;
                fixture_solve(f, &options, targets[t], &result);
            }
        }
    }
}

static void test_target_at_base_and_zero_length_bones(void **state)
{
    (void)state;
    bvh_clip *clip = support_parse_text(ZERO_BONES);
    static const struct {
        const char *start, *end;
    } chains[] = {{"A", "D_end"}, {"A", "C"}, {"B", "D"}, {"C", "D_end"}, {"Base", "D_end"}};
    for (size_t c = 0; c < sizeof chains / sizeof chains[0]; c++) {
        fixture f;
        fixture_open(&f, clip, chains[c].start, chains[c].end, NULL, chains[c].end);
        fixture_set_frame(&f, 0);
        double targets[8][3] = {{0, 0, 0}, {0, 5, 0}, {1, 1, 1}, {100, 0, 0}, {0, 2, 0.5}};
        int count = 5;
        vec3_copy(targets[count++], f.in_pos + 3 * f.start);
        vec3_copy(targets[count++], f.in_pos + 3 * f.end);
        vec3_copy(targets[count++], f.in_pos + 3 * bvh_find_joint(clip, "C"));
        solve_all(&f, (const double(*)[3])targets, count);
        fixture_close(&f);
    }
    bvh_clip_free(clip);

    /* the real thing: CMU joints that sit on their parents (LeftFingerBase
     * on LeftHand, LeftShoulder on Spine1, LowerBack on Hips) */
    const chain_spec *const specs[] = {&CHAIN_CMU01_ARM_5, &CHAIN_CMU01_SPINE_ARM_10,
                                       &CHAIN_WALK_TOE_WRIST_13, &CHAIN_CMU01_HAND_HAND_9,
                                       &CHAIN_CMU01_ARM_3, &CHAIN_WALK_LEG_3};
    for (size_t c = 0; c < sizeof specs / sizeof specs[0]; c++) {
        fixture f;
        if (!fixture_open_spec(&f, specs[c]))
            skip();
        for (int pose = 0; pose < 2; pose++) {
            if (pose == 0)
                fixture_set_rest(&f);
            else
                fixture_set_frame(&f, f.clip->frame_count / 2);
            double targets[3][3];
            vec3_copy(targets[0], f.in_pos + 3 * f.start);     /* at the base */
            vec3_copy(targets[1], f.in_pos + 3 * f.points[0]); /* at the first pivot */
            vec3_copy(targets[2], f.in_pos + 3 * f.points[1]); /* at the second */
            solve_all(&f, (const double(*)[3])targets, 3);
        }
        fixture_close(&f);
    }
}

/* The rest pose's arm is a straight line (T-pose): targets on that line,
 * inside and beyond reach, and off it. */
static void test_straight_chain(void **state)
{
    (void)state;
    const chain_spec *const specs[] = {&CHAIN_CMU01_ARM_3, &CHAIN_CMU12_ARM_3, &CHAIN_CMU01_ARM_5};
    for (size_t c = 0; c < sizeof specs / sizeof specs[0]; c++) {
        fixture f;
        if (!fixture_open_spec(&f, specs[c]))
            skip();
        fixture_set_rest(&f);
        /* precondition: LeftArm, LeftForeArm, LeftHand on one line */
        const double *shoulder = f.in_pos + 3 * bvh_find_joint(f.clip, "LeftArm");
        double upper[3], lower[3];
        vec3_sub(upper, f.in_pos + 3 * bvh_find_joint(f.clip, "LeftForeArm"), shoulder);
        vec3_sub(lower, f.in_pos + 3 * bvh_find_joint(f.clip, "LeftHand"),
                 f.in_pos + 3 * bvh_find_joint(f.clip, "LeftForeArm"));
        assert_true(angle_between_deg(upper, lower) < 1e-9);
        double axis[3];
        vec3_scale(axis, upper, 1.0 / vec3_length(upper));
        double arm = vec3_distance(f.in_pos + 3 * f.end, shoulder);
        double targets[6][3];
        double along[] = {0.5, 0.999, 1.0, 2.0, -0.5};
        for (int t = 0; t < 5; t++) {
            vec3_scale(targets[t], axis, along[t] * arm);
            vec3_add(targets[t], targets[t], shoulder);
        }
        /* off the line, within reach: 0.7 along, 0.3 across */
        double across[3], up[3] = {0.0, 1.0, 0.0};
        vec3_cross(across, axis, up);
        vec3_scale(across, across, 0.3 * arm / vec3_length(across));
        vec3_scale(targets[5], axis, 0.7 * arm);
        vec3_add(targets[5], targets[5], across);
        vec3_add(targets[5], targets[5], shoulder);
        solve_all(&f, (const double(*)[3])targets, 6);

        /* two_bone bends a straight arm for targets on its line, even behind
         * the shoulder, and reaches every target within reach */
        if (f.path_count == 3) {
            ik_options options = {.solver = IK_TWO_BONE};
            ik_result result;
            for (int t = 0; t < 6; t++) {
                if (t == 3)
                    continue; /* twice the arm's length */
                if (!fixture_solve(&f, &options, targets[t], &result))
                    fail_msg("%s: two_bone misses straight-arm target %d (error %g)", f.label,
                             t, result.error);
            }
        }
        fixture_close(&f);
    }
}

/* ======================================================================
 * the solved pose through BVH text and back
 * ====================================================================== */

static void test_solved_pose_survives_bvh_round_trip(void **state)
{
    (void)state;
    const chain_spec *const specs[] = {&CHAIN_CMU01_ARM_3, &CHAIN_WALK_LEG_3,
                                       &CHAIN_CMU01_SPINE_ARM_10, &CHAIN_WALK_TOE_WRIST_13,
                                       &CHAIN_CMU01_HAND_HAND_9};
    uint64_t rng = UINT64_C(0xc0ac29b7c97c50dd);
    for (size_t c = 0; c < sizeof specs / sizeof specs[0]; c++) {
        fixture f;
        if (!fixture_open_spec(&f, specs[c]))
            skip();
        const bvh_clip *clip = f.clip;
        double height = bvh_clip_height(clip);
        assert_true(height > 0.0);
        double *row = alloc_doubles((size_t)clip->channel_count);
        double *positions = alloc_doubles((size_t)clip->joint_count * 3);
        double *orientations = alloc_doubles((size_t)clip->joint_count * 4);
        for (int solver = 0; solver < IK_SOLVER_COUNT; solver++) {
            if (solver == IK_TWO_BONE && f.path_count != 3)
                continue;
            for (int trial = 0; trial < 3; trial++) {
                fixture_set_random_frame(&f, &rng);
                double target[3];
                fixture_fk_target(&f, &rng, 60.0, target);
                ik_options options = {.solver = (ik_solver)solver, .max_iterations = 100};
                ik_result result;
                fixture_solve(&f, &options, target, &result);

                bvh_pose_to_channels(clip, f.out_rot, f.out_tr, row);
                bvh_clip *one = NULL;
                bvhd_error err = {0};
                assert_int_equal(bvh_clip_new(clip->joints, clip->joint_count, 1,
                                              clip->frame_time_s, &one, &err), 0);
                memcpy(one->motion, row, (size_t)clip->channel_count * sizeof *row);
                char *text = NULL;
                size_t length = 0;
                assert_int_equal(bvh_write(one, &text, &length, &err), 0);
                bvh_clip_free(one);
                bvh_clip *back = NULL;
                int rc = bvh_parse(text, length, NULL, &back, &err);
                free(text);
                if (rc != 0)
                    fail_msg("%s: the written clip does not parse: line %d: %s", f.label,
                             err.line, err.message);
                assert_int_equal(back->joint_count, clip->joint_count);
                assert_int_equal(back->frame_count, 1);
                assert_int_equal(fk_frame(back, 0, positions, orientations), 0);
                bvh_clip_free(back);

                double tolerance = 1e-6 * height;
                for (int j = 0; j < clip->joint_count; j++) {
                    double off = vec3_distance(positions + 3 * j, f.out_pos + 3 * j);
                    if (!(off <= tolerance))
                        fail_msg("%s, %s: %s is %g off the solved pose after the round trip",
                                 f.label, ik_solver_name(options.solver), clip->joints[j].name,
                                 off);
                }
                assert_near(vec3_distance(positions + 3 * f.end, target), result.error,
                            tolerance);
                assert_true(vec3_distance(positions + 3 * f.start, f.in_pos + 3 * f.start) <=
                            tolerance);
            }
        }
        free(row);
        free(positions);
        free(orientations);
        fixture_close(&f);
    }
}

/* ======================================================================
 * rotation limits
 * ====================================================================== */

static const chain_spec *const LIMIT_CHAINS[] = {
    &CHAIN_CMU01_ARM_3,        &CHAIN_WALK_LEG_3,         &CHAIN_CMU01_LEG_5,
    &CHAIN_CMU01_SPINE_ARM_10, &CHAIN_WALK_TOE_WRIST_13,  &CHAIN_CMU01_HAND_HAND_9,
};
enum { LIMIT_CHAIN_COUNT = sizeof LIMIT_CHAINS / sizeof LIMIT_CHAINS[0] };

static const double LIMIT_MAX_ANGLE_DEG = 25.0;
static const double LIMIT_EULER_MIN_DEG[3] = {-20.0, -35.0, -10.0};
static const double LIMIT_EULER_MAX_DEG[3] = {30.0, 15.0, 40.0};

/* One limit per pivot, plus one on a joint off the chain (ignored: the
 * off-chain invariants still hold). */
static int make_limits(const fixture *f, bool euler, ik_limit *limits)
{
    int count = 0;
    for (int i = 0; i + 1 < f->point_count; i++) {
        if (!bvh_joint_rotates_fully(&f->clip->joints[f->points[i]]))
            continue; /* the free start of a climbing path turns no local rotation */
        ik_limit *limit = &limits[count++];
        memset(limit, 0, sizeof *limit);
        limit->joint = f->points[i];
        if (euler) {
            limit->has_euler_range = true;
            memcpy(limit->euler_min_deg, LIMIT_EULER_MIN_DEG, sizeof LIMIT_EULER_MIN_DEG);
            memcpy(limit->euler_max_deg, LIMIT_EULER_MAX_DEG, sizeof LIMIT_EULER_MAX_DEG);
        } else {
            limit->max_angle_deg = LIMIT_MAX_ANGLE_DEG;
        }
    }
    for (int j = 0; j < f->joint_count; j++)
        if (!on_path(f, j) && bvh_joint_rotates_fully(&f->clip->joints[j])) {
            limits[count] = limits[0];
            limits[count].joint = j;
            limits[count].max_angle_deg = 1.0;
            count++;
            break;
        }
    return count;
}

/* Fail unless every pivot's local rotation in the output is in its limit. */
static void check_limits(const fixture *f, ik_solver solver, bool euler, double *worst_excess)
{
    for (int i = 0; i + 1 < f->point_count; i++) {
        int j = f->points[i];
        const double *q = f->out_rot + 4 * j;
        if (!bvh_joint_rotates_fully(&f->clip->joints[j]))
            continue; /* no local rotation to limit (fixture_solve checks it is kept) */
        if (!euler) {
            double angle = rotation_angle_deg(q);
            *worst_excess = fmax(*worst_excess, angle - LIMIT_MAX_ANGLE_DEG);
            if (!(angle <= LIMIT_MAX_ANGLE_DEG + 1e-6))
                fail_msg("%s, %s: %s turned %.9g degrees, limit %g", f->label,
                         ik_solver_name(solver), f->clip->joints[j].name, angle,
                         LIMIT_MAX_ANGLE_DEG);
            continue;
        }
        double angles[3];
        euler_in_channel_order(&f->clip->joints[j], q, angles);
        for (int k = 0; k < 3; k++) {
            *worst_excess = fmax(*worst_excess, fmax(LIMIT_EULER_MIN_DEG[k] - angles[k],
                                                     angles[k] - LIMIT_EULER_MAX_DEG[k]));
            if (!(angles[k] >= LIMIT_EULER_MIN_DEG[k] - 1e-6 &&
                  angles[k] <= LIMIT_EULER_MAX_DEG[k] + 1e-6))
                fail_msg("%s, %s: %s Euler angle %d (channel order) is %.9g, range [%g, %g]",
                         f->label, ik_solver_name(solver), f->clip->joints[j].name, k,
                         angles[k], LIMIT_EULER_MIN_DEG[k], LIMIT_EULER_MAX_DEG[k]);
        }
    }
}

static void run_limits(bool euler, uint64_t seed)
{
    uint64_t rng = seed;
    double worst_excess = -INFINITY;
    int solves = 0, reached = 0;
    for (int c = 0; c < LIMIT_CHAIN_COUNT; c++) {
        fixture f;
        if (!fixture_open_spec(&f, LIMIT_CHAINS[c]))
            skip();
        ik_limit limits[MAX_POINTS + 1];
        int limit_count = make_limits(&f, euler, limits);
        for (int solver = 0; solver < IK_SOLVER_COUNT; solver++) {
            if (solver == IK_TWO_BONE && f.path_count != 3)
                continue;
            for (int trial = 0; trial < 40; trial++) {
                /* the rest pose is inside the limits; clip frames often are not */
                if (trial % 2)
                    fixture_set_random_frame(&f, &rng);
                else
                    fixture_set_rest(&f);
                double target[3];
                fixture_fk_target(&f, &rng, 60.0, target);
                ik_options options = {.solver = (ik_solver)solver, .max_iterations = 100,
                                      .limits = limits, .limit_count = limit_count};
                ik_result result;
                if (fixture_solve(&f, &options, target, &result))
                    reached++;
                solves++;
                check_limits(&f, options.solver, euler, &worst_excess);
            }
        }
        fixture_close(&f);
    }
    print_message("%s limits: %d solves, %d reached, largest excess over a limit %.3g deg\n",
                  euler ? "Euler-range" : "max-angle", solves, reached, worst_excess);
}

static void test_max_angle_limits_hold(void **state)
{
    (void)state;
    run_limits(false, UINT64_C(0x7ef84f78fd955cb1));
}

static void test_euler_range_limits_hold(void **state)
{
    (void)state;
    run_limits(true, UINT64_C(0x85840851f1ac43aa));
}

/* A clip frame bent past the limits whose end joint already sits on the
 * target: the result must still respect the limits. */
static void test_limits_hold_when_input_already_reaches(void **state)
{
    (void)state;
    int failures = 0, cases = 0;
    for (int c = 0; c < LIMIT_CHAIN_COUNT; c++) {
        fixture f;
        if (!fixture_open_spec(&f, LIMIT_CHAINS[c]))
            skip();
        /* a frame where some pivot is past the max-angle limit */
        int frame = -1;
        for (int fr = 0; fr < f.clip->frame_count && frame < 0; fr++) {
            const double *rot = f.work_rot;
            assert_int_equal(bvh_clip_frame_pose(f.clip, fr, f.work_rot, f.work_pos), 0);
            for (int i = 0; i + 1 < f.point_count; i++)
                if (rotation_angle_deg(rot + 4 * f.points[i]) > LIMIT_MAX_ANGLE_DEG + 1.0)
                    frame = fr;
        }
        if (frame < 0) {
            fixture_close(&f);
            continue;
        }
        fixture_set_frame(&f, frame);
        ik_limit limits[MAX_POINTS + 1];
        int limit_count = make_limits(&f, false, limits);
        double target[3];
        vec3_copy(target, f.in_pos + 3 * f.end);
        for (int solver = 0; solver < IK_SOLVER_COUNT; solver++) {
            if (solver == IK_TWO_BONE && f.path_count != 3)
                continue;
            ik_options options = {.solver = (ik_solver)solver, .max_iterations = 100,
                                  .limits = limits, .limit_count = limit_count};
            ik_result result;
            fixture_solve(&f, &options, target, &result);
            cases++;
            for (int i = 0; i + 1 < f.point_count; i++) {
                double angle = rotation_angle_deg(f.out_rot + 4 * f.points[i]);
                if (!(angle <= LIMIT_MAX_ANGLE_DEG + 1e-6)) {
                    report_failure(&failures, "%s frame %d, %s: %s at %.3g deg (limit %g) "
                                   "after %d iterations",
                                   f.label, frame, ik_solver_name(options.solver),
                                   f.clip->joints[f.points[i]].name, angle,
                                   LIMIT_MAX_ANGLE_DEG, result.iterations);
                    break;
                }
            }
        }
        fixture_close(&f);
    }
    assert_true(cases > 0);
    if (failures > 0)
        fail_msg("limits ignored in %d of %d solves whose input pose already reaches the "
                 "target (listed above)", failures, cases);
}

/* ======================================================================
 * two_bone with a pole
 * ====================================================================== */

static void test_two_bone_pole_side(void **state)
{
    (void)state;
    const chain_spec *const specs[] = {&CHAIN_CMU01_ARM_3, &CHAIN_CMU12_ARM_3, &CHAIN_WALK_LEG_3};
    uint64_t rng = UINT64_C(0x4ed8aa4ae3418acb);
    int checked = 0, skipped = 0;
    double worst_deg = 0.0;
    for (size_t c = 0; c < sizeof specs / sizeof specs[0]; c++) {
        fixture f;
        if (!fixture_open_spec(&f, specs[c]))
            skip();
        for (int trial = 0; trial < 300; trial++) {
            if (trial % 2)
                fixture_set_random_frame(&f, &rng);
            else
                fixture_set_rest(&f); /* straight arm for the CMU chains */
            double target[3];
            if (trial % 10 == 0) {
                /* on the straight line of the rest arm, or of the frame's base->end */
                double d[3];
                vec3_sub(d, f.in_pos + 3 * f.end, f.in_pos + 3 * f.start);
                vec3_scale(d, d, support_random_range(&rng, 0.3, 0.95));
                vec3_add(target, f.in_pos + 3 * f.start, d);
            } else {
                fixture_fk_target(&f, &rng, 90.0, target);
            }
            ik_options options = {.solver = IK_TWO_BONE, .has_pole = true};
            random_direction(options.pole, &rng);
            vec3_scale(options.pole, options.pole, support_random_range(&rng, 0.2, 2.0) * f.length);
            vec3_add(options.pole, options.pole, f.in_pos + 3 * f.start);
            ik_result result;
            if (!fixture_solve(&f, &options, target, &result))
                fail_msg("%s: two_bone with a pole misses a reachable target (error %g)",
                         f.label, result.error);
            /* the middle joint and the pole, seen across the base->target line */
            const double *base = f.out_pos + 3 * f.start;
            double axis[3], middle[3], pole[3], t[3];
            vec3_sub(axis, target, base);
            vec3_scale(axis, axis, 1.0 / vec3_length(axis));
            vec3_sub(middle, f.out_pos + 3 * f.path[1], base);
            vec3_scale(t, axis, vec3_dot(middle, axis));
            vec3_sub(middle, middle, t);
            vec3_sub(pole, options.pole, base);
            vec3_scale(t, axis, vec3_dot(pole, axis));
            vec3_sub(pole, pole, t);
            if (vec3_length(pole) < 1e-3 * f.length || vec3_length(middle) < 1e-3 * f.length) {
                skipped++; /* pole or elbow on the line: no side to be on */
                continue;
            }
            double off = angle_between_deg(middle, pole);
            worst_deg = fmax(worst_deg, off);
            if (!(vec3_dot(middle, pole) > 0.0 && off < 1e-6))
                fail_msg("%s: the middle joint is %.6g degrees from the pole's side", f.label,
                         off);
            checked++;
        }
        fixture_close(&f);
    }
    print_message("two_bone pole: %d solves checked, %d with pole or elbow on the line; "
                  "worst angle to the pole's half-plane %.3g deg\n",
                  checked, skipped, worst_deg);
    assert_true(checked > 800);
}

/* ======================================================================
 * main
 * ====================================================================== */

/* A joint off the chain that lies among the chain's joints in clip order
 * (here X, between the root A and the chain B..C) is inside the range of
 * the input pose a chain keeps (ik_chain's memo) and whose output
 * rotations it keeps normalised: every solver, with X's rotation changed
 * in place between solves (turned, scaled off unit length, by one ulp, and
 * back), must write X's rotation as the input's, normalised, and exactly
 * the output of a chain that never solved before. */
static void test_memo_follows_joints_off_the_chain(void **state)
{
    (void)state;
    bvh_clip *clip = support_parse_text(
        "HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition "
        "Zrotation Xrotation Yrotation\nJOINT X\n{\nOFFSET 1 0 0\nCHANNELS 3 Zrotation "
        "Xrotation Yrotation\nEnd Site\n{\nOFFSET 1 0 0\n}\n}\nJOINT B\n{\nOFFSET 0 1 0\n"
        "CHANNELS 3 Zrotation Xrotation Yrotation\nJOINT C\n{\nOFFSET 0 1 0\nCHANNELS 3 "
        "Zrotation Xrotation Yrotation\nEnd Site\n{\nOFFSET 0 1 0\n}\n}\n}\n}\n"
        "MOTION\nFrames: 1\nFrame Time: 0.1\n0.1 0.2 0.3 10 20 30 15 -25 5 40 10 -20 5 6 7\n");
    enum { JOINTS = 6 };
    assert_int_equal(clip->joint_count, JOINTS);
    int x = bvh_find_joint(clip, "X"), b = bvh_find_joint(clip, "B");
    int c_end = bvh_find_joint(clip, "C") + 1;
    assert_true(x < b);
    double in_r[4 * JOINTS], in_t[3 * JOINTS], out_r[4 * JOINTS], out_t[3 * JOINTS];
    assert_int_equal(bvh_clip_frame_pose(clip, 0, in_r, in_t), 0);
    double x_rest[4];
    quat_copy(x_rest, in_r + 4 * x);
    const double target[3] = {0.9, 1.6, 0.7};
    for (int solver = 0; solver < IK_TWO_BONE; solver++) {
        ik_chain *kept;
        assert_int_equal(ik_chain_new(clip, b, c_end, &kept, NULL), 0);
        ik_options options = {.solver = (ik_solver)solver, .max_iterations = 30};
        for (int change = 0; change < 6; change++) {
            /* 0: the first pose; 1: X turned 20° about z; 2: X scaled by 2;
             * 3: one ulp of X's w; 4: X back to its first rotation; 5: none */
            if (change == 1) {
                const double z_axis[3] = {0.0, 0.0, 1.0};
                double turn[4];
                quat_from_axis_angle(turn, z_axis, 20.0 * BVHD_DEG_TO_RAD);
                quat_mul(in_r + 4 * x, turn, in_r + 4 * x);
            }
            if (change == 2)
                for (int k = 0; k < 4; k++)
                    in_r[4 * x + k] *= 2.0;
            if (change == 3)
                in_r[4 * x + 3] = nextafter(in_r[4 * x + 3], 0.0);
            if (change == 4)
                quat_copy(in_r + 4 * x, x_rest);
            ik_result result[2];
            if (!support_kept_solves_as_new(clip, kept, b, c_end, &options, in_r, in_t, target,
                                            out_r, out_t, result))
                fail_msg("%s, change %d: the chain that solved the earlier poses differs from a "
                         "fresh one", ik_solver_name((ik_solver)solver), change);
            double unit[4];
            quat_normalize(unit, in_r + 4 * x);
            double norm2 = vec3_dot(in_r + 4 * x, in_r + 4 * x) + in_r[4 * x + 3] * in_r[4 * x + 3];
            const double *expect = fabs(norm2 - 1.0) > 1e-15 ? unit : in_r + 4 * x;
            if (memcmp(out_r + 4 * x, expect, 4 * sizeof(double)) != 0)
                fail_msg("%s, change %d: X's output rotation is not its input's",
                         ik_solver_name((ik_solver)solver), change);
        }
        ik_chain_free(kept);
    }
    bvh_clip_free(clip);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_solver_names),
        cmocka_unit_test(test_chain_argument_errors),
        cmocka_unit_test(test_solve_argument_errors),
        cmocka_unit_test(test_ccd_reaches_fk_targets),
        cmocka_unit_test(test_ccd_is_textbook_ccd),
        cmocka_unit_test(test_fabrik_reaches_fk_targets),
        cmocka_unit_test(test_dls_reaches_fk_targets),
        cmocka_unit_test(test_two_bone_reaches_fk_targets),
        cmocka_unit_test(test_chain_through_root_keeps_start_planted),
        cmocka_unit_test(test_descending_chain_moves_only_its_subtree),
        cmocka_unit_test(test_unreachable_target_straightens_chain),
        cmocka_unit_test(test_unreachable_target_matches_numerical_optimum),
        cmocka_unit_test(test_target_at_base_and_zero_length_bones),
        cmocka_unit_test(test_straight_chain),
        cmocka_unit_test(test_solved_pose_survives_bvh_round_trip),
        cmocka_unit_test(test_max_angle_limits_hold),
        cmocka_unit_test(test_euler_range_limits_hold),
        cmocka_unit_test(test_limits_hold_when_input_already_reaches),
        cmocka_unit_test(test_two_bone_pole_side),
        cmocka_unit_test(test_memo_follows_joints_off_the_chain),
    };
    return cmocka_run_group_tests(tests, NULL, free_clip_cache);
}

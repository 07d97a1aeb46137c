/* test_ik_ccd.c - CCD's deferred sweep (src/core/ik_ccd.c, ik_chain.c's
 * ik_sweep_begin / ik_sweep_flush) against the eager sweep it replaced.
 *
 * The deferred sweep turns only the pivot's body and the end point and
 * carries each sweep's turns down the chain once at its end, with the
 * half-vector turn instead of quat_from_to's; the eager one (kept behind
 * ik_ccd_use_reference) carries every turn along the chain at once. They
 * are the same algorithm in a different order of floating-point operations,
 * so on every humanoid clip of the shared corpus, on limb, spine and
 * foot-to-hand (climbing) chains, without limits and with the human limits
 * (hinges, reference frames, the DLS handover), both must give the same
 * solve: the same iterations and outcome, end effectors and every output
 * rotation within a hair of each other.
 *
 * Joint names: by humanoid bone (humanoid.h), so every mapped rig takes
 * part. Angles in degrees, quaternions [x, y, z, w].
 */
#include "support.h"

#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/fk.h"
#include "core/humanoid.h"
#include "core/ik.h"
#include "core/ik_human.h"
#include "core/ik_internal.h"
#include "core/quat.h"

enum { TARGETS_PER_CHAIN = 12, MAX_ITERATIONS = 200 };

static const int chain_bones[][2] = {
    {HUMANOID_LEFT_UPPER_LEG, HUMANOID_LEFT_FOOT},
    {HUMANOID_RIGHT_UPPER_ARM, HUMANOID_RIGHT_HAND},
    {HUMANOID_LEFT_SHOULDER, HUMANOID_LEFT_HAND},
    {HUMANOID_SPINE, HUMANOID_HEAD},
    {HUMANOID_LEFT_FOOT, HUMANOID_RIGHT_HAND}, /* climbs through the hips */
};
enum { CHAIN_COUNT = sizeof chain_bones / sizeof chain_bones[0] };

typedef struct {
    /* without limits: the same solve, a hair apart */
    int free_solves, free_reached, iteration_mismatches;
    double worst_end;      /* end effectors apart, × chain length */
    double worst_angle;    /* largest angle between two output rotations, degrees */
    /* with limits: a limited turn is undone when it leaves the end farther
     * away, and a turn its limit cancels leaves the error equal up to
     * rounding, so that choice (and with it the twist along the chain,
     * which moves no point of it) may go either way: the same outcomes */
    int limited_solves, limited_reached[2], outcome_mismatches;
    double worst_reached_end;   /* reached on both: end effectors apart, × tolerance */
    double unreached_error[2];  /* summed over solves neither reached, × chain length */
} comparison;

/* Angle between two rotations, degrees: of d = a⁻¹·b, 2·atan2(|d.xyz|, |d.w|)
 * (accurate for tiny angles, where acos of a dot product is not). */
static double rotation_angle_deg(const double a[4], const double b[4])
{
    double inverse[4], d[4];
    quat_conjugate(inverse, a);
    quat_mul(d, inverse, b);
    return 2.0 * atan2(vec3_length(d), fabs(d[3])) * BVHD_RAD_TO_DEG;
}

/* The build of the short solve the comparisons take: the one chosen for
 * the CPU (its EVEX build where it has AVX-512), the AVX2 build
 * (ik_ccd_use_avx2) or the portable one (ik_ccd_use_portable); main runs
 * every test each way. */
typedef enum { BUILD_CHOSEN, BUILD_AVX2, BUILD_PORTABLE } short_build;
static short_build build;

static void use_build(ik_chain *chain)
{
    ik_ccd_use_portable(chain, build == BUILD_PORTABLE);
    ik_ccd_use_avx2(chain, build == BUILD_AVX2);
}

static int compare_clip(const bvh_clip *clip, const char *name, void *context)
{
    comparison *total = context;
    humanoid_map map;
    humanoid_rest rest;
    if (humanoid_map_build(clip, NULL, 0, &map, NULL) || !map.humanoid ||
        humanoid_rest_build(clip, &map, NULL, &rest, NULL))
        return 0;
    size_t n = (size_t)clip->joint_count;
    double *block = malloc(n * (4 + 3 + 2 * (4 + 3) + 3 + 4 + 3 + 4) * sizeof(double));
    ik_limit *limits = malloc(n * sizeof *limits);
    assert_non_null(block);
    assert_non_null(limits);
    double *in_r = block, *in_t = in_r + 4 * n;
    double *out_r[2] = {in_t + 3 * n, in_t + 10 * n}, *out_t[2] = {in_t + 7 * n, in_t + 14 * n};
    double *pos = in_t + 17 * n, *ori = pos + 3 * n, *pos2 = ori + 4 * n, *ori2 = pos2 + 3 * n;
    int limit_count = 0;
    for (int j = 0; j < clip->joint_count; j++)
        if (ik_human_limit(&map, &rest, j, &limits[limit_count]))
            limit_count++;
    uint64_t seed = UINT64_C(0x5eed12) ^ (uint64_t)clip->joint_count;
    int failures = 0;
    for (int c = 0; c < CHAIN_COUNT; c++) {
        int start = map.joint[chain_bones[c][0]], end = map.joint[chain_bones[c][1]];
        ik_chain *chain[2];
        if (start < 0 || end < 0 || ik_chain_new(clip, start, end, &chain[0], NULL))
            continue;
        assert_int_equal(ik_chain_new(clip, start, end, &chain[1], NULL), 0);
        ik_ccd_use_reference(chain[1], true);
        use_build(chain[0]);
        for (int t = 0; t < TARGETS_PER_CHAIN; t++) {
            int frame = (int)(support_random_unit(&seed) * clip->frame_count);
            assert_int_equal(bvh_clip_frame_pose(clip, frame, in_r, in_t), 0);
            fk_pose(clip, in_r, in_t, pos, ori);
            /* a target within 0.9 of the path's reach from the start */
            int count;
            const int *path = ik_chain_joints(chain[0], &count);
            double reach = 0.0, direction[3], target[3];
            for (int k = 0; k + 1 < count; k++)
                reach += vec3_distance(pos + 3 * path[k], pos + 3 * path[k + 1]);
            do {
                for (int k = 0; k < 3; k++)
                    direction[k] = support_random_range(&seed, -1.0, 1.0);
            } while (vec3_dot(direction, direction) > 1.0);
            vec3_scale(direction, direction, 0.9 * reach);
            vec3_add(target, pos + 3 * start, direction);
            for (int limited = 0; limited < 2; limited++) {
                ik_options options = {.solver = IK_CCD, .max_iterations = MAX_ITERATIONS,
                                      .limits = limited ? limits : NULL,
                                      .limit_count = limited ? limit_count : 0};
                ik_result result[2];
                for (int s = 0; s < 2; s++) {
                    memset(&result[s], 0, sizeof result[s]);
                    assert_int_equal(ik_solve(chain[s], &options, in_r, in_t, target, out_r[s],
                                              out_t[s], &result[s], NULL), 0);
                }
                double length = ik_chain_length(chain[0]);
                fk_pose(clip, out_r[0], out_t[0], pos, ori);
                fk_pose(clip, out_r[1], out_t[1], pos2, ori2);
                double end_apart = vec3_distance(pos + 3 * end, pos2 + 3 * end);
                double angle = 0.0;
                for (size_t j = 0; j < n; j++) {
                    double a = rotation_angle_deg(out_r[0] + 4 * j, out_r[1] + 4 * j);
                    angle = a > angle ? a : angle;
                }
                bool bad;
                if (!limited) {
                    total->free_solves++;
                    total->free_reached += result[0].reached;
                    /* one more or one less iteration where the stall test
                     * (error change <= 1e-14 L) is on its edge */
                    int extra = abs(result[0].iterations - result[1].iterations);
                    total->iteration_mismatches += extra != 0;
                    if (end_apart / length > total->worst_end)
                        total->worst_end = end_apart / length;
                    if (angle > total->worst_angle)
                        total->worst_angle = angle;
                    bad = extra > 1 || result[0].reached != result[1].reached ||
                          end_apart > 1e-9 * length || angle > (extra ? 1e-4 : 1e-6);
                } else {
                    total->limited_solves++;
                    total->limited_reached[0] += result[0].reached;
                    total->limited_reached[1] += result[1].reached;
                    total->outcome_mismatches += result[0].reached != result[1].reached;
                    if (result[0].reached && result[1].reached &&
                        end_apart / result[0].tolerance > total->worst_reached_end)
                        total->worst_reached_end = end_apart / result[0].tolerance;
                    if (!result[0].reached && !result[1].reached)
                        for (int s = 0; s < 2; s++)
                            total->unreached_error[s] += result[s].error / length;
                    /* both within tolerance of the target: within 2 × of each other */
                    bad = result[0].reached && result[1].reached &&
                          end_apart > 2.0 * result[0].tolerance;
                }
                if (bad) {
                    print_message("%s %s..%s %s: deferred %d iterations, error %.17g; eager %d, "
                                  "%.17g; ends %.3g L apart, rotations %.3g deg apart\n",
                                  name, clip->joints[start].name, clip->joints[end].name,
                                  limited ? "human limits" : "no limits", result[0].iterations,
                                  result[0].error, result[1].iterations, result[1].error,
                                  end_apart / length, angle);
                    failures++;
                }
            }
        }
        ik_chain_free(chain[0]);
        ik_chain_free(chain[1]);
    }
    free(block);
    free(limits);
    return failures;
}

static void test_deferred_sweep_matches_eager_sweep(void **state)
{
    (void)state;
    comparison total = {0};
    int failures = support_each_shared_clip(compare_clip, &total);
    if (failures < 0)
        skip();
    print_message("deferred vs eager CCD sweep, no limits: %d solves, %d reached, %d off by one "
                  "iteration; worst: ends %.3g L apart, rotations %.3g deg apart\n",
                  total.free_solves, total.free_reached, total.iteration_mismatches,
                  total.worst_end, total.worst_angle);
    print_message("deferred vs eager CCD sweep, human limits: %d solves, reached %d vs %d (%d "
                  "outcomes differ); reached by both: ends at most %.3g x tolerance apart; "
                  "reached by neither: mean error %.4g L vs %.4g L\n",
                  total.limited_solves, total.limited_reached[0], total.limited_reached[1],
                  total.outcome_mismatches, total.worst_reached_end,
                  total.unreached_error[0] / (total.limited_solves - total.limited_reached[0]),
                  total.unreached_error[1] / (total.limited_solves - total.limited_reached[1]));
    assert_true(total.free_solves > 0 && total.limited_solves > 0);
    assert_int_equal(failures, 0);
    /* the stall test's edge is rare; so is a limited outcome that flips */
    assert_true(total.iteration_mismatches * 100 <= total.free_solves);
    assert_true(total.limited_reached[0] >= total.limited_reached[1] - total.limited_solves / 100);
}

/* The half-vector turn for tiny angles, wide ones, near and at a half
 * turn: a one-link chain (a root and its End Site, one unit along +Y)
 * turned toward a target on its sphere at a chosen angle from +Y about Z.
 * One sweep must lay the link on the target, by the least rotation: about
 * +Z by that angle (at exactly a half turn, any half turn). */
static void test_turn_at_extreme_angles(void **state)
{
    (void)state;
    bvh_clip *clip = support_parse_text(
        "HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition "
        "Zrotation Xrotation Yrotation\nEnd Site\n{\nOFFSET 0 1 0\n}\n}\nMOTION\nFrames: 1\n"
        "Frame Time: 0.1\n0 0 0 0 0 0\n");
    ik_chain *chain;
    assert_int_equal(ik_chain_new(clip, 0, 1, &chain, NULL), 0);
    double in_r[8], in_t[6], out_r[8], out_t[6], pos[6], ori[8];
    assert_int_equal(bvh_clip_frame_pose(clip, 0, in_r, in_t), 0);
    const double angles_deg[] = {1e-9, 1e-4, 30.0, 90.0, 150.0, 179.9, 179.99, 179.999999, 180.0};
    for (size_t a = 0; a < sizeof angles_deg / sizeof angles_deg[0]; a++) {
        double angle = angles_deg[a] * BVHD_DEG_TO_RAD;
        double target[3] = {-sin(angle), cos(angle), 0.0};
        ik_options options = {.solver = IK_CCD, .max_iterations = 1, .tolerance = 1e-12};
        ik_result result = {0};
        assert_int_equal(ik_solve(chain, &options, in_r, in_t, target, out_r, out_t, &result,
                                  NULL), 0);
        fk_pose(clip, out_r, out_t, pos, ori);
        if (!result.reached || vec3_distance(pos + 3, target) > 1e-12)
            fail_msg("target %.9g deg off the link: the end is %.3g away after one sweep",
                     angles_deg[a], vec3_distance(pos + 3, target));
        double norm = sqrt(vec3_dot(out_r, out_r) + out_r[3] * out_r[3]);
        assert_near(norm, 1.0, 1e-14);
        if (angles_deg[a] < 180.0) {
            double z[3] = {0.0, 0.0, 1.0}, least[4];
            quat_from_axis_angle(least, z, angle);
            double apart = rotation_angle_deg(out_r, least);
            if (apart > 1e-9)
                fail_msg("target %.9g deg off the link: the turn is %.3g deg from the least "
                         "rotation", angles_deg[a], apart);
        }
    }
    ik_chain_free(chain);
    bvh_clip_free(clip);
}

/* The short-chain path of an unlimited solve (ik_ccd.c's solve_short)
 * hands over to the general sweep for a target on the base or on a pivot
 * and for a (near) half turn, and composes its rotations in chunks of
 * sweeps: on a straight arm of four unit links up +Y (the bench's arm,
 * bench/bench_peers.c), for targets that take each of those ways and for
 * a solve of more sweeps than a chunk, the same solve as the eager sweep
 * within test_ik_ccd's bars. */
static void test_short_chain_handovers_match_eager_sweep(void **state)
{
    (void)state;
    bvh_clip *clip = support_parse_text(
        "HIERARCHY\nROOT J0\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition "
        "Zrotation Xrotation Yrotation\nJOINT J1\n{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation "
        "Xrotation Yrotation\nJOINT J2\n{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation Xrotation "
        "Yrotation\nJOINT J3\n{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n"
        "End Site\n{\nOFFSET 0 1 0\n}\n}\n}\n}\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n"
        "0 0 0 0 0 0 0 0 0 0 0 0 0 0 0\n");
    enum { JOINTS = 5 };
    assert_int_equal(clip->joint_count, JOINTS);
    ik_chain *chain[2];
    for (int s = 0; s < 2; s++)
        assert_int_equal(ik_chain_new(clip, 0, JOINTS - 1, &chain[s], NULL), 0);
    ik_ccd_use_reference(chain[1], true);
    use_build(chain[0]);
    double in_r[4 * JOINTS], in_t[3 * JOINTS], out_r[2][4 * JOINTS], out_t[2][3 * JOINTS];
    double pos[2][3 * JOINTS], ori[4 * JOINTS];
    assert_int_equal(bvh_clip_frame_pose(clip, 0, in_r, in_t), 0);
    /* iterations: how many the eager sweep takes (the budget is larger) */
    static const struct {
        const char *what;
        double target[3];
        int iterations;
    } cases[] = {
        {"on the base", {0.0, 0.0, 0.0}, 1},
        {"on pivot 2", {0.0, 2.0, 0.0}, 1},
        {"a half turn at the last pivot", {0.0, -3.0, 0.0}, 3},
        {"near a half turn", {1e-12, -3.0, 0.0}, 3},
        {"reachable", {1.2, 2.1, -0.7}, 4},
        {"reachable, tolerance 1e-13", {-0.3, 1.1, 2.3}, 11},
        {"out of reach (stalls after many normalisation intervals)", {3.0, -4.0, 2.0}, 174},
        {"folded back", {0.2, -0.5, 0.1}, 3},
    };
    for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++) {
        ik_options options = {.solver = IK_CCD, .max_iterations = 1000,
                              .tolerance = k == 5 ? 1e-13 : 0.0};
        ik_result result[2];
        for (int s = 0; s < 2; s++) {
            memset(&result[s], 0, sizeof result[s]);
            assert_int_equal(ik_solve(chain[s], &options, in_r, in_t, cases[k].target, out_r[s],
                                      out_t[s], &result[s], NULL), 0);
            fk_pose(clip, out_r[s], out_t[s], pos[s], ori);
        }
        assert_int_equal(result[1].iterations, cases[k].iterations);
        double length = ik_chain_length(chain[0]);
        double end_apart = vec3_distance(pos[0] + 3 * (JOINTS - 1), pos[1] + 3 * (JOINTS - 1));
        double angle = 0.0;
        for (int j = 0; j < JOINTS; j++) {
            double a = rotation_angle_deg(out_r[0] + 4 * j, out_r[1] + 4 * j);
            angle = a > angle ? a : angle;
        }
        int extra = abs(result[0].iterations - result[1].iterations);
        if (extra > 1 || result[0].reached != result[1].reached || !isfinite(end_apart) ||
            end_apart > 1e-9 * length || !(angle <= (extra ? 1e-4 : 1e-6)))
            fail_msg("%s: short path %d iterations, error %.17g; eager %d, %.17g; ends %.3g L "
                     "apart, rotations %.3g deg apart", cases[k].what, result[0].iterations,
                     result[0].error, result[1].iterations, result[1].error, end_apart / length,
                     angle);
    }
    for (int s = 0; s < 2; s++)
        ik_chain_free(chain[s]);
    bvh_clip_free(clip);
}

/* The short-chain path for every chain length it takes (1 .. 8 pivots:
 * links of 0.5-1 up +Y from bent starts), with iteration budgets on either
 * side of its normalisation interval (32 / (p - 1) sweeps) and of twice
 * it, toward targets within reach and out of it: the same solve as the
 * eager sweep within test_ik_ccd's bars (out of reach: the same error),
 * unit output rotations, and the reported error the output pose's (to
 * 1e-12 L: fk_pose's rounding). */
static void test_short_chain_every_length_and_budget(void **state)
{
    (void)state;
    uint64_t seed = UINT64_C(0xcc0de5);
    int failures = 0;
    for (int p = 1; p <= 8; p++) {
        char text[4096];
        int at = snprintf(text, sizeof text,
                          "HIERARCHY\nROOT J0\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition "
                          "Zposition Zrotation Xrotation Yrotation\n");
        for (int j = 1; j < p; j++)
            at += snprintf(text + at, sizeof text - (size_t)at,
                           "JOINT J%d\n{\nOFFSET 0 %g 0\nCHANNELS 3 Zrotation Xrotation "
                           "Yrotation\n", j, 0.5 + 0.25 * (j % 3));
        at += snprintf(text + at, sizeof text - (size_t)at, "End Site\n{\nOFFSET 0 1 0\n}\n");
        for (int j = 0; j < p; j++)
            at += snprintf(text + at, sizeof text - (size_t)at, "}\n");
        at += snprintf(text + at, sizeof text - (size_t)at, "MOTION\nFrames: 1\nFrame Time: 0.1\n");
        for (int c = 0; c < 3 * p + 3; c++)
            at += snprintf(text + at, sizeof text - (size_t)at, "0 ");
        at += snprintf(text + at, sizeof text - (size_t)at, "\n");
        assert_true(at < (int)sizeof text);
        bvh_clip *clip = support_parse_text(text);
        int joints = clip->joint_count;
        ik_chain *chain[2];
        for (int s = 0; s < 2; s++)
            assert_int_equal(ik_chain_new(clip, 0, joints - 1, &chain[s], NULL), 0);
        assert_int_equal(ik_chain_pivot_count(chain[0]), p);
        ik_ccd_use_reference(chain[1], true);
        use_build(chain[0]);
        double *block = malloc((size_t)joints * (4 + 3 + 2 * (4 + 3) + 2 * 3 + 4) * sizeof(double));
        assert_non_null(block);
        double *in_r = block, *in_t = in_r + 4 * joints;
        double *out_r[2] = {in_t + 3 * joints, in_t + 7 * joints};
        double *out_t[2] = {in_t + 11 * joints, in_t + 14 * joints};
        double *pos[2] = {in_t + 17 * joints, in_t + 20 * joints}, *ori = in_t + 23 * joints;
        int chunk = p > 1 ? 32 / (p - 1) : 32;
        const int budgets[] = {1, chunk - 1, chunk, chunk + 1, 2 * chunk + 1, 400};
        for (size_t b = 0; b < sizeof budgets / sizeof budgets[0]; b++)
            for (int t = 0; t < 6; t++) {
                assert_int_equal(bvh_clip_frame_pose(clip, 0, in_r, in_t), 0);
                for (int j = 0; j < joints; j++) {
                    double axis[3];
                    for (int k = 0; k < 3; k++)
                        axis[k] = support_random_range(&seed, -1.0, 1.0);
                    vec3_scale(axis, axis, 1.0 / vec3_length(axis));
                    quat_from_axis_angle(in_r + 4 * j, axis, support_random_range(&seed, -0.5, 0.5));
                }
                fk_pose(clip, in_r, in_t, pos[0], ori);
                double reach = 0.0, direction[3], target[3];
                for (int j = 1; j < joints; j++)
                    reach += vec3_distance(pos[0] + 3 * j, pos[0] + 3 * clip->joints[j].parent);
                do {
                    for (int k = 0; k < 3; k++)
                        direction[k] = support_random_range(&seed, -1.0, 1.0);
                } while (vec3_dot(direction, direction) > 1.0 || vec3_dot(direction, direction) < 0.01);
                vec3_scale(direction, direction, (t % 2 ? 1.5 : 0.9) * reach);
                vec3_add(target, pos[0], direction);
                ik_options options = {.solver = IK_CCD, .max_iterations = budgets[b],
                                      .tolerance = t % 3 == 2 ? 1e-13 : 0.0};
                ik_result result[2];
                for (int s = 0; s < 2; s++) {
                    memset(&result[s], 0, sizeof result[s]);
                    assert_int_equal(ik_solve(chain[s], &options, in_r, in_t, target, out_r[s],
                                              out_t[s], &result[s], NULL), 0);
                    fk_pose(clip, out_r[s], out_t[s], pos[s], ori);
                }
                double length = ik_chain_length(chain[0]), worst_norm = 0.0, angle = 0.0;
                for (int j = 0; j < joints; j++) {
                    const double *q = out_r[0] + 4 * j;
                    double norm = sqrt(vec3_dot(q, q) + q[3] * q[3]);
                    worst_norm = fabs(norm - 1.0) > worst_norm ? fabs(norm - 1.0) : worst_norm;
                    double a = rotation_angle_deg(out_r[0] + 4 * j, out_r[1] + 4 * j);
                    angle = a > angle ? a : angle;
                }
                const double *end = pos[0] + 3 * (joints - 1);
                double end_apart = vec3_distance(end, pos[1] + 3 * (joints - 1));
                double own_error = vec3_distance(end, target);
                /* out of reach, the chain straightens ever more slowly, and the
                 * two may stall tens of sweeps apart (their errors then agree
                 * to 1e-12 L; the turn about a straight chain is free) */
                bool far = t % 2;
                int extra = abs(result[0].iterations - result[1].iterations);
                if ((far ? !(fabs(result[0].error - result[1].error) <= 1e-12 * length)
                         : extra > 1 || !(angle <= (extra ? 1e-4 : 1e-6))) ||
                    result[0].reached != result[1].reached || !(end_apart <= 1e-9 * length) ||
                    !(worst_norm <= 1e-14) || !(fabs(result[0].error - own_error) <= 1e-12 * length) ||
                    result[0].iterations > budgets[b]) {
                    print_message("  %d pivots, budget %d, target %d: short path %d iterations, "
                                  "error %.17g (pose's %.17g); eager %d, %.17g; ends %.3g L "
                                  "apart, rotations %.3g deg apart, norm off by %.3g\n",
                                  p, budgets[b], t, result[0].iterations, result[0].error,
                                  own_error, result[1].iterations, result[1].error,
                                  end_apart / length, angle, worst_norm);
                    failures++;
                }
            }
        free(block);
        for (int s = 0; s < 2; s++)
            ik_chain_free(chain[s]);
        bvh_clip_free(clip);
    }
    assert_int_equal(failures, 0);
}

/* A chain keeps the state it derived from the last input pose (ik_chain's
 * memo) and skips FK when the next solve's pose is bit for bit the same.
 * Every solver, on a pose that changes between solves (in the same buffer)
 * in a rotation and an offset of the chain, by one ulp of a rotation, in a
 * joint off the chain, and not at all, must give exactly the output of a
 * chain that never saw another pose. */
static void test_same_pose_memo_is_exact(void **state)
{
    (void)state;
    bvh_clip *clip = support_parse_text(
        "HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition "
        "Zrotation Xrotation Yrotation\nJOINT B\n{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation "
        "Xrotation Yrotation\nJOINT C\n{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation Xrotation "
        "Yrotation\nEnd Site\n{\nOFFSET 0 1 0\n}\n}\n}\nJOINT D\n{\nOFFSET 1 0 0\n"
        "CHANNELS 3 Zrotation Xrotation Yrotation\nEnd Site\n{\nOFFSET 1 0 0\n}\n}\n}\n"
        "MOTION\nFrames: 1\nFrame Time: 0.1\n0.1 0.2 0.3 10 20 30 15 -25 5 40 10 -20 5 6 7\n");
    enum { JOINTS = 6 };
    assert_int_equal(clip->joint_count, JOINTS);
    int b = bvh_find_joint(clip, "B"), c_end = bvh_find_joint(clip, "C") + 1;
    int d = bvh_find_joint(clip, "D");
    double in_r[4 * JOINTS], in_t[3 * JOINTS], out_r[4 * JOINTS], out_t[3 * JOINTS];
    assert_int_equal(bvh_clip_frame_pose(clip, 0, in_r, in_t), 0);
    const double target[3] = {0.9, 1.6, 0.7};
    for (int solver = 0; solver < IK_TWO_BONE; solver++) {
        ik_chain *kept;
        assert_int_equal(ik_chain_new(clip, b, c_end, &kept, NULL), 0);
        ik_options options = {.solver = (ik_solver)solver, .max_iterations = 50};
        for (int change = 0; change < 6; change++) {
            /* 0: the first pose; 1: B turned 7° about x; 2: C's offset
             * 0.25 longer; 3: one ulp of B's rotation; 4: D's rotation
             * (off the chain); 5: none */
            const double x_axis[3] = {1.0, 0.0, 0.0}, z_axis[3] = {0.0, 0.0, 1.0};
            double turn[4];
            if (change == 1) {
                quat_from_axis_angle(turn, x_axis, 7.0 * BVHD_DEG_TO_RAD);
                quat_mul(in_r + 4 * b, turn, in_r + 4 * b);
            }
            if (change == 2)
                in_t[3 * (b + 1) + 1] += 0.25;
            if (change == 3)
                in_r[4 * b + 1] = nextafter(in_r[4 * b + 1], 1.0);
            if (change == 4) {
                quat_from_axis_angle(turn, z_axis, 30.0 * BVHD_DEG_TO_RAD);
                quat_mul(in_r + 4 * d, turn, in_r + 4 * d);
            }
            ik_result result[2];
            if (!support_kept_solves_as_new(clip, kept, b, c_end, &options, in_r, in_t, target,
                                            out_r, out_t, result))
                fail_msg("%s, change %d: the chain that solved the earlier poses differs from a "
                         "fresh one (error %.17g vs %.17g)", ik_solver_name((ik_solver)solver),
                         change, result[0].error, result[1].error);
        }
        ik_chain_free(kept);
    }
    bvh_clip_free(clip);
}

/* A chain also keeps the input pose clamped into its limits (the clamp
 * memo) and the tangents of each frame limit's swing bounds. Every solver,
 * with limits that change in place between solves (the same array, other
 * bounds), are added and dropped, on a pose that changes too, must give
 * exactly the output of a chain that never solved before. */
static void test_limited_memo_is_exact(void **state)
{
    (void)state;
    bvh_clip *clip = support_parse_text(
        "HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition "
        "Zrotation Xrotation Yrotation\nJOINT B\n{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation "
        "Xrotation Yrotation\nJOINT C\n{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation Xrotation "
        "Yrotation\nJOINT E\n{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n"
        "End Site\n{\nOFFSET 0 1 0\n}\n}\n}\n}\n}\n"
        "MOTION\nFrames: 1\nFrame Time: 0.1\n0.1 0.2 0.3 10 20 30 15 -25 5 40 10 -20 -30 35 12\n");
    enum { JOINTS = 5 };
    assert_int_equal(clip->joint_count, JOINTS);
    int b = bvh_find_joint(clip, "B"), c = bvh_find_joint(clip, "C");
    int e = bvh_find_joint(clip, "E"), end = e + 1;
    double in_r[4 * JOINTS], in_t[3 * JOINTS], out_r[4 * JOINTS], out_t[3 * JOINTS];
    assert_int_equal(bvh_clip_frame_pose(clip, 0, in_r, in_t), 0);
    const double target[3] = {0.9, 2.1, 0.7};
    /* C: a swing/twist frame (the input pose breaks it), E: a cone */
    ik_limit limits[2];
    memset(limits, 0, sizeof limits);
    limits[0] = (ik_limit){.joint = c, .has_frame = true, .frame_parent = {0, 0, 0, 1},
                           .frame_child = {0, 0, 0, 1}, .aim = {0, 1, 0},
                           .swing_axis = {1, 0, 0}, .swing_min_deg = {-10, -5},
                           .swing_max_deg = {12, 8}, .twist_min_deg = -15, .twist_max_deg = 15};
    limits[1] = (ik_limit){.joint = e, .max_angle_deg = 20};
    for (int solver = 0; solver < IK_TWO_BONE; solver++) {
        ik_chain *kept;
        assert_int_equal(ik_chain_new(clip, b, end, &kept, NULL), 0);
        ik_options options = {.solver = (ik_solver)solver, .max_iterations = 50,
                              .limits = limits, .limit_count = 2};
        for (int change = 0; change < 8; change++) {
            /* 0: the first solve; 1: none; 2: C's swing bounds narrower (in
             * place); 3: E's cone dropped; 4: E's cone back, wider; 5: B
             * turned 7° about x; 6: C's twist range narrower; 7: none */
            if (change == 2) {
                limits[0].swing_min_deg[0] = -4;
                limits[0].swing_max_deg[1] = 3;
            }
            options.limit_count = change == 3 ? 1 : 2;
            if (change == 4)
                limits[1].max_angle_deg = 28;
            if (change == 5) {
                const double x_axis[3] = {1.0, 0.0, 0.0};
                double turn[4];
                quat_from_axis_angle(turn, x_axis, 7.0 * BVHD_DEG_TO_RAD);
                quat_mul(in_r + 4 * b, turn, in_r + 4 * b);
            }
            if (change == 6) {
                limits[0].twist_min_deg = -3;
                limits[0].twist_max_deg = 2;
            }
            ik_result result[2];
            if (!support_kept_solves_as_new(clip, kept, b, end, &options, in_r, in_t, target,
                                            out_r, out_t, result))
                fail_msg("%s, change %d: the chain that solved with earlier limits differs from "
                         "a fresh one (error %.17g vs %.17g)", ik_solver_name((ik_solver)solver),
                         change, result[0].error, result[1].error);
        }
        ik_chain_free(kept);
    }
    bvh_clip_free(clip);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_deferred_sweep_matches_eager_sweep),
        cmocka_unit_test(test_turn_at_extreme_angles),
        cmocka_unit_test(test_short_chain_handovers_match_eager_sweep),
        cmocka_unit_test(test_short_chain_every_length_and_budget),
        cmocka_unit_test(test_same_pose_memo_is_exact),
        cmocka_unit_test(test_limited_memo_is_exact),
    };
    /* the short solve as the CPU gets it (its FMA build where the CPU has
     * FMA, the EVEX one where it has AVX-512 too), its AVX2 build, then its
     * portable build */
    int failed = cmocka_run_group_tests_name("short solve as chosen for this CPU", tests, NULL, NULL);
    build = BUILD_AVX2;
    failed += cmocka_run_group_tests_name("short solve, AVX2 build", tests, NULL, NULL);
    build = BUILD_PORTABLE;
    failed += cmocka_run_group_tests_name("short solve, portable build", tests, NULL, NULL);
    return failed;
}

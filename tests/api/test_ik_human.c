/* test_ik_human.c - human joint limits through ik_plan (api/ik_run.c), the
 * one place every front end turns a goal into a chain and limits:
 *   - targets taken from real poses of the shared corpus are reached as
 *     often with "human" limits as with "none" (rates printed per chain
 *     set and solver);
 *   - for random reachable targets no solved knee or elbow bends past its
 *     range, measured in the NORMALISED frame (humanoid_normalise of the
 *     solved pose) with the canonical hinge axes, independently of the
 *     limit's own frames;
 *   - "none" is today's solve bit for bit, explicit limits are kept
 *     exactly (no human limit, no default pole added). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include <dirent.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "api/ik_run.h"
#include "core/fk.h"
#include "core/humanoid.h"
#include "core/quat.h"
#include "core/sample.h"

/* ---- files ---------------------------------------------------------------- */

static bvh_clip *load_path(const char *path)
{
    FILE *f = fopen(path, "rb");
    if (f == NULL)
        return NULL;
    char *text = NULL;
    size_t length = 0, capacity = 0;
    for (;;) {
        if (length + 65536 > capacity) {
            capacity = capacity * 2 + 65536;
            char *grown = realloc(text, capacity);
            assert_non_null(grown);
            text = grown;
        }
        size_t got = fread(text + length, 1, capacity - length, f);
        length += got;
        if (got == 0)
            break;
    }
    fclose(f);
    bvh_clip *clip = NULL;
    bvhd_error err = {0};
    if (bvh_parse(text, length, NULL, &clip, &err))
        clip = NULL;
    free(text);
    return clip;
}

/* The corpus folder, or NULL (skip) when absent; absent under CI=true fails. */
static const char *shared_dir(void)
{
    const char *dir = getenv("BVHD_SHARED_BVH");
    if (dir == NULL || *dir == '\0')
        dir = "../shared/bvh";
    DIR *d = opendir(dir);
    if (d) {
        closedir(d);
        return dir;
    }
    const char *ci = getenv("CI");
    if (ci && strcmp(ci, "true") == 0)
        fail_msg("shared BVH corpus %s is absent and CI=true: the corpus is required in CI", dir);
    print_message("SKIP: shared BVH corpus %s is absent (set BVHD_SHARED_BVH)\n", dir);
    return NULL;
}

static int compare_names(const void *a, const void *b)
{
    return strcmp(*(char *const *)a, *(char *const *)b);
}

/* Sorted *.bvh names of dir; returns the count. */
static int list_bvh(const char *dir, char ***out)
{
    DIR *d = opendir(dir);
    int count = 0, capacity = 0;
    char **names = NULL;
    struct dirent *e;
    while (d && (e = readdir(d)) != NULL) {
        size_t n = strlen(e->d_name);
        if (n < 5 || strcmp(e->d_name + n - 4, ".bvh") != 0)
            continue;
        if (count == capacity) {
            capacity = capacity * 2 + 16;
            names = realloc(names, (size_t)capacity * sizeof *names);
            assert_non_null(names);
        }
        names[count++] = strdup(e->d_name);
    }
    if (d)
        closedir(d);
    qsort(names, (size_t)count, sizeof *names, compare_names);
    *out = names;
    return count;
}

/* ---- deterministic random numbers ------------------------------------------ */

static double unit_random(uint64_t *s)
{
    *s ^= *s >> 12;
    *s ^= *s << 25;
    *s ^= *s >> 27;
    return (double)((*s * UINT64_C(2685821657736338717)) >> 11) / 9007199254740992.0;
}

/* ---- chains ----------------------------------------------------------------- */

enum { SET_LEGS = 0, SET_ARMS, SET_LONG_ARMS, SET_COUNT };
static const char *const set_names[SET_COUNT] = {
    "legs upperLeg->foot", "arms upperArm->hand", "arms shoulder->hand"};

/* start and end bones of each set, left then right */
static const int set_bones[SET_COUNT][2][2] = {
    {{HUMANOID_LEFT_UPPER_LEG, HUMANOID_LEFT_FOOT}, {HUMANOID_RIGHT_UPPER_LEG, HUMANOID_RIGHT_FOOT}},
    {{HUMANOID_LEFT_UPPER_ARM, HUMANOID_LEFT_HAND}, {HUMANOID_RIGHT_UPPER_ARM, HUMANOID_RIGHT_HAND}},
    {{HUMANOID_LEFT_SHOULDER, HUMANOID_LEFT_HAND}, {HUMANOID_RIGHT_SHOULDER, HUMANOID_RIGHT_HAND}},
};

static const ik_solver solvers[] = {IK_TWO_BONE, IK_CCD, IK_FABRIK, IK_DLS};
enum { SOLVER_COUNT = 4, MODES = 2 };

typedef struct {
    int tried[SET_COUNT][SOLVER_COUNT];
    int reached[SET_COUNT][SOLVER_COUNT][MODES]; /* [.][.][0] none, [1] human */
    int files;
} rates;

typedef struct {
    double worst_hinge_low;   /* most negative hinge angle seen (deg) */
    double worst_hinge_high;  /* largest hinge angle seen */
    double worst_off_axis;    /* largest |off-axis swing| */
    char worst_where[160];
    int solves;
} hinge_stats;

/* One pose of the clip: frame f's locals into r, t. */
static void frame_pose(const bvh_clip *clip, int f, double *r, double *t)
{
    assert_int_equal(bvh_clip_frame_pose(clip, f, r, t), 0);
}

static ik_plan *plan_for(const bvh_clip *clip, int start, int end, ik_solver solver,
                         ik_limits_mode mode, const double target[3])
{
    ik_goal goal;
    memset(&goal, 0, sizeof goal);
    snprintf(goal.start, sizeof goal.start, "%s", clip->joints[start].name);
    snprintf(goal.end, sizeof goal.end, "%s", clip->joints[end].name);
    memcpy(goal.target, target, sizeof goal.target);
    goal.options.solver = solver;
    goal.options.max_iterations = solver == IK_TWO_BONE ? 1 : 200;
    goal.limits_mode = mode;
    ik_plan *plan = NULL;
    bvhd_error err = {0};
    if (ik_plan_new(clip, &goal, &plan, &err))
        fail_msg("plan %s -> %s: %s", goal.start, goal.end, err.message);
    return plan;
}

/* The canonical hinge axis of a lower leg / lower arm bone (humanoid.h's
 * T-pose: the knee bends the shin backward about +X; the left elbow brings
 * the forearm forward about -Y, the right about +Y). */
static void hinge_axes(int bone, double e1[3], double e2[3])
{
    const humanoid_bone_info *info = humanoid_bone_get(bone);
    if (bone == HUMANOID_LEFT_LOWER_LEG || bone == HUMANOID_RIGHT_LOWER_LEG)
        vec3_set(e1, 1, 0, 0);
    else if (bone == HUMANOID_LEFT_LOWER_ARM)
        vec3_set(e1, 0, -1, 0);
    else
        vec3_set(e1, 0, 1, 0);
    vec3_cross(e2, info->aim, e1);
}

/* Hinge and off-axis swing angles (deg) of a normalised local rotation n
 * about the bone's canonical aim: n = swing · twist. */
static void hinge_of(int bone, const double n_in[4], double *hinge, double *off)
{
    const double *aim = humanoid_bone_get(bone)->aim;
    double n[4];
    quat_copy(n, n_in);
    if (n[3] < 0)
        for (int k = 0; k < 4; k++)
            n[k] = -n[k];
    double along = vec3_dot(n, aim);
    double twist[4] = {along * aim[0], along * aim[1], along * aim[2], n[3]};
    double length = sqrt(along * along + n[3] * n[3]);
    for (int k = 0; k < 4; k++)
        twist[k] = length > 1e-12 ? twist[k] / length : (k == 3);
    double inverse[4], swing[4];
    quat_conjugate(inverse, twist);
    quat_mul(swing, n, inverse);
    if (swing[3] < 0)
        for (int k = 0; k < 4; k++)
            swing[k] = -swing[k];
    double e1[3], e2[3];
    hinge_axes(bone, e1, e2);
    *hinge = 2.0 * atan2(vec3_dot(swing, e1), swing[3]) * BVHD_RAD_TO_DEG;
    *off = 2.0 * atan2(fabs(vec3_dot(swing, e2)), swing[3]) * BVHD_RAD_TO_DEG;
}

/* Check the solved knee or elbow `bone` of `solved` (locals) in the
 * normalised frame. */
static void check_hinge(const bvh_clip *clip, const humanoid_map *map, const humanoid_rest *rest,
                        int bone, const double *solved, double *scratch, const char *name,
                        hinge_stats *stats)
{
    double normalised[HUMANOID_BONE_COUNT * 4];
    humanoid_normalise(clip, map, rest, solved, normalised, scratch);
    {
        double hinge, off;
        hinge_of(bone, normalised + 4 * bone, &hinge, &off);
        if (hinge < stats->worst_hinge_low)
            stats->worst_hinge_low = hinge;
        if (hinge > stats->worst_hinge_high)
            stats->worst_hinge_high = hinge;
        if (off > stats->worst_off_axis) {
            stats->worst_off_axis = off;
            snprintf(stats->worst_where, sizeof stats->worst_where, "%s", name);
        }
        if (hinge < -1e-6 || hinge > 150.0 + 1e-6 || off > 1e-6)
            fail_msg("%s: %s hinge %.9g deg, off-axis %.3g deg (range 0 .. 150, hinge only)",
                     name, humanoid_bone_get(bone)->name, hinge, off);
    }
}

/* Every chain set of one clip: real-pose targets (rates) and random
 * reachable targets (hinges). */
static void run_clip(const bvh_clip *clip, const char *name, rates *rates, hinge_stats *stats)
{
    humanoid_map map;
    humanoid_rest rest;
    if (humanoid_map_build(clip, NULL, 0, &map, NULL) || !map.humanoid ||
        humanoid_rest_build(clip, &map, NULL, &rest, NULL) || clip->frame_count < 2)
        return;
    rates->files++;
    size_t n = (size_t)clip->joint_count;
    double *block = malloc(n * (4 + 3 + 4 + 3 + 3 + 4 + 4) * sizeof(double));
    assert_non_null(block);
    double *in_r = block, *in_t = in_r + 4 * n, *out_r = in_t + 3 * n, *out_t = out_r + 4 * n;
    double *pos = out_t + 3 * n, *ori = pos + 3 * n, *scratch = ori + 4 * n;
    uint64_t seed = UINT64_C(0x9e3779b97f4a7c15) ^ (uint64_t)clip->frame_count;
    for (int set = 0; set < SET_COUNT; set++)
        for (int side = 0; side < 2; side++) {
            int start = map.joint[set_bones[set][side][0]], end = map.joint[set_bones[set][side][1]];
            if (start < 0 || end < 0)
                continue;
            for (int sample = 0; sample < 12; sample++) {
                int f_start = (int)(unit_random(&seed) * clip->frame_count);
                int f_target = (int)(unit_random(&seed) * clip->frame_count);
                /* the limb of frame f_target on the body of frame f_start:
                 * the end's offset from the base, in the base's parent frame */
                int parent = clip->joints[start].parent;
                frame_pose(clip, f_target, in_r, in_t);
                fk_pose(clip, in_r, in_t, pos, ori);
                double offset[3], inverse[4], q_target[4];
                vec3_sub(offset, pos + 3 * end, pos + 3 * start);
                quat_copy(q_target, ori + 4 * parent);
                quat_conjugate(inverse, q_target);
                quat_rotate(offset, inverse, offset);
                frame_pose(clip, f_start, in_r, in_t);
                fk_pose(clip, in_r, in_t, pos, ori);
                double real_target[3];
                quat_rotate(real_target, ori + 4 * parent, offset);
                vec3_add(real_target, real_target, pos + 3 * start);
                /* a random reachable target: within 95% of the limb's reach */
                double reach = 0.0;
                for (int j = end; j != start; j = clip->joints[j].parent)
                    reach += vec3_distance(pos + 3 * j, pos + 3 * clip->joints[j].parent);
                double direction[3];
                double z = 2.0 * unit_random(&seed) - 1.0, phi = 2.0 * BVHD_PI * unit_random(&seed);
                double ring = sqrt(1.0 - z * z);
                vec3_set(direction, ring * cos(phi), ring * sin(phi), z);
                double random_target[3];
                vec3_scale(random_target, direction, reach * (0.2 + 0.75 * unit_random(&seed)));
                vec3_add(random_target, random_target, pos + 3 * start);
                for (int s = 0; s < SOLVER_COUNT; s++) {
                    int path_count = 0;
                    for (int j = end; j != start; j = clip->joints[j].parent)
                        path_count++;
                    if (solvers[s] == IK_TWO_BONE && path_count != 2)
                        continue;
                    rates->tried[set][s]++;
                    for (int mode = 0; mode < MODES; mode++) {
                        ik_plan *plan = plan_for(clip, start, end, solvers[s],
                                                 mode ? IK_LIMITS_HUMAN : IK_LIMITS_NONE,
                                                 real_target);
                        ik_result result = {0};
                        bvhd_error err = {0};
                        if (ik_plan_solve(plan, clip, in_r, in_t, out_r, out_t, &result, NULL, &err))
                            fail_msg("%s: %s", name, err.message);
                        if (result.reached)
                            rates->reached[set][s][mode]++;
                        if (mode == 1)
                            assert_int_equal(ik_plan_limits(plan), IK_LIMITS_HUMAN);
                        ik_plan_free(plan);
                    }
                    /* random target, human limits: the hinges hold */
                    ik_plan *plan = plan_for(clip, start, end, solvers[s], IK_LIMITS_HUMAN,
                                             random_target);
                    ik_result result = {0};
                    bvhd_error err = {0};
                    if (ik_plan_solve(plan, clip, in_r, in_t, out_r, out_t, &result, NULL, &err))
                        fail_msg("%s: %s", name, err.message);
                    ik_plan_free(plan);
                    char where[160];
                    snprintf(where, sizeof where, "%s %s %s", name, set_names[set],
                             ik_solver_name(solvers[s]));
                    int hinge_bone = set == SET_LEGS
                                         ? (side ? HUMANOID_RIGHT_LOWER_LEG : HUMANOID_LEFT_LOWER_LEG)
                                         : (side ? HUMANOID_RIGHT_LOWER_ARM : HUMANOID_LEFT_LOWER_ARM);
                    check_hinge(clip, &map, &rest, hinge_bone, out_r, scratch, where, stats);
                    stats->solves++;
                }
            }
        }
    free(block);
}

static void test_corpus_rates_and_hinges(void **state)
{
    (void)state;
    const char *dir = shared_dir();
    if (dir == NULL)
        skip();
    char **names;
    int count = list_bvh(dir, &names);
    rates r;
    memset(&r, 0, sizeof r);
    hinge_stats stats = {.worst_hinge_low = INFINITY, .worst_hinge_high = -INFINITY,
                         .worst_where = "-"};
    for (int i = 0; i < count; i++) {
        char path[4096];
        snprintf(path, sizeof path, "%s/%s", dir, names[i]);
        bvh_clip *clip = load_path(path);
        if (clip)
            run_clip(clip, names[i], &r, &stats);
        bvh_clip_free(clip);
        free(names[i]);
    }
    free(names);
    print_message("  real-pose targets, %d humanoid files: reached with limits none / human\n",
                  r.files);
    int failures = 0;
    for (int set = 0; set < SET_COUNT; set++)
        for (int s = 0; s < SOLVER_COUNT; s++) {
            int tried = r.tried[set][s];
            if (tried == 0)
                continue;
            double none = 100.0 * r.reached[set][s][0] / tried;
            double human = 100.0 * r.reached[set][s][1] / tried;
            print_message("  %-22s %-8s %4d targets: none %5.1f%%  human %5.1f%%\n",
                          set_names[set], ik_solver_name(solvers[s]), tried, none, human);
            /* the same rate on every chain set: at most 3 points below (a
             * few real knees pass 150°, a few DLS solves end in another
             * local minimum). The four-joint shoulder->hand chains too,
             * since the collarbone and upper-arm ranges hold the corpus's
             * real poses (ik_human.h). */
            if (human < none - 3.0) {
                print_error("%s %s: human limits reach %.1f%%, none %.1f%%\n", set_names[set],
                            ik_solver_name(solvers[s]), human, none);
                failures++;
            }
        }
    print_message("  random reachable targets, human limits, %d solves: knee/elbow hinge "
                  "%.6g .. %.6g deg, worst off-axis %.3g deg (%s)\n",
                  stats.solves, stats.worst_hinge_low, stats.worst_hinge_high,
                  stats.worst_off_axis, stats.worst_where);
    assert_true(r.files >= 15);
    assert_int_equal(failures, 0);
}

/* ---- none is today's solve, explicit limits are kept --------------------------- */

static bvh_clip *walk_clip(void)
{
    bvh_clip *clip = load_path("clips/walk.bvh");
    if (clip == NULL)
        fail_msg("clips/walk.bvh does not load (run from the project folder)");
    return clip;
}

/* Solve through a plan and directly through the core with `options`. */
static void expect_same_as_core(const bvh_clip *clip, const ik_goal *goal,
                                const ik_options *core_options, ik_limits_mode applied)
{
    size_t n = (size_t)clip->joint_count;
    double *block = malloc(n * 14 * sizeof(double));
    assert_non_null(block);
    double *in_r = block, *in_t = in_r + 4 * n, *a_r = in_t + 3 * n, *a_t = a_r + 4 * n;
    double *b_r = a_t + 3 * n, *b_t = b_r + 4 * n;
    (void)b_t;
    frame_pose(clip, 7, in_r, in_t);
    ik_plan *plan;
    bvhd_error err = {0};
    assert_int_equal(ik_plan_new(clip, goal, &plan, &err), 0);
    assert_int_equal(ik_plan_limits(plan), applied);
    ik_result ra = {0}, rb = {0};
    assert_int_equal(ik_plan_solve(plan, clip, in_r, in_t, a_r, a_t, &ra, NULL, &err), 0);
    double pole[3];
    assert_int_equal(ik_plan_pole(plan, pole), core_options->has_pole);
    ik_chain *chain;
    assert_int_equal(ik_chain_new(clip, bvh_find_joint(clip, goal->start),
                                  bvh_find_joint(clip, goal->end), &chain, &err), 0);
    double *c_r = malloc(n * 7 * sizeof(double));
    assert_non_null(c_r);
    double *c_t = c_r + 4 * n;
    assert_int_equal(ik_solve(chain, core_options, in_r, in_t, goal->target, c_r, c_t, &rb, &err), 0);
    assert_memory_equal(a_r, c_r, n * 4 * sizeof(double));
    assert_memory_equal(a_t, c_t, n * 3 * sizeof(double));
    assert_true(ra.error == rb.error && ra.iterations == rb.iterations);
    ik_chain_free(chain);
    ik_plan_free(plan);
    free(c_r);
    free(block);
}

static void test_none_and_explicit_are_kept(void **state)
{
    (void)state;
    bvh_clip *clip = walk_clip();
    for (int s = 0; s < SOLVER_COUNT; s++) {
        ik_goal goal;
        memset(&goal, 0, sizeof goal);
        strcpy(goal.start, "LeftArm");
        strcpy(goal.end, solvers[s] == IK_TWO_BONE ? "LeftHand" : "LeftHand_end");
        vec3_set(goal.target, 25.0, 120.0, 25.0);
        goal.options.solver = solvers[s];
        goal.options.max_iterations = 50;
        /* none: no limits, no pole, exactly the core's solve */
        goal.limits_mode = IK_LIMITS_NONE;
        ik_options plain = goal.options;
        expect_same_as_core(clip, &goal, &plain, IK_LIMITS_NONE);
        /* explicit: the named limit and nothing else */
        goal.limits_mode = IK_LIMITS_EXPLICIT;
        goal.limit_count = 1;
        strcpy(goal.limits[0].joint, "LeftForeArm");
        goal.limits[0].max_angle_deg = 30.0;
        ik_limit limit = {.joint = bvh_find_joint(clip, "LeftForeArm"), .max_angle_deg = 30.0};
        ik_options limited = goal.options;
        limited.limits = &limit;
        limited.limit_count = 1;
        expect_same_as_core(clip, &goal, &limited, IK_LIMITS_EXPLICIT);
        /* an empty explicit list is no limits at all */
        goal.limit_count = 0;
        expect_same_as_core(clip, &goal, &plain, IK_LIMITS_NONE);
    }
    bvh_clip_free(clip);
}

/* A clip that is not humanoid: "human" (the default) limits nothing. */
static void test_human_on_a_non_humanoid_clip_is_none(void **state)
{
    (void)state;
    bvh_clip *clip = NULL;
    bvhd_error err = {0};
    static const char text[] =
        "HIERARCHY\nROOT A\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation "
        "Xrotation Yrotation\n JOINT B\n {\n  OFFSET 0 1 0\n  CHANNELS 3 Zrotation Xrotation "
        "Yrotation\n  JOINT C\n  {\n   OFFSET 0 1 0\n   CHANNELS 3 Zrotation Xrotation Yrotation\n"
        "   End Site\n   {\n    OFFSET 0 1 0\n   }\n  }\n }\n}\nMOTION\nFrames: 8\n"
        "Frame Time: 0.1\n"
        "0 0 0 0 0 0 10 0 0 20 0 0\n0 0 0 0 0 0 10 0 0 20 0 0\n0 0 0 0 0 0 10 0 0 20 0 0\n"
        "0 0 0 0 0 0 10 0 0 20 0 0\n0 0 0 0 0 0 10 0 0 20 0 0\n0 0 0 0 0 0 10 0 0 20 0 0\n"
        "0 0 0 0 0 0 10 0 0 20 0 0\n0 0 0 0 0 0 10 0 0 20 0 0\n";
    assert_int_equal(bvh_parse(text, sizeof text - 1, NULL, &clip, &err), 0);
    ik_goal goal;
    memset(&goal, 0, sizeof goal);
    strcpy(goal.start, "A");
    strcpy(goal.end, "C_end");
    if (bvh_find_joint(clip, "C_end") < 0)
        strcpy(goal.end, "C");
    vec3_set(goal.target, 1.0, 1.0, 0.5);
    goal.options.max_iterations = 30;
    ik_options plain = goal.options;
    expect_same_as_core(clip, &goal, &plain, IK_LIMITS_NONE);
    bvh_clip_free(clip);
}

/* CCD on a leg down to the toe with a straight knee: the knee's own best
 * turn is into its bound (a hinge at 0°), so the sweeps used to swing the
 * straight leg past a target nearer than its length and stall (errors of
 * 6 to 14 units on clips/walk.bvh at t = 0.3 and 0.4, where "none" reaches
 * it). The knee now bends to the target's distance from the hip. */
static void test_ccd_leg_bends_a_straight_knee(void **state)
{
    (void)state;
    bvh_clip *clip = walk_clip();
    humanoid_map map;
    humanoid_rest rest;
    assert_int_equal(humanoid_map_build(clip, NULL, 0, &map, NULL), 0);
    assert_true(map.humanoid);
    assert_int_equal(humanoid_rest_build(clip, &map, NULL, &rest, NULL), 0);
    size_t n = (size_t)clip->joint_count;
    double *block = malloc(n * 18 * sizeof(double));
    assert_non_null(block);
    double *in_r = block, *in_t = in_r + 4 * n, *out_r = in_t + 3 * n, *out_t = out_r + 4 * n;
    double *scratch = out_t + 3 * n;
    static const char *const ends[] = {"LeftToeBase", "LeftToeBase_end"};
    static const double times[] = {0.3, 0.4};
    hinge_stats stats = {.worst_hinge_low = INFINITY, .worst_hinge_high = -INFINITY};
    for (int e = 0; e < 2; e++)
        for (int k = 0; k < 2; k++)
            for (int mode = 0; mode < MODES; mode++) {
                ik_goal goal;
                memset(&goal, 0, sizeof goal);
                strcpy(goal.start, "LeftUpLeg");
                strcpy(goal.end, ends[e]);
                vec3_set(goal.target, 12.0, -70.0, 12.0);
                goal.space = IK_SPACE_ROOT;
                goal.options.solver = IK_CCD;
                goal.options.max_iterations = 20;
                goal.limits_mode = mode ? IK_LIMITS_HUMAN : IK_LIMITS_NONE;
                ik_plan *plan = NULL;
                bvhd_error err = {0};
                assert_int_equal(ik_plan_new(clip, &goal, &plan, &err), 0);
                double root[3];
                assert_int_equal(sample_pose(clip, times[k], false, in_r, in_t, root), 0);
                ik_result result = {0};
                assert_int_equal(
                    ik_plan_solve(plan, clip, in_r, in_t, out_r, out_t, &result, NULL, &err), 0);
                if (!result.reached)
                    fail_msg("%s t=%.1f %s: error %g after %d iterations", ends[e], times[k],
                             mode ? "human" : "none", result.error, result.iterations);
                if (mode)
                    check_hinge(clip, &map, &rest, HUMANOID_LEFT_LOWER_LEG, out_r, scratch,
                                ends[e], &stats);
                ik_plan_free(plan);
            }
    free(block);
    bvh_clip_free(clip);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_none_and_explicit_are_kept),
        cmocka_unit_test(test_human_on_a_non_humanoid_clip_is_none),
        cmocka_unit_test(test_ccd_leg_bends_a_straight_knee),
        cmocka_unit_test(test_corpus_rates_and_hinges),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}

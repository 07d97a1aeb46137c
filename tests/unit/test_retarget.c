/* test_retarget.c - retargeting (src/core/retarget.{h,c}) measured as a user
 * sees it: FK positions of the result against FK positions of the source.
 *
 * On the shared corpus, the CMU walk (cmu_cgspeed_12_01_walk) goes onto the
 * course skeleton (comp3360_2024_motion_walking) and onto a Bandai Namco
 * skeleton (bandainamco1_walk_normal_001), and comes back. Measured, in each
 * rig's level canonical frame (retarget.h's H):
 *   - limb directions: upper arm, lower arm, upper leg, lower leg (joint ->
 *     child joint of the map, both sides), every frame: the angle between
 *     source and result, worst and median per limb;
 *   - feet: in the frames where a source foot is planted (within 2% of its
 *     leg length of its lowest height and moving horizontally slower than
 *     half a leg length per second), the result's foot height above its own
 *     lowest, as a fraction of the result's leg length;
 *   - the hips: horizontal path length of the result over the source's,
 *     against the leg-length ratio;
 *   - round trip A -> B -> A: limb directions, and the global orientation of
 *     every bone both rigs map (the invariant: a bone's whole rotation,
 *     twist included, is carried through canonical space and back), and
 *     the local rotations of joints whose own rig parent is also a joint of
 *     a bone both rigs map (a joint under a bone the middle rig lacks, or
 *     under an unmapped joint held at rest there, takes over that parent's
 *     motion, so its local rotation changes while its global one does not).
 */
#include "support.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/fk.h"
#include "core/quat.h"
#include "core/retarget.h"

static const char walk_file[] = "cmu_cgspeed_12_01_walk.bvh";
static const char course_file[] = "comp3360_2024_motion_walking.bvh";
static const char bandai_file[] = "bandainamco1_walk_normal_001.bvh";

/* ---- helpers ------------------------------------------------------------------ */

static double vec_angle_deg(const double a[3], const double b[3])
{
    double c = vec3_dot(a, b) / (vec3_length(a) * vec3_length(b));
    return acos(c > 1.0 ? 1.0 : c < -1.0 ? -1.0 : c) * BVHD_RAD_TO_DEG;
}

static double quat_angle_deg(const double a[4], const double b[4])
{
    double inverse[4], d[4];
    quat_conjugate(inverse, b);
    quat_mul(d, a, inverse);
    double v = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    return 2.0 * atan2(v, fabs(d[3])) * BVHD_RAD_TO_DEG;
}

static int compare_doubles(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

static double median(double *values, int count)
{
    qsort(values, (size_t)count, sizeof *values, compare_doubles);
    return count % 2 ? values[count / 2] : 0.5 * (values[count / 2 - 1] + values[count / 2]);
}

/* A rig with its map and chosen rest. */
typedef struct {
    const bvh_clip *clip;
    humanoid_map map;
    const double *rest;
} rig;

static rig rig_of(const bvh_clip *clip, const double *rest)
{
    rig r = {.clip = clip};
    assert_int_equal(humanoid_map_build(clip, NULL, 0, &r.map, NULL), 0);
    assert_true(r.map.humanoid);
    r.rest = rest;
    return r;
}

/* A new plan and result of source onto target. */
static bvh_clip *retarget(const rig *source, const rig *target, retarget_plan *plan)
{
    bvhd_error err = {0};
    if (retarget_plan_build(source->clip, &source->map, source->rest, target->clip, &target->map,
                            target->rest, plan, &err))
        fail_msg("retarget_plan_build: %s", err.message);
    bvh_clip *out;
    if (retarget_clip_new(plan, &out, &err))
        fail_msg("retarget_clip_new: %s", err.message);
    assert_int_equal(out->frame_count, source->clip->frame_count);
    assert_int_equal(out->joint_count, target->clip->joint_count);
    assert_int_equal(out->channel_count, target->clip->channel_count);
    assert_near(out->frame_time_s, source->clip->frame_time_s, 0.0);
    return out;
}

/* FK of every frame, positions turned into the level frame `level`
 * (frame_count × joint_count × 3, new buffer); orientations too when asked. */
static double *level_positions(const bvh_clip *clip, const double level[4], double **orientations_out)
{
    size_t joints = (size_t)clip->joint_count, frames = (size_t)clip->frame_count;
    double *positions = malloc(sizeof(double) * 3 * joints * frames);
    double *orientations = malloc(sizeof(double) * 4 * joints * frames);
    assert_non_null(positions);
    assert_non_null(orientations);
    assert_int_equal(fk_frames(clip, 0, clip->frame_count, 1, positions, orientations),
                     clip->frame_count);
    for (size_t i = 0; i < joints * frames; i++) {
        quat_rotate(positions + 3 * i, level, positions + 3 * i);
        quat_mul(orientations + 4 * i, level, orientations + 4 * i);
    }
    if (orientations_out)
        *orientations_out = orientations;
    else
        free(orientations);
    return positions;
}

enum { LIMB_KINDS = 4 };
static const char *const limb_names[LIMB_KINDS] = {"upper arm", "lower arm", "upper leg", "lower leg"};
static const int limbs[LIMB_KINDS][2][2] = { /* [kind][side] = {bone, child bone} */
    {{HUMANOID_LEFT_UPPER_ARM, HUMANOID_LEFT_LOWER_ARM}, {HUMANOID_RIGHT_UPPER_ARM, HUMANOID_RIGHT_LOWER_ARM}},
    {{HUMANOID_LEFT_LOWER_ARM, HUMANOID_LEFT_HAND}, {HUMANOID_RIGHT_LOWER_ARM, HUMANOID_RIGHT_HAND}},
    {{HUMANOID_LEFT_UPPER_LEG, HUMANOID_LEFT_LOWER_LEG}, {HUMANOID_RIGHT_UPPER_LEG, HUMANOID_RIGHT_LOWER_LEG}},
    {{HUMANOID_LEFT_LOWER_LEG, HUMANOID_LEFT_FOOT}, {HUMANOID_RIGHT_LOWER_LEG, HUMANOID_RIGHT_FOOT}},
};

/* Worst and median angle per limb kind between two clips' limb directions;
 * returns the worst of all. */
static double compare_limbs(const char *label, const rig *a, const double *pa, const rig *b,
                            const double *pb, int frames)
{
    double *angles = malloc(sizeof(double) * 2 * (size_t)frames);
    assert_non_null(angles);
    double worst_all = 0.0;
    size_t ja = (size_t)a->clip->joint_count, jb = (size_t)b->clip->joint_count;
    for (int kind = 0; kind < LIMB_KINDS; kind++) {
        int n = 0;
        double worst = 0.0;
        for (int f = 0; f < frames; f++)
            for (int side = 0; side < 2; side++) {
                const int *limb = limbs[kind][side];
                double da[3], db[3];
                vec3_sub(da, pa + 3 * (f * ja + (size_t)a->map.joint[limb[1]]),
                         pa + 3 * (f * ja + (size_t)a->map.joint[limb[0]]));
                vec3_sub(db, pb + 3 * (f * jb + (size_t)b->map.joint[limb[1]]),
                         pb + 3 * (f * jb + (size_t)b->map.joint[limb[0]]));
                angles[n] = vec_angle_deg(da, db);
                if (angles[n] > worst)
                    worst = angles[n];
                n++;
            }
        print_message("%s: %-9s worst %.3g°, median %.3g°\n", label, limb_names[kind], worst,
                      median(angles, n));
        if (worst > worst_all)
            worst_all = worst;
    }
    free(angles);
    return worst_all;
}

/* The feet: in planted source frames, the result's foot height above its
 * own lowest as a fraction of its leg (*above_out: the worst), and the
 * error: that fraction less the source's own. Returns the worst error;
 * *planted counts the planted (frame, foot) pairs. */
static double compare_feet(const char *label, const retarget_plan *plan, const rig *a,
                           const double *pa, const rig *b, const double *pb, int frames,
                           int *planted, double *above_out)
{
    const int feet[2] = {HUMANOID_LEFT_FOOT, HUMANOID_RIGHT_FOOT};
    size_t ja = (size_t)a->clip->joint_count, jb = (size_t)b->clip->joint_count;
    double worst = 0.0, worst_above = 0.0, dt = a->clip->frame_time_s;
    double *errors = malloc(sizeof(double) * 2 * (size_t)frames);
    assert_non_null(errors);
    *planted = 0;
    for (int side = 0; side < 2; side++) {
        size_t fa = (size_t)a->map.joint[feet[side]], fb = (size_t)b->map.joint[feet[side]];
        double min_a = INFINITY, min_b = INFINITY;
        for (int f = 0; f < frames; f++) {
            min_a = fmin(min_a, pa[3 * (f * ja + fa) + 1]);
            min_b = fmin(min_b, pb[3 * (f * jb + fb) + 1]);
        }
        for (int f = 1; f < frames; f++) {
            const double *now = pa + 3 * (f * ja + fa), *before = pa + 3 * ((f - 1) * ja + fa);
            double speed = hypot(now[0] - before[0], now[2] - before[2]) / dt;
            if (now[1] - min_a > 0.05 * plan->source_leg || speed > 0.5 * plan->source_leg)
                continue;
            double above = (pb[3 * (f * jb + fb) + 1] - min_b) / plan->target_leg;
            double error = fabs(above - (now[1] - min_a) / plan->source_leg);
            errors[(*planted)++] = error;
            worst = fmax(worst, error);
            worst_above = fmax(worst_above, above);
        }
    }
    print_message("%s: feet: %d planted (frame, foot) pairs (source within 0.05 leg of its "
                  "lowest): result at most %.4f leg above its lowest; error against the "
                  "source's height worst %.4f, median %.4f leg\n",
                  label, *planted, worst_above, worst, *planted ? median(errors, *planted) : 0.0);
    free(errors);
    *above_out = worst_above;
    return worst;
}

/* Horizontal path length of the hips in a level frame. */
static double hips_path(const rig *r, const double *positions, int frames)
{
    size_t joints = (size_t)r->clip->joint_count, hips = (size_t)r->map.joint[HUMANOID_HIPS];
    double length = 0.0;
    for (int f = 1; f < frames; f++) {
        const double *now = positions + 3 * (f * joints + hips);
        const double *before = positions + 3 * ((f - 1) * joints + hips);
        length += hypot(now[0] - before[0], now[2] - before[2]);
    }
    return length;
}

/* The angle between the two clips' lines through a pair of joints (left
 * bone minus right bone), worst over the frames. The lines cross the body,
 * so they show a torso or pelvis turned about its own axis, which limb
 * directions do not. */
static double compare_line(const char *label, const char *what, int left, int right,
                           const rig *a, const double *pa, const rig *b, const double *pb,
                           int frames)
{
    size_t ja = (size_t)a->clip->joint_count, jb = (size_t)b->clip->joint_count;
    double worst = 0.0;
    for (int f = 0; f < frames; f++) {
        double da[3], db[3];
        vec3_sub(da, pa + 3 * (f * ja + (size_t)a->map.joint[left]),
                 pa + 3 * (f * ja + (size_t)a->map.joint[right]));
        vec3_sub(db, pb + 3 * (f * jb + (size_t)b->map.joint[left]),
                 pb + 3 * (f * jb + (size_t)b->map.joint[right]));
        worst = fmax(worst, vec_angle_deg(da, db));
    }
    print_message("%s: %s worst %.3g°\n", label, what, worst);
    return worst;
}

/* ---- the checks ------------------------------------------------------------------- */

typedef struct {
    const char *onto_file;
    double worst_limb_deg;       /* bars */
    double worst_foot_error;     /* leg lengths */
    double worst_line_deg;
    bool rest_is_frame0;         /* the target's rest retarget_rest_pick chooses */
} pair_case;

static void check_pair(const pair_case *c)
{
    bvh_clip *walk = support_load_shared(walk_file);
    if (walk == NULL)
        skip();
    bvh_clip *onto = support_load_shared(c->onto_file);
    rig a = rig_of(walk, NULL), b = rig_of(onto, NULL);
    double *frame0 = malloc(4 * (size_t)(walk->joint_count + onto->joint_count) * sizeof *frame0);
    assert_non_null(frame0);
    a.rest = retarget_rest_pick(walk, &a.map, frame0);
    b.rest = retarget_rest_pick(onto, &b.map, frame0 + 4 * (size_t)walk->joint_count);
    assert_null(a.rest); /* the CMU zero pose is a T-pose */
    assert_true((b.rest != NULL) == c->rest_is_frame0);
    retarget_plan *plan = malloc(sizeof *plan), *back_plan = malloc(sizeof *back_plan);
    assert_non_null(plan);
    assert_non_null(back_plan);
    bvh_clip *result = retarget(&a, &b, plan);
    rig r = rig_of(result, b.rest); /* the result on the target's rest */
    int frames = walk->frame_count;
    double *pa = level_positions(walk, plan->source_level, NULL);
    double *pr = level_positions(result, plan->target_level, NULL);
    char label[96];
    snprintf(label, sizeof label, "walk -> %s (rest: %s)", c->onto_file,
             b.rest ? "frame 0" : "zero pose");

    double worst = compare_limbs(label, &a, pa, &r, pr, frames);
    assert_true(worst <= c->worst_limb_deg);
    /* the rest twists differ between rigs: bounded, not zero */
    assert_true(compare_line(label, "shoulder line (upper arm to upper arm)",
                             HUMANOID_LEFT_UPPER_ARM, HUMANOID_RIGHT_UPPER_ARM, &a, pa, &r, pr,
                             frames) <= c->worst_line_deg);
    assert_true(compare_line(label, "hip line (upper leg to upper leg)", HUMANOID_LEFT_UPPER_LEG,
                             HUMANOID_RIGHT_UPPER_LEG, &a, pa, &r, pr, frames) <= c->worst_line_deg);

    int planted;
    double above;
    double foot = compare_feet(label, plan, &a, pa, &r, pr, frames, &planted, &above);
    assert_true(planted >= frames / 2); /* a walk stands on a foot most of the time */
    assert_true(foot <= c->worst_foot_error);
    assert_true(above <= 0.05 + c->worst_foot_error);

    double ratio = hips_path(&r, pr, frames) / hips_path(&a, pa, frames);
    print_message("%s: hips path %.4f of the source's, leg ratio %.4f (%.3f%% apart)\n", label,
                  ratio, plan->scale, 100.0 * fabs(ratio / plan->scale - 1.0));
    assert_true(fabs(ratio / plan->scale - 1.0) < 0.01);

    /* the round trip: the result back onto the walk's skeleton */
    bvh_clip *back = retarget(&r, &a, back_plan);
    rig ab = rig_of(back, a.rest);
    double *orientations_a, *orientations_back;
    double *pa2 = level_positions(walk, back_plan->target_level, &orientations_a);
    double *pb = level_positions(back, back_plan->target_level, &orientations_back);
    snprintf(label, sizeof label, "walk -> %s -> walk", c->onto_file);
    double trip = compare_limbs(label, &a, pa2, &ab, pb, frames);
    assert_true(trip <= 0.01);
    size_t joints = (size_t)walk->joint_count;
    support_locals walk_locals = support_clip_locals(walk), back_locals = support_clip_locals(back);
    double worst_global = 0.0, worst_local = 0.0;
    int globals = 0, locals = 0;
    for (int bone = 0; bone < HUMANOID_BONE_COUNT; bone++) {
        int j = a.map.joint[bone];
        if (j < 0 || b.map.joint[bone] < 0)
            continue;
        int parent = walk->joints[j].parent;
        int parent_bone = humanoid_map_bone_of(&a.map, parent);
        bool local_kept = parent_bone >= 0 && b.map.joint[parent_bone] >= 0;
        globals++;
        locals += local_kept;
        for (int f = 0; f < frames; f++) {
            size_t at = (size_t)f * joints + (size_t)j;
            worst_global = fmax(worst_global, quat_angle_deg(orientations_a + 4 * at,
                                                             orientations_back + 4 * at));
            if (local_kept)
                worst_local = fmax(worst_local, quat_angle_deg(walk_locals.rotations + 4 * at,
                                                               back_locals.rotations + 4 * at));
        }
    }
    print_message("%s: global orientation of the %d bones both map: worst %.6f°; local rotation "
                  "of the %d whose parent joint is one too: worst %.6f°\n",
                  label, globals, worst_global, locals, worst_local);
    assert_true(worst_global <= 0.01);
    assert_true(worst_local <= 0.01);

    support_locals_free(&walk_locals);
    support_locals_free(&back_locals);
    free(orientations_a);
    free(orientations_back);
    free(pa);
    free(pr);
    free(pa2);
    free(pb);
    bvh_clip_free(back);
    bvh_clip_free(result);
    bvh_clip_free(onto);
    bvh_clip_free(walk);
    free(plan);
    free(back_plan);
    free(frame0);
}

static void test_walk_onto_the_course_skeleton(void **state)
{
    (void)state;
    pair_case c = {course_file, 0.01, 0.03, 20.0, false};
    check_pair(&c);
}

static void test_walk_onto_bandai_namco(void **state)
{
    (void)state;
    pair_case c = {bandai_file, 0.01, 0.03, 20.0, true};
    check_pair(&c);
}

/* A clip that is not humanoid is refused, naming the bones it lacks. */
static void test_not_humanoid_names_the_missing_bones(void **state)
{
    (void)state;
    bvh_clip *stick = support_parse_text(
        "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n"
        "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
        "  JOINT Spine\n  {\n    OFFSET 0 5 0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n"
        "    JOINT Head\n    {\n      OFFSET 0 5 0\n      CHANNELS 3 Zrotation Xrotation Yrotation\n"
        "      End Site\n      {\n        OFFSET 0 2 0\n      }\n    }\n  }\n}\n"
        "MOTION\nFrames: 1\nFrame Time: 0.1\n0 0 0 0 0 0 0 0 0 0 0 0\n");
    humanoid_map map;
    assert_int_equal(humanoid_map_build(stick, NULL, 0, &map, NULL), 0);
    assert_false(map.humanoid);
    retarget_plan *plan = malloc(sizeof *plan);
    assert_non_null(plan);
    bvhd_error err = {0};
    assert_int_equal(retarget_plan_build(stick, &map, NULL, stick, &map, NULL, plan, &err),
                     BVHD_E_ARGUMENT);
    assert_non_null(strstr(err.message, "the source is not humanoid: required bones missing: "
                                        "leftUpperLeg, leftLowerLeg, leftFoot"));
    assert_non_null(strstr(err.message, "rightHand"));
    free(plan);
    bvh_clip_free(stick);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_walk_onto_the_course_skeleton),
        cmocka_unit_test(test_walk_onto_bandai_namco),
        cmocka_unit_test(test_not_humanoid_names_the_missing_bones),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}

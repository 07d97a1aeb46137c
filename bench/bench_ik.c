/* bench_ik.c - IK solvers: microseconds per solve and iterations to converge.
 *
 * Chains of 3, 5, 10 and 20 joints (a synthetic straight chain of unit
 * links, every joint with three rotation channels, like the FABRIK paper's
 * set-up), plus the project's walk clip (hip to toe, foot to hand through
 * the root). Targets come from a fixed seed: reachable ones are FK of
 * random joint rotations (up to 60 degrees about a random axis per joint),
 * unreachable ones lie at 1.5 x the chain's reach. Every solver gets the
 * same targets, tolerance 1e-3 x chain length, at most 1000 iterations (the
 * paper's DLS figure of 999 is its iteration cap).
 *
 * Times are the best of 3 passes over the target set. The baseline in the
 * same run is one FK of the whole skeleton (fk_pose), so "solve / FK" says
 * how many full-skeleton FKs one solve costs.
 *
 * usage: bench_ik [clips/walk.bvh]       the table, then the arm row
 *        bench_ik --arm [--arm-targets FILE] [--rounds N]
 *            only the 4-link arm row (see bench_arm), its set-up written to FILE
 */
#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "core/bvh.h"
#include "core/fk.h"
#include "core/ik.h"
#include "core/quat.h"

enum { TARGETS = 400, MAX_ITERATIONS = 1000, PASSES = 3 };

static double now_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e6 + ts.tv_nsec / 1e3;
}

/* xorshift64: a uniform double in [0, 1) from *state */
static double uniform_from(uint64_t *state)
{
    *state ^= *state << 13;
    *state ^= *state >> 7;
    *state ^= *state << 17;
    return (double)(*state >> 11) / 9007199254740992.0;
}

static uint64_t rng_state = 0x9e3779b97f4a7c15ULL;
static double uniform(void)
{
    return uniform_from(&rng_state);
}

/* A straight chain of `joints` joints (the last an End Site) of unit links. */
static bvh_clip *synthetic_chain(int joints)
{
    size_t capacity = 256 + (size_t)joints * 160;
    char *text = malloc(capacity);
    size_t n = 0;
    n += (size_t)snprintf(text + n, capacity - n, "HIERARCHY\nROOT J0\n{\nOFFSET 0 0 0\n"
                          "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n");
    for (int j = 1; j < joints - 1; j++)
        n += (size_t)snprintf(text + n, capacity - n,
                              "JOINT J%d\n{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n", j);
    n += (size_t)snprintf(text + n, capacity - n, "End Site\n{\nOFFSET 0 1 0\n}\n");
    for (int j = 0; j < joints - 1; j++)
        n += (size_t)snprintf(text + n, capacity - n, "}\n");
    n += (size_t)snprintf(text + n, capacity - n, "MOTION\nFrames: 1\nFrame Time: 0.1\n");
    for (int c = 0; c < 6 + 3 * (joints - 2); c++)
        n += (size_t)snprintf(text + n, capacity - n, "0 ");
    n += (size_t)snprintf(text + n, capacity - n, "\n");
    bvh_clip *clip = NULL;
    bvhd_error err = {0};
    if (bvh_parse(text, n, NULL, &clip, &err))
        fprintf(stderr, "synthetic chain: %s\n", err.message);
    free(text);
    return clip;
}

static bvh_clip *load(const char *path)
{
    FILE *f = fopen(path, "rb");
    if (f == NULL)
        return NULL;
    fseek(f, 0, SEEK_END);
    long size = ftell(f);
    fseek(f, 0, SEEK_SET);
    char *text = malloc((size_t)size + 1);
    size_t got = fread(text, 1, (size_t)size, f);
    fclose(f);
    bvh_clip *clip = NULL;
    bvhd_error err = {0};
    if (got != (size_t)size || bvh_parse(text, got, NULL, &clip, &err))
        clip = NULL;
    free(text);
    return clip;
}

typedef struct {
    const char *label;
    const bvh_clip *clip;
    int start, end;
} chain_case;

typedef struct {
    double us, iterations, reached;
    double reached_100;   /* % reached within 100 iterations (the first 100 of the same solve) */
} outcome;

/* Run one solver over the target set; best time of PASSES. */
static outcome run(const chain_case *cc, ik_solver solver, const double *targets, int count,
                   const double *rotations, const double *translations)
{
    ik_chain *chain;
    bvhd_error err = {0};
    outcome o = {INFINITY, 0, 0, 0};
    if (ik_chain_new(cc->clip, cc->start, cc->end, &chain, &err))
        return (outcome){NAN, NAN, NAN, NAN};
    size_t joints = (size_t)cc->clip->joint_count;
    double *out = malloc(joints * 7 * sizeof *out);
    ik_options options = {.solver = solver, .max_iterations = MAX_ITERATIONS};
    for (int pass = 0; pass < PASSES; pass++) {
        double iterations = 0, reached = 0, reached_100 = 0;
        double t0 = now_us();
        for (int i = 0; i < count; i++) {
            ik_result result = {0};
            if (ik_solve(chain, &options, rotations, translations, targets + 3 * i, out,
                         out + joints * 4, &result, &err)) {
                free(out);
                ik_chain_free(chain);
                return (outcome){NAN, NAN, NAN, NAN};
            }
            iterations += result.iterations;
            reached += result.reached;
            reached_100 += result.reached && result.iterations <= 100;
        }
        double us = (now_us() - t0) / count;
        if (us < o.us)
            o.us = us;
        o.iterations = iterations / count;
        o.reached = 100.0 * reached / count;
        o.reached_100 = 100.0 * reached_100 / count;
    }
    free(out);
    ik_chain_free(chain);
    return o;
}

static void bench_case(const chain_case *cc, double fk_us)
{
    const bvh_clip *clip = cc->clip;
    size_t joints = (size_t)clip->joint_count;
    double *rotations = malloc(joints * 4 * sizeof *rotations);
    double *translations = malloc(joints * 3 * sizeof *translations);
    double *moved = malloc(joints * 4 * sizeof *moved);
    double *positions = malloc(joints * 3 * sizeof *positions);
    double *orientations = malloc(joints * 4 * sizeof *orientations);
    double *reachable = malloc(TARGETS * 3 * sizeof *reachable);
    double *unreachable = malloc(TARGETS * 3 * sizeof *unreachable);
    /* the starting pose: the clip's first frame */
    bvh_clip_frame_pose(clip, 0, rotations, translations);
    ik_chain *chain;
    bvhd_error err = {0};
    ik_chain_new(clip, cc->start, cc->end, &chain, &err);
    int path_count;
    const int *path = ik_chain_joints(chain, &path_count);
    fk_pose(clip, rotations, translations, positions, orientations);
    double reach = 0;
    for (int k = 0; k + 1 < path_count; k++)
        reach += vec3_distance(positions + 3 * path[k], positions + 3 * path[k + 1]);
    double base[3];
    vec3_copy(base, positions + 3 * cc->start);
    for (int i = 0; i < TARGETS; i++) {
        memcpy(moved, rotations, joints * 4 * sizeof *moved);
        for (int k = 0; k + 1 < path_count; k++) {
            double axis[3] = {uniform() - 0.5, uniform() - 0.5, uniform() - 0.5}, q[4];
            vec3_scale(axis, axis, 1.0 / vec3_length(axis));
            quat_from_axis_angle(q, axis, uniform() * 60.0 * BVHD_DEG_TO_RAD);
            quat_mul(moved + 4 * path[k], moved + 4 * path[k], q);
        }
        fk_pose(clip, moved, translations, positions, orientations);
        vec3_copy(reachable + 3 * i, positions + 3 * cc->end);
        double dir[3] = {uniform() - 0.5, uniform() - 0.5, uniform() - 0.5};
        vec3_scale(dir, dir, 1.5 * reach / vec3_length(dir));
        vec3_add(unreachable + 3 * i, base, dir);
    }
    ik_chain_free(chain);
    printf("%-34s %6d |", cc->label, path_count);
    for (int s = IK_CCD; s <= IK_DLS; s++) {
        outcome o = run(cc, (ik_solver)s, reachable, TARGETS, rotations, translations);
        printf(" %7.2f %7.1f %5.1f%% |", o.us, o.iterations, o.reached);
    }
    for (int s = IK_CCD; s <= IK_DLS; s++) {
        outcome o = run(cc, (ik_solver)s, unreachable, TARGETS, rotations, translations);
        printf(" %7.2f |", o.us);
    }
    outcome ccd = run(cc, IK_CCD, reachable, TARGETS, rotations, translations);
    printf(" %6.1fx | %5.1f%%\n", ccd.us / fk_us, ccd.reached_100);
    free(rotations);
    free(translations);
    free(moved);
    free(positions);
    free(orientations);
    free(reachable);
    free(unreachable);
}

/* Best-of time of one FK of the skeleton, the baseline. */
static double fk_time(const bvh_clip *clip)
{
    size_t joints = (size_t)clip->joint_count;
    double *positions = malloc(joints * 3 * sizeof *positions);
    double *orientations = malloc(joints * 4 * sizeof *orientations);
    double *rotations = malloc(joints * 4 * sizeof *rotations);
    double *translations = malloc(joints * 3 * sizeof *translations);
    bvh_clip_frame_pose(clip, 0, rotations, translations);
    double best = INFINITY, sink = 0;
    for (int pass = 0; pass < 5; pass++) {
        double t0 = now_us();
        for (int i = 0; i < 20000; i++) {
            fk_pose(clip, rotations, translations, positions, orientations);
            sink += positions[3 * (joints - 1)];
        }
        double us = (now_us() - t0) / 20000;
        if (us < best)
            best = us;
    }
    free(positions);
    free(orientations);
    free(rotations);
    free(translations);
    return sink == 12345.678 ? best + 1 : best;
}


/* ======================================================================
 * the 4-link arm beside three.js's CCDIKSolver (bench/ik_three.mjs)
 *
 * The arm: a root joint and three more, each a ball joint (three rotation
 * channels), links of length 1 along +Y ending in an End Site, so L = 4;
 * every solve starts from the straight rest pose. ARM_TARGETS seeded
 * targets, uniform in the ball of radius ARM_REACH x L about the base (the
 * workspace short of full stretch, where a straight CCD start is slowest).
 * CCD, at most ARM_ITERATIONS sweeps, stopping within tolerance 1e-3 x L:
 * the set-up ik_three.mjs reproduces in three.js from the file this writes.
 * Success is the same test on both sides: the end effector of the solved
 * pose (here FK of ik_solve's output, not the solver's own report) within
 * the tolerance of the target. Time: the median over `rounds` passes of
 * each solve's own clock, after ARM_WARMUP passes.
 * ====================================================================== */
enum { ARM_LINKS = 4, ARM_TARGETS = 200, ARM_ITERATIONS = 10, ARM_ROUNDS = 5, ARM_WARMUP = 3 };
static const double ARM_REACH = 0.9;

static int compare_doubles(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* The arm's targets (ARM_TARGETS × 3), from the arm's own seed: rejection
 * sampling of the unit cube into the unit ball, scaled. */
static void arm_targets(double *targets)
{
    uint64_t state = 12; /* issue 12 */
    for (int i = 0; i < ARM_TARGETS; i++) {
        double d[3];
        do {
            for (int c = 0; c < 3; c++)
                d[c] = 2.0 * uniform_from(&state) - 1.0;
        } while (vec3_dot(d, d) > 1.0);
        vec3_scale(targets + 3 * i, d, ARM_REACH * ARM_LINKS);
    }
}

static int arm_write_targets(const char *path, const double *start, const double *targets,
                             double tolerance)
{
    FILE *f = fopen(path, "w");
    if (f == NULL) {
        perror(path);
        return -1;
    }
    fprintf(f, "{\"links\": %d, \"link_length\": 1, \"iterations\": %d, \"tolerance\": %.17g,\n"
               " \"start\": [", ARM_LINKS, ARM_ITERATIONS, tolerance);
    for (int k = 0; k < ARM_LINKS; k++)
        fprintf(f, "%s[%.17g, %.17g, %.17g, %.17g]", k ? ", " : "", start[4 * k],
                start[4 * k + 1], start[4 * k + 2], start[4 * k + 3]);
    fprintf(f, "],\n \"targets\": [");
    for (int i = 0; i < ARM_TARGETS; i++)
        fprintf(f, "%s\n  [%.17g, %.17g, %.17g]", i ? "," : "", targets[3 * i],
                targets[3 * i + 1], targets[3 * i + 2]);
    fprintf(f, "]}\n");
    return fclose(f) == 0 ? 0 : -1;
}

/* The arm row: median µs per warm solve and success in %, over `rounds`
 * passes; writes the set-up to targets_path when it is not NULL. */
static int bench_arm(const char *targets_path, int rounds)
{
    bvh_clip *arm = synthetic_chain(ARM_LINKS + 1);
    if (arm == NULL)
        return -1;
    size_t joints = (size_t)arm->joint_count;
    double *targets = malloc(ARM_TARGETS * 3 * sizeof *targets);
    double *rotations = malloc(joints * 4 * sizeof *rotations);
    double *translations = malloc(joints * 3 * sizeof *translations);
    double *out = malloc(joints * 7 * sizeof *out);
    double *positions = malloc(joints * 3 * sizeof *positions);
    double *orientations = malloc(joints * 4 * sizeof *orientations);
    double *times = malloc((size_t)rounds * ARM_TARGETS * sizeof *times);
    bvh_clip_frame_pose(arm, 0, rotations, translations);
    arm_targets(targets);
    ik_chain *chain = NULL;
    bvhd_error err = {0};
    int rc = ik_chain_new(arm, 0, ARM_LINKS, &chain, &err);
    double tolerance = 1e-3 * ARM_LINKS;
    if (rc == 0 && targets_path != NULL)
        rc = arm_write_targets(targets_path, rotations, targets, tolerance);
    ik_options options = {.solver = IK_CCD, .max_iterations = ARM_ITERATIONS,
                          .tolerance = tolerance};
    int successes = 0, solves = 0;
    double iterations = 0;
    for (int round = -ARM_WARMUP; rc == 0 && round < rounds; round++) {
        for (int i = 0; i < ARM_TARGETS && rc == 0; i++) {
            ik_result result = {0};
            double t0 = now_us();
            rc = ik_solve(chain, &options, rotations, translations, targets + 3 * i, out,
                          out + joints * 4, &result, &err);
            double t1 = now_us();
            if (round < 0)
                continue;
            times[solves++] = t1 - t0;
            /* success: the solved pose's end effector, by FK of the output */
            fk_pose(arm, out, out + joints * 4, positions, orientations);
            successes += vec3_distance(positions + 3 * ARM_LINKS, targets + 3 * i) <= tolerance;
            iterations += result.iterations;
        }
    }
    if (rc == 0) {
        qsort(times, (size_t)solves, sizeof *times, compare_doubles);
        double median = solves % 2 ? times[solves / 2]
                                   : 0.5 * (times[solves / 2 - 1] + times[solves / 2]);
        printf("4-link arm (unit ball-joint links, straight start, targets uniform within %.1f L): "
               "CCD <= %d iterations, tolerance 1e-3 x L, %d seeded targets, %d rounds: median "
               "%.3f us per solve, %.2f iterations, %.1f%% success\n", ARM_REACH, ARM_ITERATIONS,
               ARM_TARGETS, rounds, median, iterations / solves, 100.0 * successes / solves);
        printf("ARM bvhd_us=%.4f bvhd_success=%.1f\n", median, 100.0 * successes / solves);
    } else {
        fprintf(stderr, "arm: %s\n", err.message);
    }
    ik_chain_free(chain);
    bvh_clip_free(arm);
    free(targets);
    free(rotations);
    free(translations);
    free(out);
    free(positions);
    free(orientations);
    free(times);
    return rc;
}

int main(int argc, char **argv)
{
    const char *walk_path = "clips/walk.bvh", *arm_targets_path = NULL;
    bool arm_only = false;
    int rounds = ARM_ROUNDS;
    for (int a = 1; a < argc; a++) {
        if (strcmp(argv[a], "--arm") == 0)
            arm_only = true;
        else if (strcmp(argv[a], "--arm-targets") == 0 && a + 1 < argc)
            arm_targets_path = argv[++a];
        else if (strcmp(argv[a], "--rounds") == 0 && a + 1 < argc)
            rounds = atoi(argv[++a]);
        else if (argv[a][0] == '-') {
            fprintf(stderr, "usage: bench_ik [--arm] [--arm-targets FILE] [--rounds N] "
                            "[clips/walk.bvh]\n");
            return 2;
        } else
            walk_path = argv[a];
    }
    if (rounds < 1 || rounds > 1000)
        rounds = ARM_ROUNDS;
    if (arm_only)
        return bench_arm(arm_targets_path, rounds) ? 1 : 0;
    printf("bench_ik: %d seeded targets per row, tolerance 1e-3 x chain length, at most %d "
           "iterations; best of %d passes\n", TARGETS, MAX_ITERATIONS, PASSES);
    printf("reachable: FK of random rotations (<= 60 deg per joint); unreachable: 1.5 x reach away; "
           "'solve / FK' = CCD solve time / one full-skeleton FK in this run; 'CCD reached in 100': the\n"
           "share of the reachable targets textbook CCD reaches within 100 iterations (reported, not a bar)\n\n");
    printf("%-34s %6s | %-29s | %-29s | %-29s | %-27s | %s | %s\n", "chain", "joints",
           "CCD  us    iters  reached", "FABRIK us  iters  reached", "DLS  us    iters  reached",
           "unreachable us: CCD FABRIK DLS", "solve / FK", "CCD reached in 100");
    int lengths[] = {3, 5, 10, 20};
    for (size_t i = 0; i < sizeof lengths / sizeof lengths[0]; i++) {
        bvh_clip *clip = synthetic_chain(lengths[i]);
        if (clip == NULL)
            return 1;
        char label[64];
        snprintf(label, sizeof label, "synthetic straight chain");
        chain_case cc = {label, clip, 0, clip->joint_count - 1};
        bench_case(&cc, fk_time(clip));
        bvh_clip_free(clip);
    }
    bvh_clip *walk = load(walk_path);
    if (walk) {
        double fk_us = fk_time(walk);
        chain_case cases[] = {
            {"walk LeftUpLeg..LeftToeBase_end", walk, bvh_find_joint(walk, "LeftUpLeg"),
             bvh_find_joint(walk, "LeftToeBase_end")},
            {"walk LeftArm..LeftHand (two bones)", walk, bvh_find_joint(walk, "LeftArm"),
             bvh_find_joint(walk, "LeftHand")},
            {"walk LeftToeBase_end..RightHand_end", walk, bvh_find_joint(walk, "LeftToeBase_end"),
             bvh_find_joint(walk, "RightHand_end")},
        };
        for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++)
            if (cases[i].start >= 0 && cases[i].end >= 0)
                bench_case(&cases[i], fk_us);
        bvh_clip_free(walk);
    } else {
        printf("(no %s: the walk-clip rows are skipped)\n", walk_path);
    }
    printf("\n");
    if (bench_arm(arm_targets_path, rounds))
        return 1;
    printf("(three.js's CCDIKSolver on the same arm and targets: node bench/ik_three.mjs --bvhd "
           "build/bench/bench_ik)\n");
    printf("\nFABRIK paper (Aristidou & Lasenby 2011), 10-joint chain, mean iterations: FABRIK 15.5, "
           "CCD 26.3, Jacobian DLS 999 (its cap); compare the 10-joint row's iters columns.\n");
    return 0;
}

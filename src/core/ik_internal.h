/* ik_internal.h - the chain representation shared by ik_chain.c and the
 * solver files (ik_ccd.c, ik_fabrik.c, ik_dls.c, ik_two_bone.c). Not part
 * of the public API.
 *
 * A solve works on the pivot points Z_0 .. Z_p (Z_p is the end joint) and
 * the world rotation W_i of each body i (0 .. p-1) relative to the input
 * pose. Body i hangs on pivot i: a world point x of body i moves to
 *     x' = Z'_i + W_i (x - Z0_i),
 * where Z0 are the points of the input pose. Everything before pivot 0 is
 * fixed (body -1, W = I).
 */
#ifndef BVHD_CORE_IK_INTERNAL_H
#define BVHD_CORE_IK_INTERNAL_H

#include <math.h>

#include "ik.h"
#include "quat.h"

/* ik_chain.changed_kind: how ik_solve re-expresses a changed joint */
enum { IK_AFTER_PREVIOUS = 0, IK_ROOT = 1, IK_OTHER = 2 };

struct ik_chain {
    const bvh_clip *clip;
    int path_count;          /* joints on the path, base to end */
    int *path;
    int turn;                /* path index of the turning point (nearest common ancestor) */
    int pivot_count;         /* p */
    int *pivot_joint;        /* joint index of each pivot */
    int *pivot_parent_frame; /* the pivot's DOF is R = Q[parent_frame]^-1 · Q[child_frame];
                              * -1: the world (the free start of a climbing path) */
    int *pivot_child_frame;
    bool *pivot_climbing;    /* true: the parent frame is on the moving side (climbing part) */
    int *joint_body;         /* body of each joint's frame, -1 fixed */
    int local_count;         /* joints the solve reads: the path and the turning point's */
    int *local_joints;       /* ancestors, in clip order (parents first); FK runs on these only */
    int changed_count;       /* joints whose local rotation a solve may change: those whose */
    int *changed_joints;     /* frame is on another body than their parent's (roots: than -1) */
    int moving_root_count;   /* changed roots on a body (the solve may move and turn them), */
    int *moving_roots;       /* and whether their channels can carry that: */
    bool *root_translates;   /* all three position channels */
    bool *root_rotates;      /* a full rotation (bvh_joint_rotates_fully) */
    bool roots_need_check;   /* some moving root lacks one of the two: ik_solve checks them */
    /* how ik_solve writes each changed joint's local rotation (k: its index
     * in changed_joints): IK_AFTER_PREVIOUS, its parent is changed joint
     * k - 1 (whose world frame is at hand); IK_ROOT, a root (moved with its
     * body when it has one); IK_OTHER, any other parent */
    unsigned char *changed_kind;
    int *changed_parent;     /* clip parent of changed joint k */
    int *changed_body;       /* joint_body of changed joint k */
    double length;           /* path length in the input pose */

    /* The input pose the state below was computed from, so a solve on the
     * same pose (a planted foot solved for many targets, a benchmark) skips
     * FK: the rotations and translations of joints memo_first ..
     * memo_first + memo_count - 1 (every local joint is among them),
     * compared bit for bit. */
    int memo_first, memo_count;
    bool memo_valid;
    double *memo_rotations;      /* memo_count × 4 */
    double *memo_translations;   /* memo_count × 3 */
    /* derived from the memo'd pose alone, with it: */
    double *memo_unit_rotations; /* memo_count × 4: the rotations as the output pose has
                                  * them (quat_normalize'd when |q|² is off 1 by > 1e-15) */
    double *root_offsets;        /* changed_count × 3: for a changed root on a body, its
                                  * position relative to the body's pivot, X0 - Z0_body */
    bool *changed_identity;      /* changed_count: its world frame Q is (+0, +0, +0, 1)
                                  * bit for bit (a rest pose), so W·Q is mostly W itself */

    /* per-solve scratch, sized at ik_chain_new */
    double *global_positions;    /* joint_count × 3, FK of the input pose (local_joints only) */
    double *global_orientations; /* joint_count × 4 (local_joints only) */
    double *points;              /* (p + 1) × 3: Z, current (body_rotations follow it) */
    double *points0;             /* (p + 1) × 3: Z0, input pose, laid out like points and
                                  * followed by p identities: the state a solve starts from */
    int state_doubles;           /* doubles from points to the end of body_rotations */
    double *link_lengths;        /* p: |Z0_{i+1} - Z0_i| */
    double *links0;              /* p × 3: Z0_{i+1} - Z0_i */
    double *body_rotations;      /* p × 4: W_i */
    double *work;                /* solver scratch: 12 × p doubles */
    const ik_limit **pivot_limit;/* p: the limit on each pivot's joint, or NULL */
    bool any_pivot_limit;        /* some pivot_limit is set (else all are NULL) */

    /* tan(angle / 2) of each pivot's frame-limit swing bounds (min e1, max
     * e1, min e2, max e2), kept with the degrees they came from (compared
     * bit for bit at each use), so a limit's constant bounds are not
     * recomputed by every clamp of every solve. */
    double *limit_tan_degrees;   /* p × 4: swing_min_deg[0], swing_max_deg[0], [1], [1] */
    double *limit_tans;          /* p × 4 */
    bool *limit_tan_valid;       /* p */

    /* The input pose clamped into its limits (ik_solve's ik_limit_all, the
     * first step of every limited solve), kept with the limits it was
     * clamped into: a solve on the memo's input pose (memo_valid, the
     * same bits) whose pivots have the same limits (the same bytes)
     * starts from these points and body rotations, which are what the
     * clamp computes from them. */
    bool clamp_valid;
    bool *clamp_limited;         /* p: whether pivot i had a limit */
    ik_limit *clamp_limits;      /* p: a copy of it */
    double *clamp_state;         /* state_doubles: points then body_rotations, as points */

    /* A CCD sweep's deferred turns (ik_ccd.c). While `sweeping`, turning
     * pivot i (ik_rotate_bodies) turns body i and the end point Z_p only and
     * composes the turn into sweep_turns[i]: a sweep visits the pivots from
     * the end to the base, so at pivot i the bodies before it, the points
     * Z_0 .. Z_i and body i itself are current, and only the bodies after
     * i (and Z_{i+1} .. Z_{p-1}) wait for ik_sweep_flush, which carries the
     * turns along the chain once (O(p) per sweep instead of O(p) per turn).
     * An unlimited pivot (no limit reads its body's rotation) turns once
     * per sweep and leaves even W_i to the flush: only D_i and Z_p move. */
    bool sweeping;
    double *sweep_turns;         /* p × 4: D_i, the world turns at pivot i this sweep */
    bool reference_sweep;        /* tests: the eager sweep (ik_ccd_use_reference) */
    bool portable_short;         /* tests: the short solve without FMA (ik_ccd_use_portable) */
    bool avx2_short;             /* tests: its FMA build without AVX-512 (ik_ccd_use_avx2) */
};

/* Start a sweep of deferred turns (every D_i = I), and end it: each body
 * gets W_m = D_0 · … · D_{m-1} · W_m (W_m already holds D_m when pivot m
 * has a limit, else D_m is put in too), and the points follow from the
 * rotations, Z_{m+1} = Z_m + W_m·(Z0_{m+1} - Z0_m). */
void ik_sweep_begin(ik_chain *chain);
void ik_sweep_flush(ik_chain *chain);

/* Tests: make CCD use the eager sweep (every turn carried along the rest of
 * the chain at once, points rotated one by one, quat_from_to's turn), the
 * implementation the deferred sweep replaced, to compare the two. */
void ik_ccd_use_reference(ik_chain *chain, bool reference);
/* Tests: the short solve's portable build even where the CPU has FMA (so
 * both builds are tested on one machine). */
void ik_ccd_use_portable(ik_chain *chain, bool portable);
/* Tests: the short solve's AVX2 build even where the CPU has AVX-512 (so
 * the AVX2 and the EVEX builds are both tested on such a machine). */
void ik_ccd_use_avx2(ik_chain *chain, bool avx2);

/* Turn bodies i .. p-1 by the world rotation dq about Z_i: W_m = dq·W_m and
 * Z_m = Z_i + dq (Z_m - Z_i) for m > i. In a sweep (chain->sweeping), only
 * W_i and Z_p, the rest deferred to ik_sweep_flush. */
void ik_rotate_bodies(ik_chain *chain, int i, const double dq[4]);

/* The deferred turn of a sweep (see ik_chain.sweeping): W_i = dq·W_i,
 * D_i = dq·D_i, Z_p = Z_i + dq (Z_p - Z_i). O(1). */
static inline void ik_turn_deferred(ik_chain *chain, int i, const double dq[4])
{
    double *w = chain->body_rotations + 4 * i, *turn = chain->sweep_turns + 4 * i;
    const double *pivot = chain->points + 3 * i;
    double *end = chain->points + 3 * chain->pivot_count, rel[3];
    quat_mul(w, dq, w);
    quat_mul(turn, dq, turn);
    vec3_sub(rel, end, pivot);
    quat_rotate(rel, dq, rel);
    vec3_add(end, pivot, rel);
}

/* dst = q scaled to unit length, for q within rounding of it (a product of
 * unit quaternions): there one Newton step for 1/|q|, s = (3 - |q|²) / 2,
 * is exact to rounding (|q|² - 1 = e leaves an error of 3e²/8, below
 * 1e-16 for |e| < 1e-8) without a square root or a division; anything
 * farther off takes quat_normalize. */
static inline void ik_unit_quat(double dst[4], const double q[4])
{
    double n2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
    if (!(fabs(n2 - 1.0) < 1e-8)) {
        quat_normalize(dst, q);
        return;
    }
    double s = 0.5 * (3.0 - n2);
    dst[0] = q[0] * s; dst[1] = q[1] * s; dst[2] = q[2] * s; dst[3] = q[3] * s;
}

/* Recompute Z_1 .. Z_p from the body rotations: Z_{i+1} = Z_i + W_i·(Z0_{i+1} - Z0_i). */
void ik_points_from_rotations(ik_chain *chain);

/* Set each W_i to the rotation that carries link i of the input pose onto
 * the current Z_{i+1} - Z_i with the least change from W_{i-1} (no twist
 * added), for solvers that move points (FABRIK). keep_twist: the least
 * change from W_i itself instead, so the twist earlier limit passes gave a
 * body (a thigh turned so its knee's hinge plane holds the target) stays. */
void ik_rotations_from_points(ik_chain *chain, bool keep_twist);

/* The world axis of pivot i's hinge (ik_limit_is_hinge): turning body i
 * about it changes only the hinge angle. False when pivot i has no hinge
 * or is on a climbing part. */
bool ik_hinge_axis(const ik_chain *chain, int i, double axis[3]);

/* World rotation of a joint's frame under the current body rotations:
 * W_body · Q_joint (Q from the input pose), or Q_joint on the fixed side. */
static inline void ik_frame_world(const ik_chain *chain, int joint, double out[4])
{
    int body = chain->joint_body[joint];
    const double *q = chain->global_orientations + 4 * joint;
    if (body < 0)
        quat_copy(out, q);
    else
        quat_mul(out, chain->body_rotations + 4 * body, q);
}

/* Clamp pivot i's local rotation into its limit (if any), turning the
 * bodies from i on to match. Returns true when it changed anything. */
bool ik_limit_pivot(ik_chain *chain, int i);

/* Bend every hinge pivot that sits at its lower bound (a straight knee)
 * by a quarter of its range, at most 20°, into the range: a solve that
 * stalled there (the descent pushing the hinge into its bound) can go on.
 * Returns whether any moved. */
bool ik_unlock_hinges(ik_chain *chain);

/* Apply every pivot's limit, base to end. */
void ik_limit_all(ik_chain *chain);

/* Distance from the end point Z_p to the target. */
double ik_end_error(const ik_chain *chain, const double target[3]);

/* One CCD sweep, end pivot to base, each turn followed by its limit. */
void ik_ccd_sweep(ik_chain *chain, const double target[3]);

/* The solvers. Each starts from Z = Z0, W = I (DLS: from the current
 * pose and from iteration result->iterations, so CCD can hand over), runs
 * at most max_iterations iterations, writes the error after each into result->trace (when set),
 * and sets result->iterations, error and reached against `tolerance`. */
void ik_solve_ccd(ik_chain *chain, const ik_options *options, const double target[3],
                  int max_iterations, double tolerance, ik_result *result);
void ik_solve_fabrik(ik_chain *chain, const ik_options *options, const double target[3],
                     int max_iterations, double tolerance, ik_result *result);
void ik_solve_dls(ik_chain *chain, const ik_options *options, const double target[3],
                  int max_iterations, double tolerance, ik_result *result);
/* Returns 0, or BVHD_E_ARGUMENT when the chain is not two bones. */
int ik_solve_two_bone(ik_chain *chain, const ik_options *options, const double target[3],
                      double tolerance, ik_result *result);

/* The stopping rule of every iterative solve, for the error after iteration
 * `iteration` (0-based) and the one before it: within tolerance, or
 * stalled (the error changed by no more than `stall`, which is
 * ik_stall_bound(chain): 1e-14 x chain length). */
static inline double ik_stall_bound(const ik_chain *chain)
{
    return 1e-14 * (chain->length > 0.0 ? chain->length : 1.0);
}

static inline bool ik_should_stop(double error, double previous, int iteration, double tolerance,
                                  double stall)
{
    return error <= tolerance || (iteration > 0 && fabs(previous - error) <= stall);
}

/* Record the error of iteration `iteration` (0-based) and return whether
 * the solve should stop (ik_should_stop). */
bool ik_record(const ik_chain *chain, const double target[3], int iteration, double tolerance,
               ik_result *result);

#endif

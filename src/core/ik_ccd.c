/* ik_ccd.c - cyclic coordinate descent.
 *
 * Each iteration visits the pivots from the end effector back to the base;
 * at each it turns the rest of the chain about the pivot so that the
 * pivot→end direction points along pivot→target (axis from the cross
 * product, angle from the dot product, via quat_from_to, which handles the
 * parallel and anti-parallel cases). A pivot whose limit is a hinge turns
 * about its hinge axis only: when a pivot above it follows (a knee under
 * its hip), to the angle that puts the end at the target's distance from
 * that pivot, which then aims the limb (match_distance); the chain's first
 * pivot, by the angle that brings pivot→end nearest to pivot→target. (The
 * nearest-direction turn of a knee or elbow held it straight: from a
 * straight limb its best turn is into its bound, and the pivots above only
 * swing the straight limb past a target nearer than its length.) Limits are applied right after each turn, so every
 * intermediate pose respects them; a limited turn that leaves the end
 * farther from the target than before is undone. When the sweeps stall
 * short of the target with limits on, the rest of the iteration budget
 * goes to DLS (ik_dls.c), which turns every joint at once, started again
 * from the input pose.
 *
 * Cost: a sweep turns each pivot once, O(1) per turn (ik_turn_deferred:
 * only the turned body and the end point move; ik_sweep_flush carries the
 * sweep's turns down the chain once at its end), so a sweep is O(p), not
 * O(p²). The turn between two directions is the half-vector quaternion
 * (turn_between), with no trigonometry; an unlimited pivot's turn is undone
 * by nothing and needs no saved state. The eager sweep it replaced stays
 * (sweep_reference) for tests that compare the two. Chains of at most
 * SHORT_PIVOTS pivots without limits take solve_short, which leaves the
 * base pivot's turn to the target (see there).
 */
#include "ik_internal.h"

#include <math.h>
#include <string.h>

#include "fk_block.h" /* fk_block_avx2_available: the CPU check of the FMA instance */
#include "quat.h"

/* The least rotation carrying the direction of a (length la > 0) onto that
 * of b (length lb > 0), without trigonometry: with the unit vectors f, u
 * and the half vector h = (f + u) / |f + u|, which lies halfway between
 * them, the turn by the angle θ from f to u about f × u is
 *     q = (f × h, f · h),
 * because f · h = cos(θ/2) and |f × h| = sin(θ/2). Accurate up to a near
 * half turn; within about 0.01° of one (|f + u|² < 1e-8) h has no
 * direction to speak of, and this returns false (nothing written). */
static bool turn_between(double q[4], const double a[3], double la, const double b[3], double lb)
{
    double f[3], u[3], h[3];
    vec3_scale(f, a, 1.0 / la);
    vec3_scale(u, b, 1.0 / lb);
    vec3_add(h, f, u);
    double hh = vec3_dot(h, h);
    if (!(hh >= 1e-8))
        return false;
    vec3_scale(h, h, 1.0 / sqrt(hh));
    vec3_cross(q, f, h);
    q[3] = vec3_dot(f, h);
    return true;
}

/* What a sweep saves to undo a turn at pivot i: W_i, D_i and the end point
 * (the rest is deferred, see ik_chain.sweeping). */
typedef struct {
    double rotation[4], turn[4], end[3];
} turn_state;

static void turn_save(const ik_chain *chain, int i, turn_state *s)
{
    quat_copy(s->rotation, chain->body_rotations + 4 * i);
    quat_copy(s->turn, chain->sweep_turns + 4 * i);
    vec3_copy(s->end, chain->points + 3 * chain->pivot_count);
}

static void turn_restore(ik_chain *chain, int i, const turn_state *s)
{
    quat_copy(chain->body_rotations + 4 * i, s->rotation);
    quat_copy(chain->sweep_turns + 4 * i, s->turn);
    vec3_copy(chain->points + 3 * chain->pivot_count, s->end);
}

/* Turn hinge pivot i (i > 0) about its axis to the angle, within its
 * range, that puts the end at the target's distance from pivot i - 1.
 * With v = end - Z_i split along the axis (a) and across it (c), and
 * u = Z_i - Z_{i-1}: |u + rot(θ) v|² = |u|² + |v|² + 2 u·a
 * + 2 (u·c cos θ + u·(axis × c) sin θ); of the two solutions (or the
 * nearest angle when the distance is out of reach) the one whose clamped
 * turn misses the distance least. In a sweep (deferred turns) or not. */
static void match_distance(ik_chain *chain, int i, const double axis[3], const double target[3])
{
    int p = chain->pivot_count;
    double *saved_rotations = chain->work, *saved_points = saved_rotations + 4 * p;
    const double *base = chain->points + 3 * (i - 1), *pivot = chain->points + 3 * i;
    const double *end = chain->points + 3 * p;
    double u[3], v[3], along[3], across[3], w[3], to_target[3];
    vec3_sub(u, pivot, base);
    vec3_sub(v, end, pivot);
    vec3_sub(to_target, target, base);
    vec3_scale(along, axis, vec3_dot(v, axis));
    vec3_sub(across, v, along);
    vec3_cross(w, axis, across);
    double b = vec3_dot(u, across), c = vec3_dot(u, w);
    double k = 0.5 * (vec3_dot(to_target, to_target) - vec3_dot(u, u) - vec3_dot(v, v)) -
               vec3_dot(u, along);
    double r = sqrt(b * b + c * c);
    if (r < 1e-12)
        return;
    double ratio = k / r < -1.0 ? -1.0 : k / r > 1.0 ? 1.0 : k / r;
    double phi = atan2(c, b), spread = acos(ratio);
    double wanted = vec3_length(to_target), best = INFINITY, best_angle = 0.0;
    turn_state state;
    if (chain->sweeping) {
        turn_save(chain, i, &state);
    } else {
        memcpy(saved_rotations, chain->body_rotations, (size_t)p * 4 * sizeof(double));
        memcpy(saved_points, chain->points, (size_t)(p + 1) * 3 * sizeof(double));
    }
    for (int side = 0; side < 2; side++) {
        double angle = side ? phi - spread : phi + spread, dq[4];
        quat_from_axis_angle(dq, axis, angle);
        ik_rotate_bodies(chain, i, dq);
        ik_limit_pivot(chain, i);
        double miss = fabs(vec3_distance(chain->points + 3 * p, base) - wanted);
        if (miss < best) {
            best = miss;
            best_angle = angle;
        }
        if (chain->sweeping) {
            turn_restore(chain, i, &state);
        } else {
            memcpy(chain->body_rotations, saved_rotations, (size_t)p * 4 * sizeof(double));
            memcpy(chain->points, saved_points, (size_t)(p + 1) * 3 * sizeof(double));
        }
    }
    double dq[4];
    quat_from_axis_angle(dq, axis, best_angle);
    ik_rotate_bodies(chain, i, dq);
    ik_limit_pivot(chain, i);
}

/* The turn of a hinge pivot (the chain's first, or any pivot when
 * `nearest`) about its axis that brings pivot→end nearest to
 * pivot→target: the turn between their parts across the axis. False when
 * either part is zero. */
static bool hinge_turn(double dq[4], const double axis[3], const double to_end[3],
                       const double to_target[3], bool half_vector)
{
    double a[3], b[3], t[3];
    vec3_scale(t, axis, vec3_dot(to_end, axis));
    vec3_sub(a, to_end, t);
    vec3_scale(t, axis, vec3_dot(to_target, axis));
    vec3_sub(b, to_target, t);
    double la = vec3_length(a), lb = vec3_length(b);
    if (la < 1e-12 || lb < 1e-12)
        return false;
    /* a and b are across the axis, so their half-vector turn is about it;
     * a near half turn has no half vector: about the axis by atan2 */
    if (half_vector && turn_between(dq, a, la, b, lb))
        return true;
    double c[3];
    vec3_cross(c, a, b);
    quat_from_axis_angle(dq, axis, atan2(vec3_dot(c, axis), vec3_dot(a, b)));
    return true;
}

/* The eager sweep: every turn carried along the rest of the chain at once
 * (O(p) per turn), quat_from_to's turn. For tests (ik_ccd_use_reference). */
static void sweep_reference(ik_chain *chain, const double target[3])
{
    int p = chain->pivot_count;
    const double *end = chain->points + 3 * p;
    /* scratch for undoing a limited turn: rotations (4p), points (3p + 3) */
    double *saved_rotations = chain->work, *saved_points = saved_rotations + 4 * p;
    for (int i = p - 1; i >= 0; i--) {
        bool limited = chain->pivot_limit[i] != NULL;
        double error_before = 0.0;
        if (limited) {
            error_before = ik_end_error(chain, target);
            memcpy(saved_rotations, chain->body_rotations, (size_t)p * 4 * sizeof(double));
            memcpy(saved_points, chain->points, (size_t)(p + 1) * 3 * sizeof(double));
        }
        const double *pivot = chain->points + 3 * i;
        double to_end[3], to_target[3], dq[4];
        vec3_sub(to_end, end, pivot);
        vec3_sub(to_target, target, pivot);
        double le = vec3_length(to_end), lt = vec3_length(to_target);
        if (le < 1e-12 || lt < 1e-12)
            continue;
        double axis[3];
        if (i > 0 && ik_hinge_axis(chain, i, axis)) {
            match_distance(chain, i, axis, target);
            continue;
        }
        if (ik_hinge_axis(chain, i, axis)) {
            if (!hinge_turn(dq, axis, to_end, to_target, false))
                continue;
        } else {
            quat_from_to(dq, to_end, to_target);
        }
        ik_rotate_bodies(chain, i, dq);
        ik_limit_pivot(chain, i);
        if (limited && ik_end_error(chain, target) > error_before) {
            memcpy(chain->body_rotations, saved_rotations, (size_t)p * 4 * sizeof(double));
            memcpy(chain->points, saved_points, (size_t)(p + 1) * 3 * sizeof(double));
        }
    }
}

void ik_ccd_use_reference(ik_chain *chain, bool reference)
{
    chain->reference_sweep = reference;
}

void ik_ccd_use_portable(ik_chain *chain, bool portable)
{
    chain->portable_short = portable;
}

void ik_ccd_use_avx2(ik_chain *chain, bool avx2)
{
    chain->avx2_short = avx2;
}

void ik_ccd_sweep(ik_chain *chain, const double target[3])
{
    if (chain->reference_sweep) {
        sweep_reference(chain, target);
        return;
    }
    int p = chain->pivot_count;
    const double *end = chain->points + 3 * p;
    ik_sweep_begin(chain);
    for (int i = p - 1; i >= 0; i--) {
        /* pivots 0 .. i, bodies 0 .. i and the end are current here */
        const double *pivot = chain->points + 3 * i;
        double to_end[3], to_target[3], dq[4];
        vec3_sub(to_end, end, pivot);
        vec3_sub(to_target, target, pivot);
        double le = vec3_length(to_end), lt = vec3_length(to_target);
        /* a zero-length arm or a target on the pivot gives no direction */
        if (le < 1e-12 || lt < 1e-12)
            continue;
        if (chain->pivot_limit[i] == NULL) {
            /* an unlimited pivot turns once per sweep: D_i = dq, and W_i
             * waits for the flush too; the turn lays pivot→end along
             * pivot→target, so the end is there, |pivot→end| away */
            double *turn = chain->sweep_turns + 4 * i, *moved = chain->points + 3 * p;
            if (!turn_between(turn, to_end, le, to_target, lt))
                quat_from_to(turn, to_end, to_target);
            vec3_scale(to_target, to_target, le / lt);
            vec3_add(moved, pivot, to_target);
            continue;
        }
        double axis[3];
        if (i > 0 && ik_hinge_axis(chain, i, axis)) {
            /* the pivot above aims next: no undo, the distance is the aim */
            match_distance(chain, i, axis, target);
            continue;
        }
        double error_before = ik_end_error(chain, target);
        turn_state state;
        turn_save(chain, i, &state);
        if (ik_hinge_axis(chain, i, axis)) {
            /* a hinge turns about its axis only: the best turn about it */
            if (!hinge_turn(dq, axis, to_end, to_target, true))
                continue;
        } else if (!turn_between(dq, to_end, le, to_target, lt)) {
            quat_from_to(dq, to_end, to_target);
        }
        ik_turn_deferred(chain, i, dq);
        ik_limit_pivot(chain, i);
        /* a turn its limit cut short can leave the end farther away than
         * before: then it is undone (without limits a turn never does) */
        if (ik_end_error(chain, target) > error_before)
            turn_restore(chain, i, &state);
    }
    ik_sweep_flush(chain);
}

/* ======================================================================
 * the common case: no pivot has a limit
 *
 * Then no turn is ever undone or clamped and nothing reads a body rotation
 * during a sweep, so a sweep needs only the pivot points (which hold still
 * through it: turning pivot i moves the pivots after i and the end, and
 * the sweep has visited those already) and the end point. Turning pivot i
 * lays pivot→end along pivot→target, so the end moves to
 *     Z_i + (Z_t - Z_i)·|a|/|b|,   a = end - Z_i, b = target - Z_i,
 * and the turn D_i itself, the half-vector quaternion
 *     D_i = (a × b, |a||b| + a·b) / |…|,
 * is only stored, for the flush to compose: W_m = D_0·…·D_m·W_m and
 * Z_{m+1} = Z_m + W_m·(Z0_{m+1} - Z0_m), once per sweep. The end is carried
 * from sweep to sweep; when the error says stop (or the budget ends), the
 * end is put back from the rotations and judged again, so the reported
 * error is the output pose's. Same turns, same order as ik_ccd_sweep;
 * test_ik_ccd.c compares both with the eager sweep.
 * ====================================================================== */
static void solve_unlimited(ik_chain *chain, const double target_in[3], int max_iterations,
                            double tolerance, ik_result *result)
{
    const int p = chain->pivot_count;
    double *restrict points = chain->points;
    double *restrict rotations = chain->body_rotations;
    double *restrict turns = chain->sweep_turns;
    double *restrict inverse_reach = chain->work; /* p: 1 / |target - Z_i| this sweep */
    const double *restrict links0 = chain->links0;
    const double tx = target_in[0], ty = target_in[1], tz = target_in[2];
    const double stall = ik_stall_bound(chain);
    double ex = points[3 * p], ey = points[3 * p + 1], ez = points[3 * p + 2];
    double error = result->error;
    int iteration = 0;
    while (iteration < max_iterations) {
        /* the pivots hold still through the sweep, so their distances to
         * the target do too; only the end moves from turn to turn */
        for (int i = 0; i < p; i++) {
            const double *z = points + 3 * i;
            double bx = tx - z[0], by = ty - z[1], bz = tz - z[2];
            inverse_reach[i] = 1.0 / sqrt(bx * bx + by * by + bz * bz);
        }
        for (int i = p - 1; i >= 0; i--) {
            const double *z = points + 3 * i;
            double *d = turns + 4 * i;
            double ax = ex - z[0], ay = ey - z[1], az = ez - z[2];
            double bx = tx - z[0], by = ty - z[1], bz = tz - z[2];
            double la = sqrt(ax * ax + ay * ay + az * az), inv_lb = inverse_reach[i];
            /* a zero-length arm or a target on the pivot gives no direction */
            if (!(la >= 1e-12 && inv_lb <= 1e12)) {
                quat_identity(d);
                continue;
            }
            /* (f × u, 1 + f·u) for the unit directions f, u: the turn
             * from f to u, |.|² = 2 (1 + f·u) = |f + u|² (ik_ccd.c's
             * turn_between up to the scale); normalised from its own
             * parts, so it is unit to rounding even near a half turn */
            double inv_ab = inv_lb / la;
            double qx = (ay * bz - az * by) * inv_ab, qy = (az * bx - ax * bz) * inv_ab;
            double qz = (ax * by - ay * bx) * inv_ab;
            double qw = 1.0 + (ax * bx + ay * by + az * bz) * inv_ab;
            if (2.0 * qw >= 1e-8) {
                double r = 1.0 / sqrt(qx * qx + qy * qy + qz * qz + qw * qw);
                d[0] = qx * r;
                d[1] = qy * r;
                d[2] = qz * r;
                d[3] = qw * r;
            } else { /* within 0.01° of a half turn: no half vector */
                double a[3] = {ax, ay, az}, b[3] = {bx, by, bz};
                quat_from_to(d, a, b);
            }
            double scale = la * inv_lb; /* |a| / |b| */
            ex = z[0] + bx * scale;
            ey = z[1] + by * scale;
            ez = z[2] + bz * scale;
        }
        /* the flush: every body's rotation and the pivots from them */
        double carry[4];
        quat_copy(carry, turns);
        for (int m = 0; m < p; m++) {
            double *w = rotations + 4 * m;
            if (m > 0)
                quat_mul(carry, carry, turns + 4 * m);
            quat_mul(w, carry, w);
            if (m + 1 < p) {
                double link[3];
                quat_rotate(link, w, links0 + 3 * m);
                vec3_add(points + 3 * (m + 1), points + 3 * m, link);
            }
        }
        double previous = error;
        error = sqrt((ex - tx) * (ex - tx) + (ey - ty) * (ey - ty) + (ez - tz) * (ez - tz));
        bool last = iteration + 1 == max_iterations;
        bool stop = ik_should_stop(error, previous, iteration, tolerance, stall);
        if (stop || last) {
            /* the end the output pose has, from the rotations, decides */
            double link[3];
            quat_rotate(link, rotations + 4 * (p - 1), links0 + 3 * (p - 1));
            ex = points[3 * (p - 1)] + link[0];
            ey = points[3 * (p - 1) + 1] + link[1];
            ez = points[3 * (p - 1) + 2] + link[2];
            error = sqrt((ex - tx) * (ex - tx) + (ey - ty) * (ey - ty) + (ez - tz) * (ez - tz));
            stop = ik_should_stop(error, previous, iteration, tolerance, stall);
        }
        if (result->trace)
            result->trace[iteration] = error;
        iteration++;
        if (stop || last)
            break;
    }
    points[3 * p] = ex;
    points[3 * p + 1] = ey;
    points[3 * p + 2] = ez;
    result->iterations = iteration;
    result->error = error;
    result->reached = error <= tolerance;
}

/* ======================================================================
 * short chains without limits: the base pivot's turn moves the target
 *
 * CCD without limits is the same algorithm in any frame turned about the
 * base point Z_0 (Z_0 never moves, nothing before pivot 0 turns), so the
 * turn at pivot 0 is not applied to the chain: the chain stays in a
 * WORKING frame and the target is turned back instead, T' - Z_0 =
 * R_0⁻¹ (T - Z_0), which is |T - Z_0| along the direction R_0 turned onto
 * the target's (a_0 below). The working frame's rotation from the world
 * frame, G, takes R_0 on the right each sweep; the world rotation of body
 * m is G·W_m, and W_0 = I for good. A sweep then turns pivots p-1 .. 1 in
 * the working frame, and needs:
 *  - the distances r_i = |end - Z_i| at each turn, a scalar recurrence:
 *    turning pivot i lays the end along u_i (the unit direction from Z_i
 *    to the target) at its distance r_i, so at pivot i - 1 the end is at
 *    a_{i-1} = c_{i-1} + r_i u_i from Z_{i-1} (c_m = Z_{m+1} - Z_m, whose
 *    length L_m is the input pose's) and
 *        r_{i-1}² = L_{i-1}² + r_i² + 2 r_i (c_{i-1}·u_i),  r_{p-1} = L_{p-1};
 *    the pivots hold still through a sweep, so every u_i is known at its
 *    start, and the error after it is | |T - Z_0| - r_0 | (the end lies
 *    on the ray from Z_0 through the target);
 *  - the links c_i .. c_{p-2} turned by each turn (the least rotation
 *    from a_i to u_i, applied to a vector v as the two reflections
 *        v + (2 (a·v) / r) u - (h·v) h / (r (r + a·u)),  h = a + r u,
 *    no square root), the last link from the end: c_{p-1} = a_0 -
 *    (Z_{p-1} - Z_0);
 *  - the turns as quaternions only for the rotations, composed off the
 *    chain of dependent steps: D_i = (a_i × u_i, r_i + a_i·u_i) / (2 r_i),
 *    of length cos(θ_i / 2) <= 1, so the products W_m = D_1 ⋯ D_m · W_m
 *    and G = G·D_0 shrink; they are composed every sweep and normalised
 *    every 32 / p sweeps (before they could underflow) and at the end.
 * Each sweep's dependent steps are the p - 1 square roots of the
 * recurrence and one for the last pivot's distance to the target, where
 * the deferred sweep had two per turn and a chain of quaternion products
 * before the next sweep could start. The square roots and divisions that
 * do not wait for each other go two to a vector instruction (SQRTPD,
 * DIVPD): the |b_i| two at a time, and 1 / r_{i-1}² with the middle pivot
 * i's 1 / (r_i · r_i (1 + cos θ_i)), which are ready together; r_{p-1} is
 * L_{p-1} itself and 1 / L_{p-1}² a constant of the solve: 10 divider
 * operations a sweep for p = 4 (5 roots, 5 divisions). What bounds a
 * sweep on the CPUs measured is its arithmetic rather than this chain:
 * cutting the chain (an experiment) left a 110-sweep solve's time as it
 * was. The
 * link rotations are O(p²) per sweep, so this is for chains of at most
 * SHORT_PIVOTS pivots; a zero distance (an end or a target on a pivot)
 * hands the solve to the general sweep. Same turns in the same order as
 * ik_ccd_sweep (the test of test_ik_ccd.c compares both with the eager
 * sweep).
 * ====================================================================== */
enum { SHORT_PIVOTS = 8 };

/* solve_short_p and its helpers are inlined into one copy per chain length */
#if defined(__GNUC__)
#define SHORT_INLINE static inline __attribute__((always_inline))
#define SHORT_UNROLL _Pragma("GCC unroll 8")
#else
#define SHORT_UNROLL
#define SHORT_INLINE static inline
#endif

/* Vectors of two and four doubles for the short solve (GCC's vector
 * extension: one instruction per operation where the target has such
 * vectors, two or four where it has narrower ones). */
#if defined(__GNUC__)
typedef double short_pair __attribute__((vector_size(16)));

typedef double short_quad __attribute__((vector_size(32)));
typedef long long short_quad_bits __attribute__((vector_size(32)));

/* quat_mul(dst, a, b) for the short solve on one vector (x, y, z, w): each
 * lane forms the same products and sums them in the same order as
 * quat_mul, a difference as the sum of a negated product (exact), so the
 * result is the same to the bit, in a quarter of the arithmetic:
 *     a3 (b0, b1, b2, b3) + a0 (b3, -b2, b1, -b0) + a1 (b2, b3, -b0, -b1)
 *     + a2 (-b1, b0, b3, -b2)
 * The sign flips are logic operations (off the multipliers). With AVX2,
 * one multiply and three fused steps where the (x, y), (z, w) pairs it
 * replaced took two and six: 0.96..0.97x the time of a solve (the short
 * solve composes 2p - 2 products a sweep); where the target's vectors are
 * narrower (the portable build: SSE2 pairs), GCC splits each operation. */
SHORT_INLINE void short_quat_mul(double dst[4], const double a[4], const double b[4])
{
    const long long s = (long long)(1ULL << 63);
    const short_quad_bits sign0 = {0, s, 0, s}, sign1 = {0, 0, s, s}, sign2 = {s, 0, 0, s};
    short_quad q;
    memcpy(&q, b, sizeof q);
    short_quad p0 = (short_quad)((short_quad_bits)__builtin_shufflevector(q, q, 3, 2, 1, 0) ^ sign0);
    short_quad p1 = (short_quad)((short_quad_bits)__builtin_shufflevector(q, q, 2, 3, 0, 1) ^ sign1);
    short_quad p2 = (short_quad)((short_quad_bits)__builtin_shufflevector(q, q, 1, 0, 3, 2) ^ sign2);
    short_quad a0 = {a[0], a[0], a[0], a[0]}, a1 = {a[1], a[1], a[1], a[1]};
    short_quad a2 = {a[2], a[2], a[2], a[2]}, a3 = {a[3], a[3], a[3], a[3]};
    short_quad r = a3 * q + a0 * p0 + a1 * p1 + a2 * p2;
    memcpy(dst, &r, sizeof r);
}
/* element-wise square root of a pair: one SQRTPD for two roots (no errno) */
SHORT_INLINE short_pair short_sqrt(short_pair v)
{
#if defined(__SSE2__)
    return __builtin_ia32_sqrtpd(v);
#else
    return (short_pair){sqrt(v[0]), sqrt(v[1])};
#endif
}

/* root = (sqrt x0, sqrt x1), inverse = (1 / x0, 1 / x1): one vector square
 * root and one vector division for independent pairs */
SHORT_INLINE void short_roots2(double root[2], double inverse[2], double x0, double x1)
{
    short_pair x = {x0, x1}, rt = short_sqrt(x), inv = 1.0 / x;
    memcpy(root, &rt, sizeof rt);
    memcpy(inverse, &inv, sizeof inv);
}

/* (n0 / x0, n1 / x1) by one vector division */
SHORT_INLINE void short_divide2(double quotient[2], double n0, double x0, double n1, double x1)
{
    short_pair q = (short_pair){n0, n1} / (short_pair){x0, x1};
    memcpy(quotient, &q, sizeof q);
}

/* norm = (sqrt x0, sqrt x1), scale = 1 / norm, as quat_normalize's n and s */
SHORT_INLINE void short_norms2(double norm[2], double scale[2], double x0, double x1)
{
    short_pair n = short_sqrt((short_pair){x0, x1}), s = 1.0 / n;
    memcpy(norm, &n, sizeof n);
    memcpy(scale, &s, sizeof s);
}

/* sqrt(x): one SQRTSD (the Makefile builds this file with -fno-math-errno,
 * so there is no errno branch), with no copy of x into a pair before it */
SHORT_INLINE double short_root(double x)
{
    return sqrt(x);
}
#else
#define short_quat_mul quat_mul

SHORT_INLINE void short_roots2(double root[2], double inverse[2], double x0, double x1)
{
    root[0] = sqrt(x0);
    root[1] = sqrt(x1);
    inverse[0] = 1.0 / x0;
    inverse[1] = 1.0 / x1;
}

SHORT_INLINE void short_divide2(double quotient[2], double n0, double x0, double n1, double x1)
{
    quotient[0] = n0 / x0;
    quotient[1] = n1 / x1;
}

SHORT_INLINE void short_norms2(double norm[2], double scale[2], double x0, double x1)
{
    norm[0] = sqrt(x0);
    norm[1] = sqrt(x1);
    scale[0] = 1.0 / norm[0];
    scale[1] = 1.0 / norm[1];
}

SHORT_INLINE double short_root(double x)
{
    return sqrt(x);
}
#endif

/* dst = q · scale, q's norm given; a zero quaternion becomes the identity
 * (quat_normalize's tail) */
SHORT_INLINE void short_scale_unit(double dst[4], const double q[4], double norm, double scale)
{
    if (norm < 1e-300) {
        quat_identity(dst);
        return;
    }
    dst[0] = q[0] * scale;
    dst[1] = q[1] * scale;
    dst[2] = q[2] * scale;
    dst[3] = q[3] * scale;
}

/* The pose of the working state (G and the W_m of any length, W_0 = I):
 * body_rotations = G·W_m scaled to unit length as quat_normalize does (two
 * norms to a vector root and division), points from them
 * (Z_{m+1} = Z_m + W_m·(Z0_{m+1} - Z0_m)), the end included. */
SHORT_INLINE void short_pose(ik_chain *chain, const double g[4], const double (*w)[4],
                             const int p)
{
    double q[SHORT_PIVOTS][4], squared[SHORT_PIVOTS];
    SHORT_UNROLL
    for (int m = 0; m < p; m++) {
        if (m == 0)
            quat_copy(q[0], g);
        else
            short_quat_mul(q[m], g, w[m]);
        squared[m] = q[m][0] * q[m][0] + q[m][1] * q[m][1] + q[m][2] * q[m][2] +
                     q[m][3] * q[m][3];
    }
    SHORT_UNROLL
    for (int m = 0; m < p; m += 2) {
        double norm[2], scale[2];
        short_norms2(norm, scale, squared[m], squared[m + 1 < p ? m + 1 : m]);
        short_scale_unit(chain->body_rotations + 4 * m, q[m], norm[0], scale[0]);
        if (m + 1 < p)
            short_scale_unit(chain->body_rotations + 4 * (m + 1), q[m + 1], norm[1], scale[1]);
    }
    SHORT_UNROLL
    for (int m = 0; m < p; m++) {
        double link[3];
        quat_rotate(link, chain->body_rotations + 4 * m, chain->links0 + 3 * m);
        vec3_add(chain->points + 3 * (m + 1), chain->points + 3 * m, link);
    }
}

/* The rest of a solve by the general sweep, from iteration `iteration`. */
static void general_sweeps(ik_chain *chain, const double target[3], int iteration,
                           int max_iterations, double tolerance, ik_result *result)
{
    for (; iteration < max_iterations; iteration++) {
        ik_ccd_sweep(chain, target);
        if (ik_record(chain, target, iteration, tolerance, result))
            return;
    }
}

/* Compose one sweep's turns d[i] = D_i into the working rotations:
 * W_m = D_1 ⋯ D_m · W_m (m >= 1) and G = G · D_0. */
SHORT_INLINE void short_compose(const int p, double (*w)[4], double g[4], const double (*d)[4])
{
    double carry[4];
    SHORT_UNROLL
    for (int m = 1; m < p; m++) {
        if (m == 1)
            quat_copy(carry, d[1]);
        else
            short_quat_mul(carry, carry, d[m]);
        short_quat_mul(w[m], carry, w[m]);
    }
    short_quat_mul(g, g, d[0]);
}

/* Rescale the composed rotations to unit length (the products only
 * shrink: |D_i| <= 1). */
SHORT_INLINE void short_normalize(const int p, double (*w)[4], double g[4])
{
    quat_normalize(g, g);
    SHORT_UNROLL
    for (int m = 1; m < p; m++)
        quat_normalize(w[m], w[m]);
}

/* The solve for a chain of p pivots; always inlined into one copy per p
 * (solve_short below), where the constant p lets the compiler unroll every
 * loop and keep the short arrays in registers. */
SHORT_INLINE void solve_short_p(ik_chain *chain, const double target[3], int max_iterations,
                                double tolerance, ik_result *result, const int p)
{
    /* sweeps between normalisations of the rotations: each |D_i|² is at least
     * 0.25e-8 (a nearer half turn goes to the general sweep), so 32
     * turns shrink a unit product's squared norm to no less than 5.4e-276
     * (its norm to 2.3e-138), far above the smallest double (2.2e-308)
     * and quat_normalize's cut-off; a sweep puts at most p - 1 turns into a
     * W_m (D_1 .. D_m) and one into G */
    enum { CHUNK = 32 };
    const int chunk = p > 1 ? CHUNK / (p - 1) : CHUNK;
    const double *z0 = chain->points;
    const double stall = ik_stall_bound(chain);
    double c[SHORT_PIVOTS][3];          /* links, working frame */
    double w[SHORT_PIVOTS][4];          /* W_m, working frame (w[0] unused: I) */
    double u[SHORT_PIVOTS][3];          /* unit Z_i → target */
    double r[SHORT_PIVOTS];             /* |end - Z_i| at pivot i's turn */
    double squared[SHORT_PIVOTS];       /* r_i², the x whose root r_i is */
    double half_inverse_x[SHORT_PIVOTS]; /* 1 / (2 r_i²) */
    double g[4] = {0.0, 0.0, 0.0, 1.0};
    double tw[3];                       /* target - Z_0, working frame */
    vec3_sub(tw, target, z0);
    const double reach = vec3_length(tw);
    SHORT_UNROLL
    for (int m = 0; m < p; m++) {
        vec3_copy(c[m], chain->links0 + 3 * m);
        quat_identity(w[m]);
    }
    double error = result->error;
    int iteration = 0, pending = 0;
    if (!(reach >= 1e-12)) {
        general_sweeps(chain, target, 0, max_iterations, tolerance, result);
        return;
    }
    const double inverse_reach = 1.0 / reach;
    const double last_length = chain->link_lengths[p - 1];
    const double last_squared = last_length * last_length, last_half_inverse = 0.5 / last_squared;
    const double twice_reach = 2.0 * reach;
    const bool last_short = !(last_length >= 1e-12);
    while (iteration < max_iterations) {
        /* the target's direction from each pivot (they hold still), u_i =
         * b_i / |b_i|, b_i = target - Z_i, with the division beside the
         * square root; the recurrence needs c_{i-1}·u_i = (c_{i-1}·b_i)/|b_i|,
         * so the dot product does not wait for u_i */
        double at[3] = {0.0, 0.0, 0.0}; /* Z_i - Z_0 */
        double twice_along[SHORT_PIVOTS]; /* 2 c_{i-1}·u_i, i < p - 1 (lead below for p - 1) */
        double b[SHORT_PIVOTS][3];
        double q[SHORT_PIVOTS];          /* |b_i|² */
        double root_q[SHORT_PIVOTS], inverse_q[SHORT_PIVOTS];
        bool degenerate = false;
        vec3_scale(u[0], tw, inverse_reach);
        SHORT_UNROLL
        for (int i = 1; i < p; i++) {
            vec3_add(at, at, c[i - 1]);
            vec3_sub(b[i], tw, at);
            q[i] = vec3_dot(b[i], b[i]);
            degenerate |= !(q[i] >= 1e-24);
        }
        /* the roots and reciprocals two at a time (independent of each
         * other), from the last pivot's, which the recurrence waits for:
         * the square roots and divisions share one unit, which takes the
         * oldest first */
        SHORT_UNROLL
        for (int i = p - 1; i >= 1; i -= 2) {
            double root[2], inverse[2];
            short_roots2(root, inverse, q[i], q[i > 1 ? i - 1 : i]);
            root_q[i] = root[0];
            inverse_q[i] = inverse[0];
            if (i > 1) {
                root_q[i - 1] = root[1];
                inverse_q[i - 1] = inverse[1];
            }
        }
        /* r_{p-1} (2 c_{p-2}·u_{p-1}) = |b_{p-1}| · lead: lead is ready
         * before the root, which the recurrence then needs one fused step
         * after (it starts every sweep's chain of roots) */
        double lead = 0.0;
        SHORT_UNROLL
        for (int i = 1; i < p; i++) {
            double inverse_b = root_q[i] * inverse_q[i];
            double twice_cb = 2.0 * vec3_dot(c[i - 1], b[i]);
            if (i < p - 1)
                twice_along[i] = twice_cb * inverse_b;
            else
                lead = (last_length * twice_cb) * inverse_q[i];
            vec3_scale(u[i], b[i], inverse_b);
        }
        /* the distances, end to base: r_{p-1} is the last link's length
         * (that link is laid along u_{p-1} by the last pivot's turn, whatever
         * its direction was), then r_i from r_{i+1}: r_i² enters the next
         * step as the x it is the root of, and 2 c·u_i is ready before
         * r_i, so from one square root to the next there is one fused
         * step. A negative x (rounding, r_i ~ 0) gives a NaN r_i, which
         * the zero-distance test catches with the zero. */
        squared[p - 1] = last_squared;
        r[p - 1] = last_length;
        degenerate |= last_short;
        SHORT_UNROLL
        for (int i = p - 2; i >= 0; i--) {
            double x = (vec3_dot(c[i], c[i]) + squared[i + 1]) +
                       (i == p - 2 ? root_q[p - 1] * lead : r[i + 1] * twice_along[i + 1]);
            squared[i] = x;
            r[i] = short_root(x);
            degenerate |= !(r[i] >= 1e-12);
        }
        /* the end's offset a_i from each pivot at its turn (the links are
         * turned only by turns at or before their own pivot, which come
         * after it), s_i = a_i·u_i (ready before r_i) and r_i (1 + cos θ_i)
         * = r_i + s_i, θ_i the turn's angle */
        double a[SHORT_PIVOTS][3], along_u[SHORT_PIVOTS], cosine_r[SHORT_PIVOTS];
        vec3_copy(a[p - 1], c[p - 1]);
        SHORT_UNROLL
        for (int i = 0; i < p - 1; i++) {
            a[i][0] = c[i][0] + r[i + 1] * u[i + 1][0];
            a[i][1] = c[i][1] + r[i + 1] * u[i + 1][1];
            a[i][2] = c[i][2] + r[i + 1] * u[i + 1][2];
        }
        SHORT_UNROLL
        for (int i = 0; i < p; i++) {
            along_u[i] = vec3_dot(a[i], u[i]);
            cosine_r[i] = r[i] + along_u[i];
            /* within 0.01° of a half turn the half vector has no direction */
            degenerate |= !(cosine_r[i] >= 0.5e-8 * r[i]);
        }
        /* 1 / (2 r_i²) (the 1/2 of the turns below, exact in the
         * numerator), and for the middle pivots 1 / (r_i · r_i (1 + cos
         * θ_i)) from its denominator r_i² + r_i s_i, one fused step after
         * r_i: r_{i-1}'s and the middle pivot i's are ready together, so
         * they go in one division; r_{p-2}'s alone, r_{p-1}'s is fixed */
        double across_scale[SHORT_PIVOTS];
        half_inverse_x[p - 1] = last_half_inverse;
        if (p >= 2)
            half_inverse_x[p - 2] = 0.5 / squared[p - 2];
        SHORT_UNROLL
        for (int i = p - 2; i >= 1; i--) {
            double quotient[2];
            short_divide2(quotient, 0.5, squared[i - 1], 1.0, squared[i] + r[i] * along_u[i]);
            half_inverse_x[i - 1] = quotient[0];
            across_scale[i] = quotient[1];
        }
        /* the turns' quaternions, for the rotations only; |D_i|² =
         * (1 + cos θ_i) / 2 */
        double d[SHORT_PIVOTS][4], half[SHORT_PIVOTS];
        SHORT_UNROLL
        for (int i = 0; i < p; i++) {
            half[i] = r[i] * half_inverse_x[i]; /* 1 / (2 r) */
            d[i][0] = (a[i][1] * u[i][2] - a[i][2] * u[i][1]) * half[i];
            d[i][1] = (a[i][2] * u[i][0] - a[i][0] * u[i][2]) * half[i];
            d[i][2] = (a[i][0] * u[i][1] - a[i][1] * u[i][0]) * half[i];
            d[i][3] = cosine_r[i] * half[i];
        }
        /* the links turned by the turns at pivots p-2 .. 1, each by two
         * reflections: v + (2 a·v / r) u - (h·v) h / (r (r + a·u)), with
         * h·v = a·v + r (u·v) and (h·v) h formed before the scale is */
        SHORT_UNROLL
        for (int i = p - 2; i >= 1; i--) {
            double z = across_scale[i], twice = 4.0 * half[i], h[3]; /* 2 / r */
            h[0] = a[i][0] + r[i] * u[i][0];
            h[1] = a[i][1] + r[i] * u[i][1];
            h[2] = a[i][2] + r[i] * u[i][2];
            SHORT_UNROLL
            for (int m = i; m < p - 1; m++) {
                double *v = c[m];
                double toward_a = vec3_dot(a[i], v);
                double across_h = toward_a + r[i] * vec3_dot(u[i], v);
                double toward = twice * toward_a, hh[3];
                vec3_scale(hh, h, across_h);
                v[0] = (v[0] + toward * u[i][0]) - z * hh[0];
                v[1] = (v[1] + toward * u[i][1]) - z * hh[1];
                v[2] = (v[2] + toward * u[i][2]) - z * hh[2];
            }
        }
        /* the last link from the end; the target turned back */
        double at_last[3] = {0.0, 0.0, 0.0};
        SHORT_UNROLL
        for (int m = 0; m < p - 1; m++)
            vec3_add(at_last, at_last, c[m]);
        vec3_sub(c[p - 1], a[0], at_last);
        vec3_scale(tw, a[0], r[0] * (twice_reach * half_inverse_x[0]));
        if (degenerate) {
            /* an end or the target on a pivot (no direction to turn to), or
             * a near half turn: the general sweep from here, from the
             * rotations before this sweep (its links, target and turns above,
             * which may be NaN, are dropped; tested here rather than before
             * them, the sweep's work does not wait behind the branch in the
             * compiled loop: 0.7% a solve) */
            short_pose(chain, g, w, p);
            result->error = error;
            general_sweeps(chain, target, iteration, max_iterations, tolerance, result);
            return;
        }
        short_compose(p, w, g, (const double (*)[4])d);
        double previous = error;
        error = fabs(reach - r[0]);
        bool final = iteration + 1 == max_iterations;
        bool stop = ik_should_stop(error, previous, iteration, tolerance, stall);
        pending++;
        if (stop || final) {
            /* the end the output pose has, from the rotations, decides */
            short_pose(chain, g, w, p);
            error = vec3_distance(chain->points + 3 * p, target);
            stop = ik_should_stop(error, previous, iteration, tolerance, stall);
        }
        if (pending == chunk && !(stop || final)) {
            short_normalize(p, w, g);
            pending = 0;
        }
        if (result->trace)
            result->trace[iteration] = error;
        iteration++;
        if (stop || final)
            break;
    }
    result->iterations = iteration;
    result->error = error;
    result->reached = error <= tolerance;
}

/* The body of solve_short and of its FMA twin: one inlined copy of
 * solve_short_p per chain length, 1 .. SHORT_PIVOTS pivots (ik_chain_new
 * makes no chain of none). */
#define SHORT_BY_LENGTH()                                                                  \
    switch (chain->pivot_count) {                                                          \
    case 1: solve_short_p(chain, target, max_iterations, tolerance, result, 1); return;   \
    case 2: solve_short_p(chain, target, max_iterations, tolerance, result, 2); return;   \
    case 3: solve_short_p(chain, target, max_iterations, tolerance, result, 3); return;   \
    case 4: solve_short_p(chain, target, max_iterations, tolerance, result, 4); return;   \
    case 5: solve_short_p(chain, target, max_iterations, tolerance, result, 5); return;   \
    case 6: solve_short_p(chain, target, max_iterations, tolerance, result, 6); return;   \
    case 7: solve_short_p(chain, target, max_iterations, tolerance, result, 7); return;   \
    case 8: solve_short_p(chain, target, max_iterations, tolerance, result, 8); return;   \
    default: return;                                                                       \
    }

/* The short solve for the baseline target. */
static void solve_short(ik_chain *chain, const double target[3], int max_iterations,
                        double tolerance, ik_result *result)
{
    SHORT_BY_LENGTH();
}

/* The same solve on x86-64 CPUs with AVX2 and FMA (chosen at run time by
 * fk_block_avx2_available, the check fk.c's kernels use): compiled for
 * AVX2 and FMA, with floating-point contraction on for this file (the
 * Makefile's FILE_CFLAGS of ik_ccd.c: -ffp-contract=fast, which changes
 * nothing in the code for the baseline target, since it has no FMA to
 * contract into), so each a·b + c of the sweep is one fused step with one
 * rounding, and the dependent chain from one sweep's roots to the next
 * sweep's is shorter. Results differ from the portable build's in the
 * last bits only (the tests of test_ik_ccd.c hold for both). GCC only,
 * the compiler the Makefile's flags are for. */
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__)
#define SHORT_FMA 1
__attribute__((target("avx2,fma")))
static void solve_short_fma(ik_chain *chain, const double target[3], int max_iterations,
                            double tolerance, ik_result *result)
{
    SHORT_BY_LENGTH();
}

/* The FMA solve again, for CPUs that also have AVX-512 (F and VL): the
 * same scalar and two-lane instructions, but in their EVEX encodings, which
 * reach 32 vector registers instead of 16. The sweep of a 4-pivot chain
 * keeps more values live than 16 registers hold, and the AVX2 build spills
 * them: about a third of its loop's instructions are moves to and from the
 * stack (callgrind), and each spill on the dependent chain adds a store
 * and a load to it. No 512-bit instruction is used (no frequency licence
 * to pay on the CPUs that have one). Measured per solve against the AVX2
 * build in the same command (bench/bench_peers ccd, alternated): 0.94 ..
 * 0.95x. Same arithmetic as solve_short_fma, to the compiler's choices of
 * contraction (the tests of test_ik_ccd.c hold for all three builds). */
__attribute__((target("avx2,fma,avx512f,avx512vl")))
static void solve_short_evex(ik_chain *chain, const double target[3], int max_iterations,
                             double tolerance, ik_result *result)
{
    SHORT_BY_LENGTH();
}

static bool short_evex_available(void)
{
    return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vl");
}
#endif

void ik_solve_ccd(ik_chain *chain, const ik_options *options, const double target[3],
                  int max_iterations, double tolerance, ik_result *result)
{
    if (result->reached)
        return;
    bool limited = false;
    for (int i = 0; i < chain->pivot_count; i++)
        limited |= chain->pivot_limit[i] != NULL;
    if (!limited && !chain->reference_sweep && chain->pivot_count <= SHORT_PIVOTS) {
#ifdef SHORT_FMA
        if (!chain->portable_short && fk_block_avx2_available()) {
            if (!chain->avx2_short && short_evex_available())
                solve_short_evex(chain, target, max_iterations, tolerance, result);
            else
                solve_short_fma(chain, target, max_iterations, tolerance, result);
            return;
        }
#endif
        solve_short(chain, target, max_iterations, tolerance, result);
        return;
    }
    if (!limited && !chain->reference_sweep) {
        solve_unlimited(chain, target, max_iterations, tolerance, result);
        return;
    }
    for (int iteration = 0; iteration < max_iterations; iteration++) {
        ik_ccd_sweep(chain, target);
        if (ik_record(chain, target, iteration, tolerance, result)) {
            /* stalled short of the target against a limit (the sweep
             * turns one joint at a time, and a clamped joint can hold
             * every other one where it is): the remaining iterations
             * are DLS steps, which move all joints at once */
            if (!result->reached && options->limit_count > 0) {
                /* from the input pose (clamped), not from where CCD got stuck */
                int p = chain->pivot_count;
                memcpy(chain->points, chain->points0, (size_t)(p + 1) * 3 * sizeof(double));
                for (int i = 0; i < p; i++)
                    quat_identity(chain->body_rotations + 4 * i);
                ik_limit_all(chain);
                ik_solve_dls(chain, options, target, max_iterations, tolerance, result);
            }
            return;
        }
    }
}

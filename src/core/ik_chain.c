/* ik_chain.c - chains along the tree path, bodies, limits, and the solve
 * driver that turns a solver's pivot rotations back into a pose. */
#include "ik_internal.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "quat.h"

/* ======================================================================
 * names
 * ====================================================================== */

static const char *const solver_names[IK_SOLVER_COUNT] = {"ccd", "fabrik", "dls", "two_bone"};

const char *ik_solver_name(ik_solver solver)
{
    return (unsigned)solver < IK_SOLVER_COUNT ? solver_names[solver] : "unknown";
}

int ik_solver_parse(const char *name)
{
    for (int i = 0; i < IK_SOLVER_COUNT; i++)
        if (strcmp(name, solver_names[i]) == 0)
            return i;
    return -1;
}

/* ======================================================================
 * building a chain
 * ====================================================================== */


static int depth_of(const bvh_clip *clip, int j)
{
    int depth = 0;
    for (int p = clip->joints[j].parent; p >= 0; p = clip->joints[p].parent)
        depth++;
    return depth;
}

void ik_chain_free(ik_chain *chain)
{
    if (chain == NULL)
        return;
    free(chain->path);
    free(chain->pivot_joint);
    free(chain->pivot_parent_frame);
    free(chain->pivot_child_frame);
    free(chain->pivot_climbing);
    free(chain->joint_body);
    free(chain->local_joints);
    free(chain->changed_joints);
    free(chain->moving_roots);
    free(chain->root_translates);
    free(chain->root_rotates);
    free(chain->changed_kind);
    free(chain->changed_parent);
    free(chain->changed_body);
    free(chain->root_offsets);
    free(chain->changed_identity);
    free(chain->memo_unit_rotations);
    free(chain->global_positions);
    free(chain->global_orientations);
    free(chain->points); /* and body_rotations, which follow in its block */
    free(chain->points0); /* and the identities after it */
    free(chain->link_lengths);
    free(chain->work);
    free(chain->pivot_limit);
    free(chain->sweep_turns);
    free(chain->links0);
    free(chain->memo_rotations);
    free(chain->memo_translations);
    free(chain->limit_tan_degrees);
    free(chain->limit_tans);
    free(chain->limit_tan_valid);
    free(chain->clamp_limited);
    free(chain->clamp_limits);
    free(chain->clamp_state);
    free(chain);
}

int ik_chain_new(const bvh_clip *clip, int start_joint, int end_joint, ik_chain **chain_out,
                 bvhd_error *err)
{
    *chain_out = NULL;
    int joints = clip->joint_count;
    if (start_joint < 0 || start_joint >= joints || end_joint < 0 || end_joint >= joints)
        return bvhd_error_set(err, BVHD_E_NOT_FOUND, 0, 0, "joint index out of range");
    if (start_joint == end_joint)
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0,
                              "start and end are the same joint '%s'",
                              clip->joints[start_joint].name);

    /* the path: climb from the deeper joint until both meet */
    int a = start_joint, b = end_joint;
    int da = depth_of(clip, a), db = depth_of(clip, b);
    int up_count = 0, down_count = 0;
    int *up = malloc((size_t)(da + 1) * sizeof *up);     /* start .. turn */
    int *down = malloc((size_t)(db + 1) * sizeof *down); /* end .. turn (reversed) */
    if (up == NULL || down == NULL) {
        free(up);
        free(down);
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    }
    while (da > db) { up[up_count++] = a; a = clip->joints[a].parent; da--; }
    while (db > da) { down[down_count++] = b; b = clip->joints[b].parent; db--; }
    while (a != b && a >= 0 && b >= 0) {
        up[up_count++] = a;
        down[down_count++] = b;
        a = clip->joints[a].parent;
        b = clip->joints[b].parent;
    }
    if (a < 0 || b < 0 || a != b) {
        free(up);
        free(down);
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0,
                              "'%s' and '%s' are in different skeletons (no path between them)",
                              clip->joints[start_joint].name, clip->joints[end_joint].name);
    }
    up[up_count++] = a; /* the turning point */

    ik_chain *chain = calloc(1, sizeof *chain);
    if (chain == NULL) {
        free(up);
        free(down);
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    }
    chain->clip = clip;
    int n = up_count + down_count; /* path joints */
    chain->path_count = n;
    chain->path = malloc((size_t)n * sizeof *chain->path);
    chain->joint_body = malloc((size_t)joints * sizeof *chain->joint_body);
    chain->global_positions = malloc((size_t)joints * 3 * sizeof(double));
    chain->global_orientations = malloc((size_t)joints * 4 * sizeof(double));
    size_t p_max = (size_t)n;
    chain->pivot_joint = malloc(p_max * sizeof(int));
    chain->pivot_parent_frame = malloc(p_max * sizeof(int));
    chain->pivot_child_frame = malloc(p_max * sizeof(int));
    chain->pivot_climbing = malloc(p_max * sizeof(bool));
    /* the working state, the points then the body rotations, in one block,
     * and the state a solve starts from (Z0, then W = I) laid out alike */
    size_t state_doubles = (p_max + 1) * 3 + p_max * 4;
    chain->points = malloc(state_doubles * sizeof(double));
    chain->body_rotations = chain->points ? chain->points + (p_max + 1) * 3 : NULL;
    chain->points0 = malloc(state_doubles * sizeof(double));
    if (chain->points0)
        for (size_t i = 0; i < p_max; i++)
            quat_identity(chain->points0 + (p_max + 1) * 3 + 4 * i);
    chain->link_lengths = malloc(p_max * sizeof(double));
    chain->work = malloc((p_max * 12 + 16) * sizeof(double));
    chain->pivot_limit = malloc(p_max * sizeof(ik_limit *));
    chain->sweep_turns = malloc(p_max * 4 * sizeof(double));
    chain->links0 = malloc(p_max * 3 * sizeof(double));
    chain->limit_tan_degrees = malloc(p_max * 4 * sizeof(double));
    chain->limit_tans = malloc(p_max * 4 * sizeof(double));
    chain->limit_tan_valid = calloc(p_max, sizeof(bool));
    chain->clamp_limited = malloc(p_max * sizeof(bool));
    chain->clamp_limits = malloc(p_max * sizeof(ik_limit));
    chain->clamp_state = malloc(state_doubles * sizeof(double));
    if (!chain->limit_tan_degrees || !chain->limit_tans || !chain->limit_tan_valid ||
        !chain->clamp_limited || !chain->clamp_limits || !chain->clamp_state ||
        !chain->sweep_turns || !chain->links0 || !chain->path || !chain->joint_body || !chain->global_positions ||
        !chain->global_orientations || !chain->pivot_joint || !chain->pivot_parent_frame ||
        !chain->pivot_child_frame || !chain->pivot_climbing || !chain->points ||
        !chain->points0 || !chain->link_lengths || !chain->body_rotations || !chain->work ||
        !chain->pivot_limit) {
        free(up);
        free(down);
        ik_chain_free(chain);
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    }
    for (size_t i = 0; i < p_max; i++)
        chain->pivot_limit[i] = NULL; /* any_pivot_limit: none */
    for (int i = 0; i < up_count; i++)
        chain->path[i] = up[i];
    for (int i = 0; i < down_count; i++)
        chain->path[up_count + i] = down[down_count - 1 - i];
    int turn = up_count - 1;
    chain->turn = turn;
    free(up);
    free(down);

    /* pivots: path index k bends the chain when its joint has a full
     * rotation, it is not the end, and it is not the turning point of a
     * path that climbs and then descends.
     *
     * The start of a climbing path is a pivot even when it cannot rotate
     * (an End Site, a joint with fewer channels): nothing above it is held
     * by the world, so the whole skeleton may turn about the planted start
     * (the root's rotation carries that turn, with its position keeping the
     * start in place), which swings the first link about the start. Its
     * DOF is the world rotation of the start's frame (parent frame -1), and
     * the start's frame rides on body 0 with its parent, so its own local
     * rotation is kept. A start that can rotate already is that pivot: its
     * frame holds still and its local rotation swings the rest. */
    int *segment_body = malloc((size_t)n * sizeof *segment_body);
    if (segment_body == NULL) {
        ik_chain_free(chain);
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    }
    int root = chain->path[turn];
    while (clip->joints[root].parent >= 0)
        root = clip->joints[root].parent;
    bool free_base = turn > 0 && !bvh_joint_rotates_fully(&clip->joints[chain->path[0]]) &&
                     bvh_joint_rotates_fully(&clip->joints[root]);
    int pivots = 0;
    for (int k = 0; k < n - 1; k++) {
        int joint = chain->path[k];
        bool middle_turn = k == turn && k > 0;
        if (k == 0 && free_base) {
            chain->pivot_joint[pivots] = joint;
            chain->pivot_climbing[pivots] = false;
            chain->pivot_parent_frame[pivots] = -1;
            chain->pivot_child_frame[pivots] = joint;
            pivots++;
        } else if (!middle_turn && bvh_joint_rotates_fully(&clip->joints[joint])) {
            chain->pivot_joint[pivots] = joint;
            if (k < turn) { /* climbing: the DOF is this joint's rotation in its parent */
                chain->pivot_climbing[pivots] = true;
                chain->pivot_parent_frame[pivots] = chain->path[k + 1];
                chain->pivot_child_frame[pivots] = joint;
            } else {
                chain->pivot_climbing[pivots] = false;
                chain->pivot_parent_frame[pivots] = clip->joints[joint].parent;
                chain->pivot_child_frame[pivots] = joint;
            }
            pivots++;
        }
        segment_body[k] = pivots - 1; /* segment k moves with the last pivot at or before k */
    }
    chain->pivot_count = pivots;
    chain->state_doubles = (int)((p_max + 1) * 3 + (size_t)pivots * 4);
    if (pivots == 0) {
        free(segment_body);
        ik_chain_free(chain);
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0,
                              "no joint between '%s' and '%s' can rotate (no rotation channels)",
                              clip->joints[start_joint].name, clip->joints[end_joint].name);
    }

    /* body of each joint's frame */
    for (int j = 0; j < joints; j++)
        chain->joint_body[j] = -2; /* unassigned */
    for (int a_index = 0; a_index < n; a_index++) {
        int segment;
        if (a_index < turn)
            segment = a_index - 1;
        else if (a_index == turn)
            segment = turn == 0 ? 0 : turn - 1;
        else
            segment = a_index < n - 1 ? a_index : n - 2;
        chain->joint_body[chain->path[a_index]] = segment < 0 ? -1 : segment_body[segment];
    }
    if (free_base)
        chain->joint_body[chain->path[0]] = 0;
    /* the turning point's ancestors (and what hangs on them) move with it,
     * unless the path never climbs, in which case they are fixed */
    int turn_joint = chain->path[turn];
    int above_body = turn == 0 ? -1 : chain->joint_body[turn_joint];
    for (int p = clip->joints[turn_joint].parent; p >= 0; p = clip->joints[p].parent)
        chain->joint_body[p] = above_body;
    for (int j = 0; j < joints; j++) {
        if (chain->joint_body[j] != -2)
            continue;
        int parent = clip->joints[j].parent;
        /* parents come first, so the parent is assigned; a root of another
         * skeleton (parent -1) stays fixed */
        chain->joint_body[j] = parent < 0 ? -1 : chain->joint_body[parent];
    }
    free(segment_body);

    /* the chain-local state: what a solve reads (the path, the turning
     * point's ancestors; every pivot frame and the root are among them)
     * and what it may change (a joint on another body than its parent).
     * Any other joint hangs on its parent's body, so its local rotation
     * (W Q_parent)⁻¹ (W Q_joint) is the input's. */
    chain->local_joints = malloc((size_t)joints * sizeof(int));
    chain->changed_joints = malloc((size_t)joints * sizeof(int));
    bool *needed = calloc((size_t)joints, sizeof *needed);
    if (!chain->local_joints || !chain->changed_joints || !needed) {
        free(needed);
        ik_chain_free(chain);
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    }
    for (int k = 0; k < n; k++)
        needed[chain->path[k]] = true;
    for (int j = clip->joints[turn_joint].parent; j >= 0; j = clip->joints[j].parent)
        needed[j] = true;
    for (int j = 0; j < joints; j++) {
        if (needed[j])
            chain->local_joints[chain->local_count++] = j;
        int parent = clip->joints[j].parent;
        int parent_body = parent < 0 ? -1 : chain->joint_body[parent];
        if (chain->joint_body[j] != parent_body)
            chain->changed_joints[chain->changed_count++] = j;
    }
    free(needed);
    /* the changed roots a solve may move: what their channels can carry */
    chain->moving_roots = malloc((size_t)chain->changed_count * sizeof(int));
    chain->root_translates = malloc((size_t)chain->changed_count * sizeof(bool));
    chain->root_rotates = malloc((size_t)chain->changed_count * sizeof(bool));
    chain->changed_kind = malloc((size_t)chain->changed_count * sizeof *chain->changed_kind);
    chain->changed_parent = malloc((size_t)chain->changed_count * sizeof(int));
    chain->changed_body = malloc((size_t)chain->changed_count * sizeof(int));
    chain->root_offsets = malloc((size_t)chain->changed_count * 3 * sizeof(double));
    chain->changed_identity = malloc((size_t)chain->changed_count * sizeof(bool));
    if (!chain->moving_roots || !chain->root_translates || !chain->root_rotates ||
        !chain->changed_kind || !chain->changed_parent || !chain->changed_body ||
        !chain->root_offsets || !chain->changed_identity) {
        ik_chain_free(chain);
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    }
    for (int k = 0; k < chain->changed_count; k++) {
        int j = chain->changed_joints[k], parent = clip->joints[j].parent;
        chain->changed_parent[k] = parent;
        chain->changed_body[k] = chain->joint_body[j];
        chain->changed_kind[k] = parent < 0 ? IK_ROOT
                                 : k > 0 && parent == chain->changed_joints[k - 1]
                                     ? IK_AFTER_PREVIOUS
                                     : IK_OTHER;
    }
    for (int k = 0; k < chain->changed_count; k++) {
        int j = chain->changed_joints[k];
        if (clip->joints[j].parent >= 0 || chain->joint_body[j] < 0)
            continue;
        int axes = 0;
        for (int c = 0; c < clip->joints[j].channel_count; c++)
            if (clip->joints[j].channels[c] < BVH_XROTATION)
                axes |= 1 << clip->joints[j].channels[c];
        int r = chain->moving_root_count++;
        chain->moving_roots[r] = j;
        chain->root_translates[r] = axes == 7;
        chain->root_rotates[r] = bvh_joint_rotates_fully(&clip->joints[j]);
        chain->roots_need_check |= !(chain->root_translates[r] && chain->root_rotates[r]);
    }
    int first = chain->local_joints[0], last = chain->local_joints[chain->local_count - 1];
    chain->memo_first = first;
    chain->memo_count = last - first + 1;
    chain->memo_rotations = malloc((size_t)chain->memo_count * 4 * sizeof(double));
    chain->memo_translations = malloc((size_t)chain->memo_count * 3 * sizeof(double));
    chain->memo_unit_rotations = malloc((size_t)chain->memo_count * 4 * sizeof(double));
    if (!chain->memo_rotations || !chain->memo_translations || !chain->memo_unit_rotations) {
        ik_chain_free(chain);
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    }
    *chain_out = chain;
    return 0;
}

const int *ik_chain_joints(const ik_chain *chain, int *count_out)
{
    *count_out = chain->path_count;
    return chain->path;
}

int ik_chain_pivot_count(const ik_chain *chain)
{
    return chain->pivot_count;
}

double ik_chain_length(const ik_chain *chain)
{
    return chain->length;
}

/* ======================================================================
 * helpers for solvers
 * ====================================================================== */

void ik_rotate_bodies(ik_chain *chain, int i, const double dq[4])
{
    int p = chain->pivot_count;
    const double *pivot = chain->points + 3 * i;
    if (chain->sweeping) {
        ik_turn_deferred(chain, i, dq);
        return;
    }
    for (int m = i; m < p; m++)
        quat_mul(chain->body_rotations + 4 * m, dq, chain->body_rotations + 4 * m);
    for (int m = i + 1; m <= p; m++) {
        double *z = chain->points + 3 * m;
        double rel[3];
        vec3_sub(rel, z, pivot);
        quat_rotate(rel, dq, rel);
        vec3_add(z, pivot, rel);
    }
}

void ik_sweep_begin(ik_chain *chain)
{
    for (int i = 0; i < chain->pivot_count; i++)
        quat_identity(chain->sweep_turns + 4 * i);
    chain->sweeping = true;
}

void ik_sweep_flush(ik_chain *chain)
{
    int p = chain->pivot_count;
    double carry[4]; /* D_0 · … · D_m */
    quat_copy(carry, chain->sweep_turns);
    for (int m = 0; m < p; m++) {
        double *w = chain->body_rotations + 4 * m, link[3];
        if (chain->pivot_limit[m] == NULL) {
            if (m > 0)
                quat_mul(carry, carry, chain->sweep_turns + 4 * m);
            quat_mul(w, carry, w);
        } else if (m > 0) {
            /* a limited pivot's turns went into W_m already */
            quat_mul(w, carry, w);
            if (m + 1 < p)
                quat_mul(carry, carry, chain->sweep_turns + 4 * m);
        }
        quat_rotate(link, w, chain->links0 + 3 * m);
        vec3_add(chain->points + 3 * (m + 1), chain->points + 3 * m, link);
    }
    chain->sweeping = false;
}

void ik_points_from_rotations(ik_chain *chain)
{
    for (int i = 0; i < chain->pivot_count; i++) {
        double link[3];
        quat_rotate(link, chain->body_rotations + 4 * i, chain->links0 + 3 * i);
        vec3_add(chain->points + 3 * (i + 1), chain->points + 3 * i, link);
    }
}

void ik_rotations_from_points(ik_chain *chain, bool keep_twist)
{
    double previous[4];
    quat_identity(previous);
    for (int i = 0; i < chain->pivot_count; i++) {
        double old_link[3], new_link[3], swing[4];
        if (keep_twist)
            quat_copy(previous, chain->body_rotations + 4 * i);
        vec3_sub(old_link, chain->points0 + 3 * (i + 1), chain->points0 + 3 * i);
        quat_rotate(old_link, previous, old_link);
        vec3_sub(new_link, chain->points + 3 * (i + 1), chain->points + 3 * i);
        if (vec3_length(old_link) > 0.0 && vec3_length(new_link) > 0.0)
            quat_from_to(swing, old_link, new_link);
        else
            quat_identity(swing);
        double *w = chain->body_rotations + 4 * i;
        quat_mul(w, swing, previous);
        quat_normalize(w, w);
        /* a hinge at the next pivot bends only in the plane its axis is
         * normal to: twist this body about its link so that plane holds
         * the next link, the bend positive (axis along link_i × link_i+1) */
        double axis[3], next[3], normal[3];
        if (keep_twist && i + 2 <= chain->pivot_count && ik_hinge_axis(chain, i + 1, axis)) {
            vec3_sub(next, chain->points + 3 * (i + 2), chain->points + 3 * (i + 1));
            double length = vec3_length(new_link);
            vec3_cross(normal, new_link, next);
            double ln = vec3_length(normal);
            if (length > 0.0 && ln > 1e-9 * length * vec3_length(next)) {
                double d[3], a[3], b[3], t[3], c[3], dq[4];
                vec3_scale(d, new_link, 1.0 / length);
                vec3_scale(t, d, vec3_dot(axis, d));
                vec3_sub(a, axis, t);
                vec3_scale(t, d, vec3_dot(normal, d));
                vec3_sub(b, normal, t);
                if (vec3_length(a) > 1e-12 && vec3_length(b) > 1e-12) {
                    vec3_cross(c, a, b);
                    quat_from_axis_angle(dq, d, atan2(vec3_dot(c, d), vec3_dot(a, b)));
                    quat_mul(w, dq, w);
                    quat_normalize(w, w);
                }
            }
        }
        quat_copy(previous, w);
    }
}

double ik_end_error(const ik_chain *chain, const double target[3])
{
    return vec3_distance(chain->points + 3 * chain->pivot_count, target);
}

bool ik_record(const ik_chain *chain, const double target[3], int iteration, double tolerance,
               ik_result *result)
{
    double error = ik_end_error(chain, target);
    double previous = result->error;
    if (result->trace)
        result->trace[iteration] = error;
    result->iterations = iteration + 1;
    result->error = error;
    result->reached = error <= tolerance;
    /* converged without reaching (an unreachable target, a limit): an
     * iteration that no longer changes the error at double precision ends
     * the solve instead of spending the rest of the budget */
    return ik_should_stop(error, previous, iteration, tolerance, ik_stall_bound(chain));
}


/* ---- limits stated in a reference frame (ik.h, ik_limit part 3) ---- */

/* q with w >= 0 (the same rotation). */
static void positive_w(double q[4])
{
    if (q[3] < 0.0) {
        q[0] = -q[0]; q[1] = -q[1]; q[2] = -q[2]; q[3] = -q[3];
    }
}

/* N = frame_parent · R · frame_child⁻¹, split into swing S (axis ⟂ aim)
 * and twist T (about aim), N = S · T, both with w >= 0. */
static void frame_split(const ik_limit *limit, const double r[4], double n[4], double swing[4],
                        double twist[4])
{
    double t[4], child_inv[4];
    quat_mul(t, limit->frame_parent, r);
    quat_conjugate(child_inv, limit->frame_child);
    quat_mul(n, t, child_inv);
    quat_normalize(n, n);
    positive_w(n);
    double along = vec3_dot(n, limit->aim);
    double tw[4] = {along * limit->aim[0], along * limit->aim[1], along * limit->aim[2], n[3]};
    double length = sqrt(vec3_dot(tw, tw) + tw[3] * tw[3]);
    if (length < 1e-12) {
        quat_identity(twist); /* a half-turn swing: no twist to speak of */
    } else {
        for (int k = 0; k < 4; k++)
            twist[k] = tw[k] / length;
    }
    positive_w(twist);
    double twist_inv[4];
    quat_conjugate(twist_inv, twist);
    quat_mul(swing, n, twist_inv);
    quat_normalize(swing, swing);
    positive_w(swing);
}

/* tan(angle/2) of the swing about unit axis e; w >= 0 */
static double swing_tan(const double swing[4], const double e[3])
{
    double w = swing[3] > 1e-12 ? swing[3] : 1e-12;
    return vec3_dot(swing, e) / w;
}

void ik_limit_frame_angles(const ik_limit *limit, const double local_rotation[4],
                           double angles_deg[3])
{
    double n[4], swing[4], twist[4], e2[3];
    frame_split(limit, local_rotation, n, swing, twist);
    vec3_cross(e2, limit->aim, limit->swing_axis);
    angles_deg[0] = 2.0 * atan(swing_tan(swing, limit->swing_axis)) * BVHD_RAD_TO_DEG;
    angles_deg[1] = 2.0 * atan(swing_tan(swing, e2)) * BVHD_RAD_TO_DEG;
    angles_deg[2] = 2.0 * atan2(vec3_dot(twist, limit->aim), twist[3]) * BVHD_RAD_TO_DEG;
}

bool ik_limit_is_hinge(const ik_limit *limit)
{
    return limit->has_frame && limit->swing_min_deg[1] == 0.0 && limit->swing_max_deg[1] == 0.0;
}

static double clamp_to(double x, double lo, double hi, bool *changed)
{
    if (x < lo) { *changed = true; return lo; }
    if (x > hi) { *changed = true; return hi; }
    return x;
}

/* tan(angle / 2) of a frame limit's swing bounds: min and max about e1,
 * then about e2 (clamp_frame's bounds on swing_tan). */
static void swing_bound_tans(const ik_limit *limit, double tans[4])
{
    const double half = 0.5 * BVHD_DEG_TO_RAD;
    tans[0] = tan(limit->swing_min_deg[0] * half);
    tans[1] = tan(limit->swing_max_deg[0] * half);
    tans[2] = tan(limit->swing_min_deg[1] * half);
    tans[3] = tan(limit->swing_max_deg[1] * half);
}

/* Project R into a frame limit whose swing_bound_tans are `tans`; true
 * when it changed. */
static bool clamp_frame(const ik_limit *limit, const double tans[4], double r[4])
{
    double n[4], swing[4], twist[4], e2[3];
    frame_split(limit, r, n, swing, twist);
    vec3_cross(e2, limit->aim, limit->swing_axis);
    bool changed = false;
    double t1 = swing_tan(swing, limit->swing_axis), t2 = swing_tan(swing, e2);
    t1 = clamp_to(t1, tans[0], tans[1], &changed);
    t2 = clamp_to(t2, tans[2], tans[3], &changed);
    double angle = 2.0 * atan2(vec3_dot(twist, limit->aim), twist[3]);
    angle = clamp_to(angle, limit->twist_min_deg * BVHD_DEG_TO_RAD,
                     limit->twist_max_deg * BVHD_DEG_TO_RAD, &changed);
    if (!changed)
        return false;
    double s[4] = {t1 * limit->swing_axis[0] + t2 * e2[0], t1 * limit->swing_axis[1] + t2 * e2[1],
                   t1 * limit->swing_axis[2] + t2 * e2[2], 1.0};
    quat_normalize(s, s);
    quat_from_axis_angle(twist, limit->aim, angle);
    /* R' = frame_parent⁻¹ · S' · T' · frame_child */
    double n_new[4], parent_inv[4], t[4];
    quat_mul(n_new, s, twist);
    quat_conjugate(parent_inv, limit->frame_parent);
    quat_mul(t, parent_inv, n_new);
    quat_mul(r, t, limit->frame_child);
    quat_normalize(r, r);
    return true;
}

/* Clamp a local rotation into a limit (`tans`: its swing_bound_tans when
 * it has a frame); true when it changed. */
static bool clamp_rotation(const bvh_joint *joint, const ik_limit *limit, const double tans[4],
                           double r[4])
{
    bool changed = false;
    if (limit->has_euler_range) {
        euler_order order = {{0, 1, 2}};
        int axes = 0, used = 0;
        for (int c = 0; c < joint->channel_count; c++)
            if (joint->channels[c] >= BVH_XROTATION) {
                int axis = joint->channels[c] - BVH_XROTATION;
                if (axes < 3 && !(used & (1 << axis))) {
                    order.axis[axes++] = (unsigned char)axis;
                    used |= 1 << axis;
                }
            }
        double angles[3];
        quat_to_euler_deg(angles, r, &order);
        for (int k = 0; k < 3; k++) {
            double lo = limit->euler_min_deg[k], hi = limit->euler_max_deg[k];
            if (angles[k] < lo) { angles[k] = lo; changed = true; }
            if (angles[k] > hi) { angles[k] = hi; changed = true; }
        }
        if (changed)
            quat_from_euler_deg(r, &order, angles);
    }
    if (limit->max_angle_deg > 0.0) {
        if (r[3] < 0.0) {
            r[0] = -r[0]; r[1] = -r[1]; r[2] = -r[2]; r[3] = -r[3];
        }
        double angle = 2.0 * acos(r[3] > 1.0 ? 1.0 : r[3]) * BVHD_RAD_TO_DEG;
        if (angle > limit->max_angle_deg) {
            double identity[4] = {0.0, 0.0, 0.0, 1.0};
            double keep[4];
            quat_copy(keep, r);
            quat_slerp(r, identity, keep, limit->max_angle_deg / angle);
            changed = true;
        }
    }
    if (limit->has_frame && clamp_frame(limit, tans, r))
        changed = true;
    return changed;
}

bool ik_limit_pivot(ik_chain *chain, int i)
{
    const ik_limit *limit = chain->pivot_limit[i];
    if (limit == NULL)
        return false;
    int parent = chain->pivot_parent_frame[i], child = chain->pivot_child_frame[i];
    double qp[4], qc[4], inv[4], local[4];
    if (parent >= 0) {
        ik_frame_world(chain, parent, qp);
    } else {
        quat_identity(qp);
    }
    ik_frame_world(chain, child, qc);
    quat_conjugate(inv, qp);
    quat_mul(local, inv, qc);
    quat_normalize(local, local);
    const double *tans = NULL;
    if (limit->has_frame) {
        /* the bounds' tangents, kept per pivot while its bounds stay */
        double *degrees = chain->limit_tan_degrees + 4 * i, *kept = chain->limit_tans + 4 * i;
        const double now[4] = {limit->swing_min_deg[0], limit->swing_max_deg[0],
                               limit->swing_min_deg[1], limit->swing_max_deg[1]};
        if (!chain->limit_tan_valid[i] || memcmp(degrees, now, sizeof now) != 0) {
            memcpy(degrees, now, sizeof now);
            swing_bound_tans(limit, kept);
            chain->limit_tan_valid[i] = true;
        }
        tans = kept;
    }
    if (!clamp_rotation(&chain->clip->joints[chain->pivot_joint[i]], limit, tans, local))
        return false;
    /* the new W_i that realises the clamped local rotation */
    double w_new[4], t[4], inv_q[4];
    if (!chain->pivot_climbing[i]) {
        /* child frame on body i: W_i Q_c = Q'_p · R  =>  W_i = Q'_p R Q_c^-1 */
        quat_mul(t, qp, local);
        quat_conjugate(inv_q, chain->global_orientations + 4 * child);
        quat_mul(w_new, t, inv_q);
    } else {
        /* parent frame on body i: W_i Q_p = Q'_c · R^-1  =>  W_i = Q'_c R^-1 Q_p^-1 */
        double r_inv[4];
        quat_conjugate(r_inv, local);
        quat_mul(t, qc, r_inv);
        quat_conjugate(inv_q, chain->global_orientations + 4 * parent);
        quat_mul(w_new, t, inv_q);
    }
    double correction[4], w_inv[4];
    quat_conjugate(w_inv, chain->body_rotations + 4 * i);
    quat_mul(correction, w_new, w_inv);
    quat_normalize(correction, correction);
    ik_rotate_bodies(chain, i, correction);
    return true;
}

bool ik_hinge_axis(const ik_chain *chain, int i, double axis[3])
{
    const ik_limit *limit = chain->pivot_limit[i];
    if (limit == NULL || !ik_limit_is_hinge(limit) || chain->pivot_climbing[i] ||
        chain->pivot_parent_frame[i] < 0)
        return false;
    /* N' = rot(e1, Δ)·N when the child turns by rot(Q_p · frame_parent⁻¹ · e1, Δ) */
    double qp[4], parent_inv[4];
    ik_frame_world(chain, chain->pivot_parent_frame[i], qp);
    quat_conjugate(parent_inv, limit->frame_parent);
    quat_rotate(axis, parent_inv, limit->swing_axis);
    quat_rotate(axis, qp, axis);
    double length = vec3_length(axis);
    if (length < 1e-12)
        return false;
    vec3_scale(axis, axis, 1.0 / length);
    return true;
}

bool ik_unlock_hinges(ik_chain *chain)
{
    bool moved = false;
    for (int i = 0; i < chain->pivot_count; i++) {
        const ik_limit *limit = chain->pivot_limit[i];
        double axis[3];
        if (!ik_hinge_axis(chain, i, axis))
            continue;
        double qp[4], qc[4], inv[4], local[4], angles[3];
        ik_frame_world(chain, chain->pivot_parent_frame[i], qp);
        ik_frame_world(chain, chain->pivot_child_frame[i], qc);
        quat_conjugate(inv, qp);
        quat_mul(local, inv, qc);
        quat_normalize(local, local);
        ik_limit_frame_angles(limit, local, angles);
        double lo = limit->swing_min_deg[0], hi = limit->swing_max_deg[0];
        if (angles[0] > lo + 1e-6 || hi - lo < 1e-9)
            continue;
        double bend = 0.25 * (hi - lo) < 20.0 ? 0.25 * (hi - lo) : 20.0;
        double dq[4];
        quat_from_axis_angle(dq, axis, bend * BVHD_DEG_TO_RAD);
        ik_rotate_bodies(chain, i, dq);
        moved = true;
    }
    return moved;
}

void ik_limit_all(ik_chain *chain)
{
    for (int i = 0; i < chain->pivot_count; i++)
        ik_limit_pivot(chain, i);
}

/* ======================================================================
 * the solve
 * ====================================================================== */

/* q as the output pose has it: quat_normalize'd when |q|² is off 1 by
 * more than 1e-15, else as it is. */
static void output_unit(double q[4])
{
    double norm2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
    if (fabs(norm2 - 1.0) > 1e-15)
        quat_normalize(q, q);
}

/* out = in for joints from .. to - 1, each rotation as output_unit has it. */
static void copy_unit_rotations(double *out, const double *in, size_t from, size_t to)
{
    if (to <= from)
        return;
    memcpy(out + 4 * from, in + 4 * from, (to - from) * 4 * sizeof(double));
    for (size_t j = from; j < to; j++)
        output_unit(out + 4 * j);
}

/* The chain's state in the input pose: FK of the chain-local joints only
 * (fk_pose's step, parents first), the path length, the points Z0 and the
 * links. Skipped when the pose is the one of the last call (the memo):
 * returns true then, false when it computed the state (and dropped the
 * clamp memo, which was the old pose's). */
static bool input_state(ik_chain *chain, const double *in_rotations,
                        const double *in_translations)
{
    const bvh_clip *clip = chain->clip;
    size_t first = (size_t)chain->memo_first, count = (size_t)chain->memo_count;
    if (chain->memo_valid &&
        memcmp(chain->memo_rotations, in_rotations + 4 * first, count * 4 * sizeof(double)) == 0 &&
        memcmp(chain->memo_translations, in_translations + 3 * first,
               count * 3 * sizeof(double)) == 0)
        return true;
    chain->clamp_valid = false; /* it was the old pose's */
    memcpy(chain->memo_rotations, in_rotations + 4 * first, count * 4 * sizeof(double));
    memcpy(chain->memo_translations, in_translations + 3 * first, count * 3 * sizeof(double));
    chain->memo_valid = true;
    for (int k = 0; k < chain->local_count; k++) {
        int j = chain->local_joints[k], parent = clip->joints[j].parent;
        double *position = chain->global_positions + 3 * j;
        double *orientation = chain->global_orientations + 4 * j;
        if (parent < 0) {
            vec3_copy(position, in_translations + 3 * j);
            quat_copy(orientation, in_rotations + 4 * j);
        } else {
            const double *parent_q = chain->global_orientations + 4 * parent;
            double rotated[3];
            quat_rotate(rotated, parent_q, in_translations + 3 * j);
            vec3_add(position, chain->global_positions + 3 * parent, rotated);
            quat_mul(orientation, parent_q, in_rotations + 4 * j);
        }
    }
    chain->length = 0.0;
    for (int k = 0; k + 1 < chain->path_count; k++)
        chain->length += vec3_distance(chain->global_positions + 3 * chain->path[k + 1],
                                       chain->global_positions + 3 * chain->path[k]);
    int p = chain->pivot_count;
    for (int i = 0; i < p; i++)
        vec3_copy(chain->points0 + 3 * i, chain->global_positions + 3 * chain->pivot_joint[i]);
    vec3_copy(chain->points0 + 3 * p,
              chain->global_positions + 3 * chain->path[chain->path_count - 1]);
    for (int i = 0; i < p; i++) {
        vec3_sub(chain->links0 + 3 * i, chain->points0 + 3 * (i + 1), chain->points0 + 3 * i);
        chain->link_lengths[i] = vec3_length(chain->links0 + 3 * i);
    }
    /* what the output pose takes from the input pose alone */
    for (int k = 0; k < chain->changed_count; k++) {
        const double *q = chain->global_orientations + 4 * chain->changed_joints[k];
        const double identity[4] = {0.0, 0.0, 0.0, 1.0};
        chain->changed_identity[k] = memcmp(q, identity, sizeof identity) == 0;
    }
    copy_unit_rotations(chain->memo_unit_rotations, chain->memo_rotations, 0, count);
    for (int k = 0; k < chain->changed_count; k++) {
        int body = chain->changed_body[k];
        if (chain->changed_kind[k] == IK_ROOT && body >= 0)
            vec3_sub(chain->root_offsets + 3 * k,
                     chain->global_positions + 3 * chain->changed_joints[k],
                     chain->points0 + 3 * body);
    }
    return false;
}

/* Whether quat_mul(dst, w, I), I = (+0, +0, +0, 1) bit for bit, gives w
 * itself bit for bit: it does when every component of w is finite and
 * not zero (each product with +0 is a signed zero, which leaves a sum
 * with a nonzero term as it is, and w_k · 1 = w_k), which the product of
 * the four components being finite and nonzero shows (an infinite or NaN
 * component makes it infinite or NaN, a zero one zero or NaN; an
 * underflow to zero only sends w to quat_mul). */
static bool quat_times_identity_is_exact(const double w[4])
{
    double product = (w[0] * w[1]) * (w[2] * w[3]);
    return product != 0.0 && isfinite(product);
}

/* Whether the clamp memo holds the input pose clamped into the limits the
 * pivots have now. */
static bool clamp_memo_fits(const ik_chain *chain)
{
    if (!chain->clamp_valid)
        return false;
    for (int i = 0; i < chain->pivot_count; i++) {
        const ik_limit *limit = chain->pivot_limit[i];
        if (chain->clamp_limited[i] != (limit != NULL) ||
            (limit && memcmp(&chain->clamp_limits[i], limit, sizeof *limit) != 0))
            return false;
    }
    return true;
}

/* Clamp the input pose into the pivots' limits (ik_limit_all), or take
 * the result from the clamp memo when it holds this pose and these
 * limits; `same_input`: the state is the memo's input pose. */
static void clamp_input(ik_chain *chain, bool same_input)
{
    int p = chain->pivot_count;
    size_t state_bytes = (size_t)chain->state_doubles * sizeof(double);
    if (same_input && clamp_memo_fits(chain)) {
        memcpy(chain->points, chain->clamp_state, state_bytes);
        return;
    }
    ik_limit_all(chain);
    for (int i = 0; i < p; i++) {
        chain->clamp_limited[i] = chain->pivot_limit[i] != NULL;
        if (chain->pivot_limit[i])
            memcpy(&chain->clamp_limits[i], chain->pivot_limit[i], sizeof(ik_limit));
    }
    memcpy(chain->clamp_state, chain->points, state_bytes);
    chain->clamp_valid = true;
}

int ik_solve(ik_chain *chain, const ik_options *options, const double *in_rotations,
             const double *in_translations, const double target[3], double *out_rotations,
             double *out_translations, ik_result *result, bvhd_error *err)
{
    const bvh_clip *clip = chain->clip;
    int joints = clip->joint_count;
    ik_options defaults = {0};
    if (options == NULL)
        options = &defaults;
    if (!(isfinite(target[0]) && isfinite(target[1]) && isfinite(target[2])))
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0, "the target is not a finite point");
    /* distances to such a target overflow double precision */
    if (fabs(target[0]) > 1e100 || fabs(target[1]) > 1e100 || fabs(target[2]) > 1e100)
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0,
                              "the target is too far away (coordinates beyond 1e100)");
    if ((unsigned)options->solver >= IK_SOLVER_COUNT)
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0, "unknown solver");
    int max_iterations = options->max_iterations ? options->max_iterations : IK_DEFAULT_ITERATIONS;
    if (max_iterations < 1 || max_iterations > IK_MAX_ITERATIONS)
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0, "iterations must be 1 .. %d",
                              IK_MAX_ITERATIONS);
    if (options->has_pole &&
        !(isfinite(options->pole[0]) && isfinite(options->pole[1]) && isfinite(options->pole[2])))
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0, "the pole is not a finite point");
    if (!isfinite(options->tolerance) || !isfinite(options->damping) || options->damping < 0.0)
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0, "tolerance and damping must be finite");

    bool same_input = input_state(chain, in_rotations, in_translations);
    int p = chain->pivot_count;
    /* Z = Z0 and W = I: one copy of the start state (ik_chain_new) */
    memcpy(chain->points, chain->points0, (size_t)chain->state_doubles * sizeof(double));
    /* a limit bounds a joint's local rotation; a pivot whose joint cannot
     * rotate (the free start of a climbing path) turns no local rotation
     * of its own, so no limit applies to it */
    if (options->limit_count > 0 || chain->any_pivot_limit) {
        bool any = false;
        for (int i = 0; i < p; i++)
            chain->pivot_limit[i] = NULL;
        for (int l = 0; l < options->limit_count; l++)
            for (int i = 0; i < p; i++)
                if (options->limits[l].joint == chain->pivot_joint[i] &&
                    bvh_joint_rotates_fully(&clip->joints[chain->pivot_joint[i]])) {
                    chain->pivot_limit[i] = &options->limits[l];
                    any = true;
                }
        chain->any_pivot_limit = any;
    }

    double tolerance = options->tolerance > 0.0 ? options->tolerance : 1e-3 * chain->length;
    result->tolerance = tolerance;
    result->iterations = 0;
    /* the input pose itself may break a limit: clamp it before judging it */
    if (options->limit_count > 0)
        clamp_input(chain, same_input);
    result->error = ik_end_error(chain, target);
    result->reached = result->error <= tolerance;

    switch (options->solver) {
    case IK_CCD:
        ik_solve_ccd(chain, options, target, max_iterations, tolerance, result);
        break;
    case IK_FABRIK:
        ik_solve_fabrik(chain, options, target, max_iterations, tolerance, result);
        break;
    case IK_DLS:
        ik_solve_dls(chain, options, target, max_iterations, tolerance, result);
        break;
    case IK_TWO_BONE:
        if (ik_solve_two_bone(chain, options, target, tolerance, result))
            return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0,
                                  "two_bone needs a chain of exactly three joints whose first two "
                                  "can rotate (this chain has %d joints, %d of them rotating)",
                                  chain->path_count, chain->pivot_count);
        break;
    default:
        break;
    }

    /* back to a pose: a joint on its parent's body keeps its local rotation
     * (normalised, as every output rotation is; the memo's joints' from the
     * memo); the changed joints' frames are turned by their bodies and
     * their local rotations re-expressed from the new world frames, roots
     * moved with their body */
    size_t first = (size_t)chain->memo_first, count = (size_t)chain->memo_count;
    memcpy(out_translations, in_translations, (size_t)joints * 3 * sizeof(double));
    copy_unit_rotations(out_rotations, in_rotations, 0, first);
    memcpy(out_rotations + 4 * first, chain->memo_unit_rotations, count * 4 * sizeof(double));
    copy_unit_rotations(out_rotations, in_rotations, first + count, (size_t)joints);
    /* changed joints come parents first, and a changed joint's parent is
     * mostly the one before it: its world frame is at hand */
    double world[2][4]; /* changed joint k's world frame in world[k & 1] */
    for (int k = 0; k < chain->changed_count; k++) {
        int j = chain->changed_joints[k], body = chain->changed_body[k];
        double *qj = world[k & 1], *out = out_rotations + 4 * j;
        const double *q = chain->global_orientations + 4 * j;
        if (body < 0)
            quat_copy(qj, q);
        else if (chain->changed_identity[k] &&
                 quat_times_identity_is_exact(chain->body_rotations + 4 * body))
            quat_copy(qj, chain->body_rotations + 4 * body);
        else
            quat_mul(qj, chain->body_rotations + 4 * body, q);
        double inv[4];
        switch (chain->changed_kind[k]) {
        case IK_AFTER_PREVIOUS:
            quat_conjugate(inv, world[(k - 1) & 1]);
            quat_mul(out, inv, qj);
            ik_unit_quat(out, out);
            break;
        case IK_ROOT:
            ik_unit_quat(out, qj);
            if (body >= 0) {
                double rel[3];
                quat_rotate(rel, chain->body_rotations + 4 * body, chain->root_offsets + 3 * k);
                vec3_add(out_translations + 3 * j, chain->points + 3 * body, rel);
            }
            break;
        default: {
            double qp[4];
            ik_frame_world(chain, chain->changed_parent[k], qp);
            quat_conjugate(inv, qp);
            quat_mul(out, inv, qj);
            ik_unit_quat(out, out);
            break;
        }
        }
    }
    /* a moved root must have channels that can carry the move */
    for (int k = 0; chain->roots_need_check && k < chain->moving_root_count; k++) {
        int j = chain->moving_roots[k];
        if (chain->root_translates[k] && chain->root_rotates[k])
            continue;
        double moved = vec3_distance(out_translations + 3 * j, in_translations + 3 * j);
        if (!chain->root_translates[k] && moved > 1e-9 * (chain->length > 0 ? chain->length : 1.0))
            return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0,
                                  "the chain moves root '%s', which has no position channels",
                                  clip->joints[j].name);
        double dot = fabs(vec3_dot(out_rotations + 4 * j, in_rotations + 4 * j) +
                          out_rotations[4 * j + 3] * in_rotations[4 * j + 3]);
        if (!chain->root_rotates[k] && dot < 1.0 - 1e-12)
            return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0,
                                  "the chain turns root '%s', which has no rotation channels",
                                  clip->joints[j].name);
    }
    return 0;
}

const bvh_clip *ik_chain_clip(const ik_chain *chain)
{
    return chain->clip;
}

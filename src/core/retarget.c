/* retarget.c - SOURCE's motion on TARGET's skeleton through the canonical
 * humanoid (contracts and formulas in retarget.h). */
#include "retarget.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "clip_local.h"
#include "fk.h"
#include "quat.h"


static double angle_between(const double a[3], const double b[3])
{
    double la = vec3_length(a), lb = vec3_length(b);
    if (!(la > 0.0 && lb > 0.0))
        return 0.0;
    double c = vec3_dot(a, b) / (la * lb);
    return acos(c > 1.0 ? 1.0 : c < -1.0 ? -1.0 : c) * BVHD_RAD_TO_DEG;
}

/* A joint's position in the zero pose: every rotation is the identity, so
 * it is the sum of the OFFSETs from the root down to it. */
static void zero_pose_position(const bvh_clip *clip, int joint, double position[3])
{
    vec3_set(position, 0, 0, 0);
    for (int j = joint; j >= 0; j = clip->joints[j].parent)
        vec3_add(position, position, clip->joints[j].offset);
}

const double *retarget_rest_pick(const bvh_clip *clip, const humanoid_map *map,
                                 double *frame0_rotations)
{
    if (!map->humanoid || clip->frame_count == 0)
        return NULL;
    double hips[3], head[3], torso[3];
    zero_pose_position(clip, map->joint[HUMANOID_HIPS], hips);
    zero_pose_position(clip, map->joint[HUMANOID_HEAD], head);
    vec3_sub(torso, head, hips);
    const int legs[2][2] = {{HUMANOID_LEFT_UPPER_LEG, HUMANOID_LEFT_FOOT},
                            {HUMANOID_RIGHT_UPPER_LEG, HUMANOID_RIGHT_FOOT}};
    for (int side = 0; side < 2; side++) {
        double top[3], bottom[3], leg[3];
        zero_pose_position(clip, map->joint[legs[side][0]], top);
        zero_pose_position(clip, map->joint[legs[side][1]], bottom);
        vec3_sub(leg, bottom, top);
        if (angle_between(torso, leg) < 120.0) {
            /* the zero pose does not stand: frame 0 */
            for (int j = 0; j < clip->joint_count; j++) {
                double translation[3];
                clip_joint_local(&clip->joints[j], clip->motion, frame0_rotations + 4 * j,
                                 translation);
            }
            return frame0_rotations;
        }
    }
    return NULL;
}

bool retarget_level_facing(const double facing[4], double level[4])
{
    double inverse[4], y[3] = {0, 1, 0}, x[3] = {1, 0, 0}, up[3], left[3];
    quat_conjugate(inverse, facing);
    quat_rotate(up, inverse, y);
    quat_rotate(left, inverse, x);
    int axis = 0;
    for (int k = 1; k < 3; k++)
        if (fabs(up[k]) > fabs(up[axis]))
            axis = k;
    double sign = up[axis] < 0 ? -1.0 : 1.0;
    vec3_set(up, 0, 0, 0);
    up[axis] = sign;
    left[axis] = 0.0;
    if (!(vec3_length(left) > 1e-9))
        return false;
    double to_up[4], turned[3], about_y[4];
    quat_from_to(to_up, up, y);
    quat_rotate(turned, to_up, left);
    quat_from_axis_angle(about_y, y, atan2(turned[2], turned[0]));
    quat_mul(level, about_y, to_up);
    quat_normalize(level, level);
    return true;
}

/* Upper + lower leg at rest, the mean of both sides. */
static double leg_length(const humanoid_map *map, const double *positions)
{
    const int legs[2][3] = {
        {HUMANOID_LEFT_UPPER_LEG, HUMANOID_LEFT_LOWER_LEG, HUMANOID_LEFT_FOOT},
        {HUMANOID_RIGHT_UPPER_LEG, HUMANOID_RIGHT_LOWER_LEG, HUMANOID_RIGHT_FOOT}};
    double total = 0.0;
    for (int side = 0; side < 2; side++)
        for (int k = 0; k < 2; k++)
            total += vec3_distance(positions + 3 * map->joint[legs[side][k]],
                                   positions + 3 * map->joint[legs[side][k + 1]]);
    return total / 2.0;
}

static bool has_all_positions(const bvh_joint *joint)
{
    unsigned seen = 0;
    for (int c = 0; c < joint->channel_count; c++)
        if (joint->channels[c] <= BVH_ZPOSITION)
            seen |= 1u << joint->channels[c];
    return seen == 7u;
}

int retarget_plan_build(const bvh_clip *source, const humanoid_map *source_map,
                        const double *source_rest_rotations, const bvh_clip *target,
                        const humanoid_map *target_map, const double *target_rest_rotations,
                        retarget_plan *plan, bvhd_error *err)
{
    memset(plan, 0, sizeof *plan);
    int rc = humanoid_map_require(source_map, "source", err);
    if (rc == 0)
        rc = humanoid_map_require(target_map, "target", err);
    if (rc)
        return rc;
    if (source->frame_count == 0)
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0, "the source has no frames");
    plan->source = source;
    plan->target = target;
    plan->source_map = *source_map;
    plan->target_map = *target_map;
    rc = humanoid_rest_build(source, source_map, source_rest_rotations, &plan->source_rest, err);
    if (!rc)
        rc = humanoid_rest_build(target, target_map, target_rest_rotations, &plan->target_rest, err);
    if (rc)
        return rc;
    if (!retarget_level_facing(plan->source_rest.facing, plan->source_level) ||
        !retarget_level_facing(plan->target_rest.facing, plan->target_level))
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0,
                              "a rig's left-right direction is vertical: no level facing");
    double inverse[4], t[4];
    quat_conjugate(inverse, plan->target_level);
    quat_mul(plan->world_turn, inverse, plan->source_level); /* R = H_t⁻¹ · H_s */
    quat_mul(t, plan->target_rest.facing, plan->world_turn);
    quat_conjugate(inverse, plan->source_rest.facing);
    quat_mul(plan->root_turn, t, inverse); /* D = F_t · R · F_s⁻¹ */
    quat_normalize(plan->root_turn, plan->root_turn);

    int joints = source->joint_count > target->joint_count ? source->joint_count
                                                            : target->joint_count;
    double *positions = malloc(sizeof(double) * 7 * (size_t)joints);
    if (positions == NULL)
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    double *orientations = positions + 3 * joints;
    fk_rest_rotated(source, source_rest_rotations, positions, orientations);
    plan->source_leg = leg_length(source_map, positions);
    /* the target's joints above the hips stay at identity: the zero pose */
    fk_rest_rotated(target, NULL, positions, orientations);
    plan->target_leg = leg_length(target_map, positions);
    int hips = target_map->joint[HUMANOID_HIPS];
    vec3_copy(plan->hips_rest, positions + 3 * hips);
    plan->translating_joint = -1;
    quat_identity(plan->translation_frame);
    for (int j = hips; j >= 0; j = target->joints[j].parent)
        if (has_all_positions(&target->joints[j])) {
            plan->translating_joint = j;
            vec3_copy(plan->translation_rest, target->joints[j].offset);
            int p = target->joints[j].parent;
            if (p >= 0)
                quat_copy(plan->translation_frame, orientations + 4 * p);
            break;
        }
    free(positions);
    if (!(plan->source_leg > 0.0 && plan->target_leg > 0.0))
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0, "a rig's legs have no length at rest");
    plan->scale = plan->target_leg / plan->source_leg;
    return 0;
}

/* Scratch layout, in doubles. */
typedef struct {
    size_t source_rotations, source_translations, source_globals, source_positions,
        source_orientations, target_rotations, target_translations, target_globals, total;
} scratch_layout;

static scratch_layout layout_of(const retarget_plan *plan)
{
    size_t js = (size_t)plan->source->joint_count, jt = (size_t)plan->target->joint_count;
    scratch_layout l;
    l.source_rotations = 0;
    l.source_translations = l.source_rotations + 4 * js;
    l.source_globals = l.source_translations + 3 * js;
    l.source_positions = l.source_globals + 4 * js;
    l.source_orientations = l.source_positions + 3 * js;
    l.target_rotations = l.source_orientations + 4 * js;
    l.target_translations = l.target_rotations + 4 * jt;
    l.target_globals = l.target_translations + 3 * jt;
    l.total = l.target_globals + 4 * jt;
    return l;
}

size_t retarget_scratch_doubles(const retarget_plan *plan)
{
    return layout_of(plan).total;
}

void retarget_frame(const retarget_plan *plan, int frame, double *row_out, double *scratch)
{
    const bvh_clip *source = plan->source, *target = plan->target;
    scratch_layout l = layout_of(plan);
    double *local = scratch + l.source_rotations;
    double *local_translations = scratch + l.source_translations;
    bvh_clip_frame_pose(source, frame, local, local_translations);
    double normalised[HUMANOID_BONE_COUNT][4], global[HUMANOID_BONE_COUNT][4];
    humanoid_normalise(source, &plan->source_map, &plan->source_rest, local, &normalised[0][0],
                       scratch + l.source_globals);
    /* 1. the source's normalised globals */
    for (int b = 0; b < HUMANOID_BONE_COUNT; b++) {
        int p = plan->source_rest.parent[b];
        if (plan->source_map.joint[b] < 0)
            quat_identity(global[b]);
        else if (p < 0)
            quat_copy(global[b], normalised[b]);
        else
            quat_mul(global[b], global[p], normalised[b]);
    }
    /* 2. the target's globals (canonical parents come first in bone order) */
    double target_global[HUMANOID_BONE_COUNT][4], target_local[HUMANOID_BONE_COUNT][4];
    for (int b = 0; b < HUMANOID_BONE_COUNT; b++) {
        int p = plan->target_rest.parent[b];
        quat_identity(target_global[b]);
        quat_identity(target_local[b]);
        if (plan->target_map.joint[b] < 0)
            continue;
        if (plan->source_map.joint[b] >= 0)
            quat_mul(target_global[b], plan->root_turn, global[b]);
        else if (p >= 0)
            quat_copy(target_global[b], target_global[p]);
        else
            quat_copy(target_global[b], plan->root_turn);
    }
    /* 3. the target's normalised locals, its rig's rotations */
    for (int b = 0; b < HUMANOID_BONE_COUNT; b++) {
        int p = plan->target_rest.parent[b];
        if (plan->target_map.joint[b] < 0)
            continue;
        if (p < 0) {
            quat_copy(target_local[b], target_global[b]);
        } else {
            double inverse[4];
            quat_conjugate(inverse, target_global[p]);
            quat_mul(target_local[b], inverse, target_global[b]);
        }
    }
    double *rotations = scratch + l.target_rotations;
    double *translations = scratch + l.target_translations;
    humanoid_denormalise(target, &plan->target_map, &plan->target_rest, &target_local[0][0], NULL,
                         rotations, scratch + l.target_globals);
    for (int j = 0; j < target->joint_count; j++)
        vec3_copy(translations + 3 * j, target->joints[j].offset);
    /* 4. the hips: P_t = R · s · P_s */
    if (plan->translating_joint >= 0) {
        fk_pose(source, local, local_translations,
                scratch + l.source_positions, scratch + l.source_orientations);
        const double *hips = scratch + l.source_positions + 3 * plan->source_map.joint[HUMANOID_HIPS];
        double wanted[3], moved[3], inverse[4];
        vec3_scale(wanted, hips, plan->scale);
        quat_rotate(wanted, plan->world_turn, wanted);
        vec3_sub(moved, wanted, plan->hips_rest);
        quat_conjugate(inverse, plan->translation_frame);
        quat_rotate(moved, inverse, moved);
        vec3_add(translations + 3 * plan->translating_joint, plan->translation_rest, moved);
    }
    /* 5. the row */
    bvh_pose_to_channels(target, rotations, translations, row_out);
}

int retarget_clip_new(const retarget_plan *plan, bvh_clip **clip_out, bvhd_error *err)
{
    *clip_out = NULL;
    bvh_clip *clip;
    int rc = bvh_clip_new(plan->target->joints, plan->target->joint_count,
                          plan->source->frame_count, plan->source->frame_time_s, &clip, err);
    if (rc)
        return rc;
    double *scratch = malloc(sizeof(double) * retarget_scratch_doubles(plan));
    if (scratch == NULL) {
        bvh_clip_free(clip);
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    }
    for (int f = 0; f < clip->frame_count; f++)
        retarget_frame(plan, f, clip->motion + (size_t)f * (size_t)clip->channel_count, scratch);
    free(scratch);
    rc = bvh_clip_derive(clip, err);
    if (rc) {
        bvh_clip_free(clip);
        return rc;
    }
    *clip_out = clip;
    return 0;
}

int retarget_new(const bvh_clip *source, const humanoid_override *source_overrides,
                 int source_override_count, const bvh_clip *target,
                 const humanoid_override *target_overrides, int target_override_count,
                 bvh_clip **clip_out, retarget_summary *summary, bvhd_error *err)
{
    *clip_out = NULL;
    humanoid_map source_map, target_map;
    bvhd_error map_err = {0};
    int rc = humanoid_map_build(source, source_overrides, source_override_count, &source_map,
                                &map_err);
    if (rc)
        return bvhd_error_set(err, rc, 0, 0, "source map: %s", map_err.message);
    rc = humanoid_map_build(target, target_overrides, target_override_count, &target_map,
                            &map_err);
    if (rc)
        return bvhd_error_set(err, rc, 0, 0, "target map: %s", map_err.message);
    retarget_plan *plan = malloc(sizeof *plan);
    if (plan == NULL)
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    double *frame0 = malloc(4 * (size_t)(source->joint_count + target->joint_count) *
                            sizeof *frame0);
    if (frame0 == NULL) {
        free(plan);
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    }
    const double *source_rest = retarget_rest_pick(source, &source_map, frame0);
    const double *target_rest =
        retarget_rest_pick(target, &target_map, frame0 + 4 * (size_t)source->joint_count);
    rc = retarget_plan_build(source, &source_map, source_rest, target, &target_map, target_rest,
                             plan, err);
    if (!rc)
        rc = retarget_clip_new(plan, clip_out, err);
    if (!rc && summary) {
        summary->scale = plan->scale;
        summary->source_rest_frame0 = source_rest != NULL;
        summary->target_rest_frame0 = target_rest != NULL;
    }
    free(frame0);
    free(plan);
    return rc;
}

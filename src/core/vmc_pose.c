/* vmc_pose.c - a humanoid pose as the VMC bone list (formulas and frames in
 * vmc_pose.h). */
#include "vmc_pose.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fk.h"
#include "quat.h"
#include "retarget.h"

/* UnityEngine.HumanBodyBones names, in humanoid_bone (VRM 1.0) order. */
static const char *const unity_names[HUMANOID_BONE_COUNT] = {
    "Hips", "Spine", "Chest", "UpperChest", "Neck", "Head", "LeftEye", "RightEye", "Jaw",
    "LeftUpperLeg", "LeftLowerLeg", "LeftFoot", "LeftToes",
    "RightUpperLeg", "RightLowerLeg", "RightFoot", "RightToes",
    "LeftShoulder", "LeftUpperArm", "LeftLowerArm", "LeftHand",
    "RightShoulder", "RightUpperArm", "RightLowerArm", "RightHand",
    "LeftThumbProximal", "LeftThumbIntermediate", "LeftThumbDistal",
    "LeftIndexProximal", "LeftIndexIntermediate", "LeftIndexDistal",
    "LeftMiddleProximal", "LeftMiddleIntermediate", "LeftMiddleDistal",
    "LeftRingProximal", "LeftRingIntermediate", "LeftRingDistal",
    "LeftLittleProximal", "LeftLittleIntermediate", "LeftLittleDistal",
    "RightThumbProximal", "RightThumbIntermediate", "RightThumbDistal",
    "RightIndexProximal", "RightIndexIntermediate", "RightIndexDistal",
    "RightMiddleProximal", "RightMiddleIntermediate", "RightMiddleDistal",
    "RightRingProximal", "RightRingIntermediate", "RightRingDistal",
    "RightLittleProximal", "RightLittleIntermediate", "RightLittleDistal",
};

const char *vmc_pose_unity_name(int bone)
{
    return bone >= 0 && bone < HUMANOID_BONE_COUNT ? unity_names[bone] : NULL;
}

void vmc_pose_mirror_vector(double dst[3], const double src[3])
{
    vec3_set(dst, -src[0], src[1], src[2]);
}

void vmc_pose_mirror_rotation(double dst[4], const double src[4])
{
    double q[4] = {src[0], -src[1], -src[2], src[3]};
    quat_copy(dst, q);
}

/* ======================================================================
 * the plan
 * ====================================================================== */


int vmc_pose_plan_build(const bvh_clip *clip, double metres_per_unit, vmc_pose_plan *plan,
                        bvhd_error *err)
{
    memset(plan, 0, sizeof *plan);
    plan->clip = clip;
    int rc = humanoid_map_build(clip, NULL, 0, &plan->map, err);
    if (rc)
        return rc;
    rc = humanoid_map_require(&plan->map, "clip", err);
    if (rc)
        return rc;
    size_t joints = (size_t)clip->joint_count;
    double *positions = malloc(joints * 11 * sizeof *positions);
    if (positions == NULL)
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    const double *rest_rotations = retarget_rest_pick(clip, &plan->map, positions + 7 * joints);
    rc = humanoid_rest_build(clip, &plan->map, rest_rotations, &plan->rest, err);
    if (!rc && !retarget_level_facing(plan->rest.facing, plan->level))
        rc = bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0,
                            "the rig's left-right direction is vertical: no level facing");
    if (rc) {
        free(positions);
        return rc;
    }
    fk_rest_rotated(clip, rest_rotations, positions, positions + 3 * joints);
    double low = INFINITY, high = -INFINITY;
    for (size_t j = 0; j < joints; j++) {
        double level[3];
        quat_rotate(level, plan->level, positions + 3 * j);
        low = fmin(low, level[1]);
        high = fmax(high, level[1]);
    }
    free(positions);
    plan->rest_height = high - low;
    if (metres_per_unit > 0.0 && isfinite(metres_per_unit))
        plan->metres_per_unit = metres_per_unit;
    else if (plan->rest_height > 0.0 && isfinite(plan->rest_height))
        plan->metres_per_unit = VMC_POSE_ASSUMED_HEIGHT_M / plan->rest_height;
    else
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0,
                              "the rest pose has no height: give metres per clip unit");
    for (int b = 0; b < HUMANOID_BONE_COUNT; b++)
        if (plan->map.joint[b] >= 0)
            plan->bones[plan->bone_count++] = b;
    return 0;
}

/* ======================================================================
 * one frame
 * ====================================================================== */

void vmc_pose_frame(const vmc_pose_plan *plan, const double *positions,
                    const double *orientations, vmc_frame *out)
{
    double global[HUMANOID_BONE_COUNT][4];
    vec3_set(out->root_position, 0, 0, 0);
    quat_identity(out->root_rotation);
    out->bone_count = plan->bone_count;
    for (int i = 0; i < plan->bone_count; i++) {
        int b = plan->bones[i];
        int j = plan->map.joint[b];
        int p = plan->rest.parent[b];
        double tpose_inverse[4], turned[4], local[4], offset[3];
        /* G_b = H · Q_j · T_b⁻¹ */
        quat_conjugate(tpose_inverse, plan->rest.tpose[b]);
        quat_mul(turned, plan->level, orientations + 4 * j);
        quat_mul(global[b], turned, tpose_inverse);
        quat_normalize(global[b], global[b]);
        if (p < 0) {
            quat_copy(local, global[b]);
            quat_rotate(offset, plan->level, positions + 3 * j);
        } else {
            double parent_inverse[4], world[3], level[3];
            quat_conjugate(parent_inverse, global[p]);
            quat_mul(local, parent_inverse, global[b]);
            vec3_sub(world, positions + 3 * j, positions + 3 * plan->map.joint[p]);
            quat_rotate(level, plan->level, world);
            quat_rotate(offset, parent_inverse, level);
        }
        vmc_bone *bone = &out->bones[i];
        bone->bone = b;
        bone->name = unity_names[b];
        vec3_scale(offset, offset, plan->metres_per_unit);
        vmc_pose_mirror_vector(bone->position, offset);
        quat_normalize(local, local);
        vmc_pose_mirror_rotation(bone->rotation, local);
    }
}

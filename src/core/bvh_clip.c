/* bvh_clip.c - clip lifetime, local poses from MOTION rows, channel <-> pose. */
#include "bvh.h"

#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bulk.h"
#include "clip_local.h"
#include "fk.h"
#include "names.h"
#include "quat.h"

void bvh_clip_free(bvh_clip *clip)
{
    if (clip == NULL)
        return;
    for (int i = 0; i < clip->joint_count; i++)
        free(clip->joints[i].name);
    free(clip->joints);
    free(clip->motion);
    for (int i = 0; i < clip->warning_count; i++)
        free(clip->warnings[i]);
    free(clip->warnings);
    free(clip);
}

/* Joints must be in depth-first pre-order, as a BVH file lists them: the
 * parent of joint i is -1, joint i - 1, or an ancestor of joint i - 1. */
static bool parent_is_on_path(const bvh_joint *joints, int i)
{
    int parent = joints[i].parent;
    if (parent < 0 || i == 0)
        return parent < 0;
    for (int a = i - 1; a >= 0; a = joints[a].parent)
        if (a == parent)
            return true;
    return false;
}

int bvh_clip_new(const bvh_joint *joints, int joint_count, int frame_count,
                 double frame_time_s, bvh_clip **clip_out, bvhd_error *err)
{
    *clip_out = NULL;
    if (joint_count <= 0 || frame_count < 0 || !(frame_time_s > 0.0))
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0,
                              "a clip needs joints, a frame count >= 0 and a frame time > 0");
    bvh_clip *clip = calloc(1, sizeof *clip);
    if (clip == NULL)
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    clip->joints = calloc((size_t)joint_count, sizeof *clip->joints);
    if (clip->joints == NULL) {
        free(clip);
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    }
    for (int i = 0; i < joint_count; i++) {
        clip->joints[i] = joints[i];
        clip->joints[i].name = strdup(joints[i].name);
        clip->joint_count = i + 1;
        if (clip->joints[i].name == NULL ||
            joints[i].parent >= i || joints[i].parent < -1 ||
            !parent_is_on_path(joints, i) ||
            joints[i].channel_count < 0 || joints[i].channel_count > BVH_MAX_JOINT_CHANNELS) {
            int code = clip->joints[i].name == NULL ? BVHD_E_NOMEM : BVHD_E_ARGUMENT;
            bvh_clip_free(clip);
            return bvhd_error_set(err, code, 0, 0, "joint %d: bad parent (joints must be listed depth-first, parents first) or channel count", i);
        }
        clip->joints[i].channel_base = clip->channel_count;
        clip->channel_count += joints[i].channel_count;
    }
    clip->frame_count = frame_count;
    clip->frame_time_s = frame_time_s;
    size_t values = (size_t)frame_count * (size_t)clip->channel_count;
    clip->motion = bulk_alloc((values ? values : 1) * sizeof *clip->motion);
    if (clip->motion)
        memset(clip->motion, 0, (values ? values : 1) * sizeof *clip->motion);
    if (clip->motion == NULL) {
        bvh_clip_free(clip);
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    }
    *clip_out = clip;
    return 0;
}

int bvh_clip_add_warning(bvh_clip *clip, const char *format, ...)
{
    if (clip->warning_count >= BVH_MAX_WARNINGS)
        return 0;
    char text[256];
    va_list args;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    char **grown = realloc(clip->warnings, (size_t)(clip->warning_count + 1) * sizeof *grown);
    if (grown == NULL)
        return BVHD_E_NOMEM;
    clip->warnings = grown;
    clip->warnings[clip->warning_count] = strdup(text);
    if (clip->warnings[clip->warning_count] == NULL)
        return BVHD_E_NOMEM;
    clip->warning_count++;
    return 0;
}

int bvh_find_joint(const bvh_clip *clip, const char *name)
{
    for (int i = 0; i < clip->joint_count; i++)
        if (clip->joints[i].name && strcmp(clip->joints[i].name, name) == 0)
            return i;
    return -1;
}

static const char *joint_name_at(const void *context, int index)
{
    return ((const bvh_clip *)context)->joints[index].name;
}

int bvh_closest_joint(const bvh_clip *clip, const char *name)
{
    return clip ? names_closest(name, joint_name_at, clip, clip->joint_count) : -1;
}

const char *bvh_channel_name(bvh_channel channel)
{
    static const char *const names[6] = {
        "Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation",
    };
    return (unsigned)channel < 6 ? names[channel] : "?";
}

/* ---- local poses from MOTION rows ----------------------------------------- */

void bvh_channels_to_pose(const bvh_clip *clip, const double *row,
                          double *local_rotations, double *local_translations)
{
    for (int j = 0; j < clip->joint_count; j++)
        clip_joint_local(&clip->joints[j], row, local_rotations + 4 * j,
                         local_translations + 3 * j);
}

int bvh_clip_frame_pose(const bvh_clip *clip, int frame, double *local_rotations,
                        double *local_translations)
{
    if (frame < 0 || frame >= clip->frame_count)
        return BVHD_E_RANGE;
    bvh_channels_to_pose(clip, clip->motion + (size_t)frame * (size_t)clip->channel_count,
                         local_rotations, local_translations);
    return 0;
}

int bvh_clip_derive(bvh_clip *clip, bvhd_error *err)
{
    (void)clip;
    (void)err;
    return 0;
}

/* The channel values of joint j (its slots of a MOTION row) for its local
 * rotation and translation; bvh_pose_to_channels' contract, one joint. */
static void joint_to_channels(const bvh_clip *clip, int j, const double *local_rotations,
                              const double *local_translations, double *row)
{
    const bvh_joint *joint = &clip->joints[j];
    double *values = row + joint->channel_base;
    /* rotation axes in listed order; complete a partial list with the
     * missing axes so a three-angle decomposition exists */
    euler_order order;
    int rotation_slot[3] = {-1, -1, -1};
    int axes = 0, used = 0;
    for (int c = 0; c < joint->channel_count; c++) {
        int channel = joint->channels[c];
        if (channel >= 3) {
            order.axis[axes] = (unsigned char)(channel - 3);
            rotation_slot[axes] = c;
            used |= 1 << (channel - 3);
            axes++;
        } else {
            values[c] = local_translations[3 * j + channel];
        }
    }
    if (axes == 0)
        return;
    int listed = axes;
    for (int a = 0; a < 3 && axes < 3; a++)
        if (!(used & (1 << a)))
            order.axis[axes++] = (unsigned char)a;
    double angles[3];
    quat_to_euler_deg(angles, local_rotations + 4 * j, &order);
    if (listed < 3) {
        /* the same rotation is also (a + 180, 180 - b, c + 180): keep
         * the decomposition whose unlisted angles are nearest zero */
        double other[3] = {angles[0] + 180.0, 180.0 - angles[1], angles[2] + 180.0};
        double cost = 0.0, other_cost = 0.0;
        for (int k = 0; k < 3; k++) {
            if (other[k] > 180.0)
                other[k] -= 360.0;
            if (k >= listed) {
                cost += fabs(angles[k]);
                other_cost += fabs(other[k]);
            }
        }
        if (other_cost < cost)
            memcpy(angles, other, sizeof angles);
    }
    for (int k = 0; k < 3; k++)
        if (rotation_slot[k] >= 0)
            values[rotation_slot[k]] = angles[k];
}

void bvh_pose_to_channels(const bvh_clip *clip, const double *local_rotations,
                          const double *local_translations, double *row)
{
    for (int j = 0; j < clip->joint_count; j++)
        joint_to_channels(clip, j, local_rotations, local_translations, row);
}

void bvh_pose_to_channels_from(const bvh_clip *clip, const double *local_rotations,
                               const double *local_translations, const double *base_rotations,
                               const double *base_translations, const double *base_row,
                               double *row)
{
    for (int j = 0; j < clip->joint_count; j++) {
        const bvh_joint *joint = &clip->joints[j];
        /* bitwise equal inputs give bitwise equal outputs: copy those */
        if (memcmp(local_rotations + 4 * j, base_rotations + 4 * j, 4 * sizeof(double)) == 0 &&
            memcmp(local_translations + 3 * j, base_translations + 3 * j, 3 * sizeof(double)) == 0)
            memcpy(row + joint->channel_base, base_row + joint->channel_base,
                   (size_t)joint->channel_count * sizeof(double));
        else
            joint_to_channels(clip, j, local_rotations, local_translations, row);
    }
}

double bvh_clip_height(const bvh_clip *clip)
{
    double lo[3] = {INFINITY, INFINITY, INFINITY};
    double hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    double *positions = malloc((size_t)clip->joint_count * 3 * sizeof *positions);
    if (positions == NULL)
        return 0.0;
    double *orientations = malloc((size_t)clip->joint_count * 4 * sizeof *orientations);
    if (orientations == NULL) {
        free(positions);
        return 0.0;
    }
    fk_rest(clip, positions, orientations);
    free(orientations);
    for (int j = 0; j < clip->joint_count; j++)
        for (int a = 0; a < 3; a++) {
            double v = positions[3 * j + a];
            if (v < lo[a]) lo[a] = v;
            if (v > hi[a]) hi[a] = v;
        }
    free(positions);
    double height = hi[1] - lo[1];
    if (height > 1e-9)
        return height;
    double largest = 0.0;
    for (int a = 0; a < 3; a++)
        if (hi[a] - lo[a] > largest)
            largest = hi[a] - lo[a];
    return largest;
}

bool bvh_joint_rotates_fully(const bvh_joint *joint)
{
    int axes = 0;
    for (int c = 0; c < joint->channel_count; c++)
        if (joint->channels[c] >= BVH_XROTATION)
            axes |= 1 << (joint->channels[c] - BVH_XROTATION);
    return axes == 7;
}

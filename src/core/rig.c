/* rig.c - the body root of a clip (see rig.h). */
#include "rig.h"

#include <math.h>

/* The only child of joint 0, or -1 when it has none or several. */
static int only_child_of_root(const bvh_clip *clip)
{
    int child = -1;
    for (int j = 1; j < clip->joint_count; j++) {
        if (clip->joints[j].parent != 0)
            continue;
        if (child >= 0)
            return -1;
        child = j;
    }
    return child;
}

static bool has_position_channel(const bvh_joint *joint)
{
    for (int c = 0; c < joint->channel_count; c++)
        if (joint->channels[c] <= BVH_ZPOSITION)
            return true;
    return false;
}

bool rig_still_reference_root(const bvh_clip *clip)
{
    if (clip->joint_count < 2 || clip->frame_count < 1)
        return false;
    int child = only_child_of_root(clip);
    if (child < 0 || !has_position_channel(&clip->joints[child]))
        return false;
    /* only the root's position channels move its position: compare each
     * with its value in frame 0 */
    const bvh_joint *root = &clip->joints[0];
    for (int c = 0; c < root->channel_count; c++) {
        if (root->channels[c] > BVH_ZPOSITION)
            continue;
        int column = root->channel_base + c;
        double first = clip->motion[column];
        double tolerance = 1e-6 * (1.0 + fabs(first) + fabs(root->offset[root->channels[c]]));
        for (int f = 1; f < clip->frame_count; f++)
            if (!(fabs(clip->motion[(size_t)f * (size_t)clip->channel_count + (size_t)column] -
                       first) <= tolerance))
                return false;
    }
    return true;
}

int rig_body_root(const bvh_clip *clip, const humanoid_map *map)
{
    if (map && map->joint[HUMANOID_HIPS] >= 0 && map->joint[HUMANOID_HIPS] < clip->joint_count)
        return map->joint[HUMANOID_HIPS];
    if (rig_still_reference_root(clip))
        return only_child_of_root(clip);
    return 0;
}

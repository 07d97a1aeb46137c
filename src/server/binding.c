/* binding.c - a session's clip entry, IK plan and pose buffers, as one. */
#include "server/binding.h"

#include <stdlib.h>
#include <string.h>

#include "core/fk.h"
#include "core/sample.h"

void binding_fini(binding *b)
{
    ik_plan_free(b->plan);
    store_entry_release(b->entry);
    free(b->local);
    memset(b, 0, sizeof *b);
}

int binding_set_goal(binding *b, const ik_goal *goal, bvhd_error *err)
{
    ik_plan *plan = NULL;
    if (goal && b->entry) {
        int rc = ik_plan_new(b->entry->clip, goal, &plan, err);
        if (rc)
            return rc;
    }
    ik_plan_free(b->plan);
    b->plan = plan;
    return 0;
}

int binding_rebind(binding *b, store_entry *entry, const ik_goal *goal, bvhd_error *err)
{
    binding_fini(b);
    size_t joints = (size_t)entry->clip->joint_count;
    /* one block: local, solved and global poses, then the IK trace */
    b->local = malloc((joints * 21 + IK_MAX_ITERATIONS) * sizeof(double));
    if (b->local == NULL) {
        store_entry_release(entry);
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    }
    b->entry = entry;
    b->joints = (int)joints;
    b->solved = b->local + joints * 7;
    b->global = b->solved + joints * 7;
    b->trace = b->global + joints * 7;
    return goal ? binding_set_goal(b, goal, err) : 0;
}

int binding_pose(binding *b, const player_frame *frame, const double **positions,
                 const double **orientations, ik_result *ik, bvhd_error *err)
{
    const store_entry *e = b->entry;
    const bvh_clip *clip = e->clip;
    size_t joints = (size_t)b->joints;
    if (frame->exact && b->plan == NULL) {
        *positions = b->global;
        *orientations = b->global + joints * 3;
        return store_entry_pose(e, frame->frame, b->global, b->global + joints * 3);
    }
    double *local_r = b->local, *local_t = b->local + joints * 4;
    if (frame->exact) {
        bvh_clip_frame_pose(clip, frame->frame, local_r, local_t);
    } else {
        sample_pose(clip, frame->t, true, local_r, local_t, NULL); /* t is already placed */
    }
    const double *pose_r = local_r, *pose_t = local_t;
    int rc = 0;
    if (b->plan) {
        ik_result result = {.trace = b->trace};
        double *solved_r = b->solved, *solved_t = b->solved + joints * 4;
        rc = ik_plan_solve(b->plan, clip, local_r, local_t, solved_r, solved_t, &result, NULL, err);
        if (rc == 0) {
            pose_r = solved_r;
            pose_t = solved_t;
            if (ik)
                *ik = result;
        }
    }
    double *pos = b->global, *ori = b->global + joints * 3;
    fk_pose(clip, pose_r, pose_t, pos, ori);
    *positions = pos;
    *orientations = ori;
    return rc;
}

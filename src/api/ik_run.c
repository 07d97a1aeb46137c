/* ik_run.c - IK goals resolved against a clip (plans), solved, encoded.
 *
 * Layers: the plan (names → joints, the chain, the limits) → the one
 * solver call (space → world target, ik_solve) → ik_run (starting pose,
 * solve, the result object).
 */
#include "api/ik_run.h"

#include <math.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "api/encode.h"
#include "core/fk.h"
#include "core/humanoid.h"
#include "core/ik_human.h"
#include "core/quat.h"
#include "core/rig.h"
#include "core/sample.h"

const char *ik_space_name(ik_space space)
{
    return space == IK_SPACE_ROOT ? "root" : "world";
}

static const char *const limits_mode_names[] = {"human", "none", "explicit"};

const char *ik_limits_mode_name(ik_limits_mode mode)
{
    return (unsigned)mode <= IK_LIMITS_EXPLICIT ? limits_mode_names[mode] : "unknown";
}

int ik_limits_mode_parse(const char *name)
{
    if (strcmp(name, "human") == 0)
        return IK_LIMITS_HUMAN;
    if (strcmp(name, "none") == 0)
        return IK_LIMITS_NONE;
    return -1;
}

/* ======================================================================
 * plans
 * ====================================================================== */

/* Explicit limits, or one human limit per mapped chain joint (fewer than
 * HUMANOID_BONE_COUNT <= IK_MAX_LIMITS). */
enum { PLAN_MAX_LIMITS = IK_MAX_LIMITS };

struct ik_plan {
    const bvh_clip *clip;
    ik_chain *chain;
    ik_options options;          /* the goal's; options.limits points at `limits` */
    ik_limit limits[PLAN_MAX_LIMITS];
    int limit_count;             /* of `limits` that apply */
    ik_limits_mode applied;      /* what the limits are */
    double target[3];
    ik_space space;
    /* space root: the body root (rig_body_root) and the joints from the
     * clip's root down to it, root first */
    int *body_path;
    int body_path_count;
    /* the default pole (human limbs, two_bone without a pole) */
    bool default_pole;
    int pole_start;              /* the chain's base joint */
    int pole_frame;              /* joint whose global orientation turns the direction */
    double pole_direction[3];    /* in that joint's global frame */
    double pole_distance;        /* clip units from the base, the limb's rest length */
    double *fk_positions;        /* joint_count × 3, for the default pole */
    double *fk_orientations;     /* joint_count × 4 */
    /* pooled plans (home != NULL): the key they are handed out again for */
    ik_clip_cache *home;
    char start_name[IK_NAME_MAX];
    char end_name[IK_NAME_MAX];
    ik_solver solver;
    bool goal_pole;
    ik_limits_mode mode;
    /* the buffers of ik_run's solves with this plan (grown as needed) */
    double *block;
    size_t block_doubles;
};

struct ik_frame_texts {
    atomic_int references;
    int frame;
    api_pose_texts *texts;
    double *pose; /* the frame's local pose: rotations (joint_count x 4), translations (x 3) */
};

struct ik_clip_cache {
    const bvh_clip *clip;
    bool humanoid;               /* map and rest hold the clip's (else: no human limits) */
    humanoid_map map;
    humanoid_rest rest;
    int body_root;               /* rig_body_root of the clip, for space root */
    pthread_mutex_t lock;        /* guards what follows */
    int idle_count;
    ik_plan *idle[IK_CLIP_CACHE_PLANS]; /* least recently given back first */
    unsigned long built, reused;
    int frame_count;                    /* of frames[] */
    ik_frame_texts *frames[IK_CLIP_CACHE_FRAMES]; /* least recently used first */
    int asked[IK_CLIP_CACHE_FRAMES];    /* frames asked for once, not built; -1: none */
    int asked_next;                     /* ring position */
};

/* The clip's humanoid map and rest into *map, *rest: 1 when usable, 0 when
 * the clip is not humanoid or its rest gives no facing, or BVHD_E_NOMEM. */
static int humanoid_of(const bvh_clip *clip, humanoid_map *map, humanoid_rest *rest,
                       bvhd_error *err)
{
    bvhd_error quiet = {0};
    if (humanoid_map_build(clip, NULL, 0, map, &quiet) || !map->humanoid)
        return 0;
    int rc = humanoid_rest_build(clip, map, NULL, rest, &quiet);
    if (rc == BVHD_E_NOMEM)
        return bvhd_error_set(err, rc, 0, 0, "out of memory");
    return rc ? 0 : 1;
}

/* The human limits and the default pole of a plan (IK_LIMITS_HUMAN), from
 * the clip's map and rest (NULL: the clip is not humanoid, none). */
static int plan_human(ik_plan *plan, const humanoid_map *map, const humanoid_rest *rest,
                      bvhd_error *err)
{
    const bvh_clip *clip = plan->clip;
    if (map == NULL)
        return 0;
    int count;
    const int *path = ik_chain_joints(plan->chain, &count);
    int limit_count = 0;
    for (int k = 0; k < count && limit_count < PLAN_MAX_LIMITS; k++)
        if (ik_human_limit(map, rest, path[k], &plan->limits[limit_count]))
            limit_count++;
    if (limit_count > 0) {
        plan->limit_count = limit_count;
        plan->applied = IK_LIMITS_HUMAN;
    }
    if (plan->options.solver == IK_TWO_BONE && !plan->options.has_pole && count == 3 &&
        ik_human_pole(map, rest, path[0], path[1], path[2], &plan->pole_frame,
                      plan->pole_direction)) {
        size_t joints = (size_t)clip->joint_count;
        plan->fk_positions = malloc(joints * 3 * sizeof(double));
        plan->fk_orientations = malloc(joints * 4 * sizeof(double));
        if (!plan->fk_positions || !plan->fk_orientations)
            return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
        plan->default_pole = true;
        plan->pole_start = path[0];
        plan->pole_distance = vec3_length(clip->joints[path[1]].offset) +
                              vec3_length(clip->joints[path[2]].offset);
        if (!(plan->pole_distance > 0.0))
            plan->pole_distance = 1.0;
    }
    return 0;
}

/* The clip's body root (rig_body_root, with its humanoid map when one
 * builds), the joint whose frame space root means. */
static int body_root_of(const bvh_clip *clip)
{
    humanoid_map map;
    bvhd_error quiet = {0};
    bool mapped = humanoid_map_build(clip, NULL, 0, &map, &quiet) == 0;
    return rig_body_root(clip, mapped ? &map : NULL);
}

/* The path from the clip's root down to `body`, for space root. */
static int plan_body_path(ik_plan *plan, int body, bvhd_error *err)
{
    const bvh_clip *clip = plan->clip;
    int depth = 0;
    for (int j = body; j >= 0 && depth <= clip->joint_count; j = clip->joints[j].parent)
        depth++;
    plan->body_path = malloc((size_t)depth * sizeof *plan->body_path);
    if (plan->body_path == NULL)
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    plan->body_path_count = depth;
    for (int j = body, k = depth - 1; j >= 0 && k >= 0; j = clip->joints[j].parent, k--)
        plan->body_path[k] = j;
    return 0;
}

/* "unknown end joint 'lefthand_end'; did you mean 'LeftHand_end'?", the
 * suggestion only when a joint name is close (bvh_closest_joint). */
static int unknown_joint(const bvh_clip *clip, const char *role, const char *name,
                         bvhd_error *err)
{
    int closest = name ? bvh_closest_joint(clip, name) : -1;
    if (closest < 0)
        return bvhd_error_set(err, BVHD_E_NOT_FOUND, 0, 0, "unknown %s joint '%s'", role,
                              name ? name : "");
    return bvhd_error_set(err, BVHD_E_NOT_FOUND, 0, 0, "unknown %s joint '%s'; did you mean '%s'?",
                          role, name, clip->joints[closest].name);
}

/* Index of the joint named `name`, or a BVHD_E_NOT_FOUND naming `role`. */
static int resolve_joint(const bvh_clip *clip, const char *role, const char *name,
                         bvhd_error *err)
{
    int joint = bvh_find_joint(clip, name);
    return joint >= 0 ? joint : unknown_joint(clip, role, name, err);
}

/* What a plan takes from the goal itself, each time it is handed out: the
 * options (with the plan's limits), the target and its space. */
static void plan_apply_goal(ik_plan *plan, const ik_goal *goal)
{
    plan->options = goal->options;
    plan->options.limits = plan->limit_count > 0 ? plan->limits : NULL;
    plan->options.limit_count = plan->limit_count;
    plan->space = goal->space;
    memcpy(plan->target, goal->target, sizeof plan->target);
}

/* Frees the plan and everything it holds (never gives it back). */
static void plan_destroy(ik_plan *plan)
{
    if (plan == NULL)
        return;
    ik_chain_free(plan->chain);
    free(plan->body_path);
    free(plan->fk_positions);
    free(plan->fk_orientations);
    free(plan->block);
    free(plan);
}

/* ik_plan_new, with the humanoid map and rest of `cache` when given. */
static int plan_build(const bvh_clip *clip, const ik_clip_cache *cache, const ik_goal *goal,
                      ik_plan **plan_out, bvhd_error *err)
{
    *plan_out = NULL;
    int start = resolve_joint(clip, "start", goal->start, err);
    if (start < 0)
        return start;
    int end = resolve_joint(clip, "end", goal->end, err);
    if (end < 0)
        return end;
    if ((unsigned)goal->limits_mode > IK_LIMITS_EXPLICIT)
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0, "unknown limits mode");
    int named_count = goal->limits_mode == IK_LIMITS_EXPLICIT ? goal->limit_count : 0;
    if (named_count < 0 || named_count > IK_MAX_LIMITS)
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0, "at most %d limits", IK_MAX_LIMITS);
    ik_plan *plan = malloc(sizeof *plan);
    if (plan == NULL)
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    /* everything but the limits table, which is written up to limit_count */
    memset(plan, 0, offsetof(ik_plan, limits));
    memset(&plan->limit_count, 0, sizeof *plan - offsetof(ik_plan, limit_count));
    plan->clip = clip;
    plan->options = goal->options;
    plan->applied = IK_LIMITS_NONE;
    for (int i = 0; i < named_count; i++) {
        const ik_named_limit *named = &goal->limits[i];
        int joint = resolve_joint(clip, "limit", named->joint, err);
        if (joint < 0) {
            free(plan);
            return joint;
        }
        plan->limits[i] = (ik_limit){.joint = joint, .max_angle_deg = named->max_angle_deg,
                                     .has_euler_range = named->has_euler_range};
        memcpy(plan->limits[i].euler_min_deg, named->euler_min_deg, sizeof named->euler_min_deg);
        memcpy(plan->limits[i].euler_max_deg, named->euler_max_deg, sizeof named->euler_max_deg);
    }
    plan->limit_count = named_count;
    if (goal->limits_mode == IK_LIMITS_EXPLICIT)
        plan->applied = named_count > 0 ? IK_LIMITS_EXPLICIT : IK_LIMITS_NONE;
    int rc = ik_chain_new(clip, start, end, &plan->chain, err);
    /* the body path is built whatever the goal's space, so a pooled plan
     * serves goals of either space (plan_apply_goal sets it) */
    if (rc == 0)
        rc = plan_body_path(plan, cache ? cache->body_root : body_root_of(clip), err);
    if (rc == 0 && goal->limits_mode == IK_LIMITS_HUMAN) {
        if (cache) {
            rc = plan_human(plan, cache->humanoid ? &cache->map : NULL, &cache->rest, err);
        } else {
            humanoid_map map;
            humanoid_rest rest;
            rc = humanoid_of(clip, &map, &rest, err);
            if (rc >= 0)
                rc = plan_human(plan, rc ? &map : NULL, &rest, err);
        }
    }
    if (rc) {
        plan_destroy(plan);
        return rc;
    }
    plan_apply_goal(plan, goal);
    *plan_out = plan;
    return 0;
}

int ik_plan_new(const bvh_clip *clip, const ik_goal *goal, ik_plan **plan_out, bvhd_error *err)
{
    return plan_build(clip, NULL, goal, plan_out, err);
}

void ik_plan_free(ik_plan *plan)
{
    if (plan == NULL)
        return;
    ik_clip_cache *cache = plan->home;
    if (cache == NULL) {
        plan_destroy(plan);
        return;
    }
    ik_plan *evicted = NULL;
    pthread_mutex_lock(&cache->lock);
    if (cache->idle_count == IK_CLIP_CACHE_PLANS) {
        evicted = cache->idle[0];
        memmove(cache->idle, cache->idle + 1, (IK_CLIP_CACHE_PLANS - 1) * sizeof *cache->idle);
        cache->idle_count--;
    }
    cache->idle[cache->idle_count++] = plan;
    pthread_mutex_unlock(&cache->lock);
    plan_destroy(evicted);
}

/* ---- per clip ------------------------------------------------------------ */

int ik_clip_cache_new(const bvh_clip *clip, ik_clip_cache **cache_out, bvhd_error *err)
{
    *cache_out = NULL;
    ik_clip_cache *cache = calloc(1, sizeof *cache);
    if (cache == NULL)
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    cache->clip = clip;
    int rc = humanoid_of(clip, &cache->map, &cache->rest, err);
    if (rc < 0) {
        free(cache);
        return rc;
    }
    cache->humanoid = rc == 1;
    cache->body_root = body_root_of(clip);
    for (int i = 0; i < IK_CLIP_CACHE_FRAMES; i++)
        cache->asked[i] = -1;
    if (pthread_mutex_init(&cache->lock, NULL)) {
        free(cache);
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory (mutex)");
    }
    *cache_out = cache;
    return 0;
}

void ik_clip_cache_free(ik_clip_cache *cache)
{
    if (cache == NULL)
        return;
    for (int i = 0; i < cache->idle_count; i++)
        plan_destroy(cache->idle[i]);
    for (int i = 0; i < cache->frame_count; i++)
        ik_frame_texts_release(cache->frames[i]);
    pthread_mutex_destroy(&cache->lock);
    free(cache);
}

void ik_clip_cache_stats_get(ik_clip_cache *cache, ik_clip_cache_stats *out)
{
    pthread_mutex_lock(&cache->lock);
    out->built = cache->built;
    out->reused = cache->reused;
    pthread_mutex_unlock(&cache->lock);
}

/* ---- texts of starting poses ---------------------------------------------- */

const api_pose_texts *ik_frame_texts_get(const ik_frame_texts *texts)
{
    return texts ? texts->texts : NULL;
}

void ik_frame_texts_release(ik_frame_texts *texts)
{
    if (texts && atomic_fetch_sub_explicit(&texts->references, 1, memory_order_acq_rel) == 1) {
        free(texts->texts);
        free(texts->pose);
        free(texts);
    }
}

/* The texts of frame `frame` built now (two references), or NULL. */
static ik_frame_texts *frame_texts_build(const bvh_clip *clip, int frame, int precision)
{
    size_t joints = (size_t)clip->joint_count;
    double *pose = malloc((joints ? joints : 1) * 7 * sizeof *pose);
    ik_frame_texts *texts = malloc(sizeof *texts);
    if (pose == NULL || texts == NULL) {
        free(pose);
        free(texts);
        return NULL;
    }
    bvh_clip_frame_pose(clip, frame, pose, pose + joints * 4);
    texts->texts = api_pose_texts_new(clip, pose, pose + joints * 4, precision);
    if (texts->texts == NULL) {
        free(pose);
        free(texts);
        return NULL;
    }
    texts->pose = pose; /* kept: the starting pose of solves from this frame */
    texts->frame = frame;
    atomic_init(&texts->references, 2);
    return texts;
}

ik_frame_texts *ik_clip_cache_frame_texts(ik_clip_cache *cache, int frame, int precision)
{
    if (frame < 0 || frame >= cache->clip->frame_count)
        return NULL;
    pthread_mutex_lock(&cache->lock);
    for (int i = cache->frame_count - 1; i >= 0; i--) {
        ik_frame_texts *found = cache->frames[i];
        if (found->frame == frame && found->texts->precision == precision) {
            atomic_fetch_add_explicit(&found->references, 1, memory_order_relaxed);
            memmove(cache->frames + i, cache->frames + i + 1,
                    (size_t)(cache->frame_count - i - 1) * sizeof *cache->frames);
            cache->frames[cache->frame_count - 1] = found;
            pthread_mutex_unlock(&cache->lock);
            return found;
        }
    }
    bool again = false;
    for (int i = 0; i < IK_CLIP_CACHE_FRAMES; i++)
        if (cache->asked[i] == frame) {
            cache->asked[i] = -1;
            again = true;
        }
    if (!again) {
        cache->asked[cache->asked_next] = frame;
        cache->asked_next = (cache->asked_next + 1) % IK_CLIP_CACHE_FRAMES;
    }
    pthread_mutex_unlock(&cache->lock);
    if (!again)
        return NULL;
    ik_frame_texts *built = frame_texts_build(cache->clip, frame, precision);
    if (built == NULL)
        return NULL;
    ik_frame_texts *evicted = NULL;
    pthread_mutex_lock(&cache->lock);
    if (cache->frame_count == IK_CLIP_CACHE_FRAMES) {
        evicted = cache->frames[0];
        memmove(cache->frames, cache->frames + 1,
                (IK_CLIP_CACHE_FRAMES - 1) * sizeof *cache->frames);
        cache->frame_count--;
    }
    cache->frames[cache->frame_count++] = built;
    pthread_mutex_unlock(&cache->lock);
    ik_frame_texts_release(evicted);
    return built;
}

/* Whether an idle plan is the one `goal` would build. */
static bool plan_fits(const ik_plan *plan, const ik_goal *goal)
{
    return plan->solver == goal->options.solver && plan->goal_pole == goal->options.has_pole &&
           plan->mode == goal->limits_mode && strcmp(plan->start_name, goal->start) == 0 &&
           strcmp(plan->end_name, goal->end) == 0;
}

int ik_plan_take(ik_clip_cache *cache, const ik_goal *goal, ik_plan **plan_out,
                 bvhd_error *err)
{
    *plan_out = NULL;
    bool poolable = goal->limits_mode == IK_LIMITS_HUMAN || goal->limits_mode == IK_LIMITS_NONE;
    ik_plan *plan = NULL;
    pthread_mutex_lock(&cache->lock);
    for (int i = cache->idle_count - 1; poolable && i >= 0; i--)
        if (plan_fits(cache->idle[i], goal)) {
            plan = cache->idle[i];
            memmove(cache->idle + i, cache->idle + i + 1,
                    (size_t)(cache->idle_count - i - 1) * sizeof *cache->idle);
            cache->idle_count--;
            cache->reused++;
            break;
        }
    if (plan == NULL)
        cache->built++;
    pthread_mutex_unlock(&cache->lock);
    if (plan) {
        plan_apply_goal(plan, goal);
        *plan_out = plan;
        return 0;
    }
    int rc = plan_build(cache->clip, cache, goal, &plan, err);
    if (rc)
        return rc;
    if (poolable && strlen(goal->start) < IK_NAME_MAX && strlen(goal->end) < IK_NAME_MAX) {
        plan->home = cache;
        snprintf(plan->start_name, sizeof plan->start_name, "%s", goal->start);
        snprintf(plan->end_name, sizeof plan->end_name, "%s", goal->end);
        plan->solver = goal->options.solver;
        plan->goal_pole = goal->options.has_pole;
        plan->mode = goal->limits_mode;
    }
    *plan_out = plan;
    return 0;
}

ik_limits_mode ik_plan_limits(const ik_plan *plan)
{
    return plan->applied;
}

bool ik_plan_pole(const ik_plan *plan, double pole_world[3])
{
    if (plan->options.has_pole)
        vec3_copy(pole_world, plan->options.pole);
    return plan->options.has_pole;
}

const bvh_clip *ik_plan_clip(const ik_plan *plan)
{
    return plan->clip;
}

const ik_chain *ik_plan_chain(const ik_plan *plan)
{
    return plan->chain;
}

int ik_plan_solve(ik_plan *plan, const bvh_clip *clip, const double *in_rotations,
                  const double *in_translations, double *out_rotations, double *out_translations,
                  ik_result *result, double target_world[3], bvhd_error *err)
{
    if (clip != plan->clip || ik_chain_clip(plan->chain) != clip)
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0,
                              "the IK chain was built on another clip; resolve the goal again");
    double world[3];
    if (plan->space == IK_SPACE_ROOT) {
        /* the body root's global transform in the input pose, composed
         * down its path (P_k = P_parent + Q_parent · t_k, Q_k = Q_parent · R_k;
         * the clip's root has no parent: its local transform is its global one) */
        double position[3] = {0.0, 0.0, 0.0}, orientation[4] = {0.0, 0.0, 0.0, 1.0};
        for (int k = 0; k < plan->body_path_count; k++) {
            int joint = plan->body_path[k];
            double step[3], turned_q[4];
            quat_rotate(step, orientation, in_translations + 3 * joint);
            vec3_add(position, position, step);
            quat_mul(turned_q, orientation, in_rotations + 4 * joint);
            memcpy(orientation, turned_q, sizeof orientation);
        }
        double turned[3];
        quat_rotate(turned, orientation, plan->target);
        vec3_add(world, position, turned);
    } else {
        vec3_copy(world, plan->target);
    }
    if (target_world)
        vec3_copy(target_world, world);
    if (plan->default_pole) {
        /* the base plus the limb's length along the pole direction, turned
         * by the frame joint's orientation in the input pose */
        fk_pose(clip, in_rotations, in_translations, plan->fk_positions, plan->fk_orientations);
        double direction[3];
        quat_rotate(direction, plan->fk_orientations + 4 * plan->pole_frame, plan->pole_direction);
        vec3_scale(direction, direction, plan->pole_distance);
        vec3_add(plan->options.pole, plan->fk_positions + 3 * plan->pole_start, direction);
        plan->options.has_pole = true;
    }
    return ik_solve(plan->chain, &plan->options, in_rotations, in_translations, world,
                    out_rotations, out_translations, result, err);
}

/* ======================================================================
 * one request, encoded
 * ====================================================================== */

static double now_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e6 + ts.tv_nsec / 1e3;
}

/* Fill the starting local pose; returns 0 or a bvhd_code. */
static int starting_pose(const bvh_clip *clip, const ik_request *request, double *rotations,
                         double *translations, int *frame_out, double *time_out, bvhd_error *err)
{
    size_t joints = (size_t)clip->joint_count;
    *frame_out = -1;
    *time_out = 0.0;
    switch (request->source) {
    case IK_POSE_FRAME:
        if (request->frame < 0 || request->frame >= clip->frame_count)
            return bvhd_error_set(err, BVHD_E_RANGE, 0, 0,
                                  "no frame %d in the clip (it has frames 0 to %d)", request->frame,
                                  clip->frame_count - 1);
        bvh_clip_frame_pose(clip, request->frame, rotations, translations);
        *frame_out = request->frame;
        *time_out = request->frame * clip->frame_time_s;
        return 0;
    case IK_POSE_REST:
        for (size_t j = 0; j < joints; j++) {
            rotations[4 * j] = rotations[4 * j + 1] = rotations[4 * j + 2] = 0.0;
            rotations[4 * j + 3] = 1.0;
            memcpy(translations + 3 * j, clip->joints[j].offset, 3 * sizeof(double));
        }
        return 0;
    case IK_POSE_TIME: {
        double position;
        int rc = sample_pose(clip, request->time_s, request->loop, rotations, translations,
                             &position);
        if (rc == BVHD_E_ARGUMENT)
            return bvhd_error_set(err, rc, 0, 0, "t must be a finite number of seconds");
        if (rc)
            return bvhd_error_set(err, rc, 0, 0, "the clip has no frames");
        *frame_out = (int)floor(position);
        *time_out = position * clip->frame_time_s;
        return 0;
    }
    case IK_POSE_CHANNELS:
        for (int c = 0; c < clip->channel_count; c++)
            if (!isfinite(request->channels[c]))
                return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0, "channels[%d] is not finite", c);
        bvh_channels_to_pose(clip, request->channels, rotations, translations);
        return 0;
    }
    return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0, "unknown pose source");
}

/* The plan's buffer of at least `doubles` values (grown, contents not
 * kept), or NULL when out of memory. */
static double *plan_block(ik_plan *plan, size_t doubles)
{
    if (plan->block_doubles < doubles) {
        double *grown = malloc(doubles * sizeof *grown);
        if (grown == NULL)
            return NULL;
        free(plan->block);
        plan->block = grown;
        plan->block_doubles = doubles;
    }
    return plan->block;
}

/* Solve (on the clip of `cache` when it is given); with `want_pose`, also
 * the solved pose's FK and channel row. */
static int solve(const bvh_clip *clip, ik_clip_cache *cache, const ik_request *request,
                 const ik_frame_texts *texts, bool want_pose, ik_solution *out,
                 ik_summary *summary_out, bvhd_error *err)
{
    const ik_goal *goal = &request->goal;
    size_t joints = (size_t)clip->joint_count;
    int iterations = goal->options.max_iterations ? goal->options.max_iterations
                                                  : IK_DEFAULT_ITERATIONS;
    if (iterations < 1 || iterations > IK_MAX_ITERATIONS)
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0, "iterations must be 1 .. %d",
                              IK_MAX_ITERATIONS);
    ik_plan *plan;
    int rc = cache ? ik_plan_take(cache, goal, &plan, err) : ik_plan_new(clip, goal, &plan, err);
    if (rc)
        return rc;
    /* one block: input pose, output pose, FK, trace, channel row */
    size_t doubles = joints * (7 + 7 + 7) + (size_t)iterations + (size_t)clip->channel_count;
    double *block = plan_block(plan, doubles);
    if (block == NULL) {
        ik_plan_free(plan);
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory");
    }
    double *in_r = block, *in_t = in_r + joints * 4;
    double *out_r = in_t + joints * 3, *out_t = out_r + joints * 4;
    double *pos = out_t + joints * 3, *ori = pos + joints * 3;
    double *trace = ori + joints * 4, *row = trace + iterations;

    int frame_number;
    double time_s, target_world[3];
    bool from_texts = texts && request->source == IK_POSE_FRAME && texts->frame == request->frame;
    /* the starting pose: the kept one of the frame (as starting_pose would
     * compute it, read in place), or computed into in_r, in_t */
    const double *start_r = in_r, *start_t = in_t;
    if (from_texts) {
        start_r = texts->pose;
        start_t = texts->pose + joints * 4;
        frame_number = request->frame;
        time_s = request->frame * clip->frame_time_s;
        rc = 0;
    } else {
        rc = starting_pose(clip, request, in_r, in_t, &frame_number, &time_s, err);
    }
    ik_result result = {.trace = trace};
    double elapsed = 0.0;
    if (rc == 0) {
        double t0 = now_us();
        rc = ik_plan_solve(plan, clip, start_r, start_t, out_r, out_t, &result, target_world,
                           err);
        elapsed = now_us() - t0;
    }
    if (rc == 0 && summary_out)
        *summary_out = (ik_summary){result.reached, result.error, result.iterations, elapsed};
    if (rc || !want_pose) {
        ik_plan_free(plan);
        return rc;
    }
    if (from_texts) /* the starting pose's FK is kept with its texts */
        fk_pose_from(clip, out_r, out_t, start_r, start_t, texts->texts->values,
                     texts->texts->values + joints * 3, pos, ori);
    else
        fk_pose(clip, out_r, out_t, pos, ori);
    if (from_texts)
        bvh_pose_to_channels_from(clip, out_r, out_t, start_r, start_t,
                                  texts->texts->values + joints * 11 + 3, row);
    else
        bvh_pose_to_channels(clip, out_r, out_t, row);
    *out = (ik_solution){
        .clip = clip, .solver = goal->options.solver, .reached = result.reached,
        .error = result.error, .tolerance = result.tolerance, .iterations = result.iterations,
        .trace = trace, .elapsed_us = elapsed, .space = goal->space, .frame = frame_number,
        .time_s = time_s, .positions = pos, .orientations = ori, .rotations = out_r,
        .root_position = out_t, .channels = row, .limits = ik_plan_limits(plan),
        .owned_plan = plan};
    out->chain = ik_chain_joints(ik_plan_chain(plan), &out->chain_count);
    memcpy(out->target, target_world, sizeof out->target);
    out->has_pole = ik_plan_pole(plan, out->pole);
    return 0;
}

int ik_run_solve(const bvh_clip *clip, const ik_request *request, ik_solution *out,
                 bvhd_error *err)
{
    return solve(clip, NULL, request, NULL, true, out, NULL, err);
}

int ik_run_solve_cached(ik_clip_cache *cache, const ik_request *request, ik_solution *out,
                        bvhd_error *err)
{
    return solve(cache->clip, cache, request, NULL, true, out, NULL, err);
}

int ik_run_solve_cached_from(ik_clip_cache *cache, const ik_request *request,
                             const ik_frame_texts *texts, ik_solution *out, bvhd_error *err)
{
    return solve(cache->clip, cache, request, texts, true, out, NULL, err);
}

void ik_solution_fini(ik_solution *solution)
{
    ik_plan_free(solution->owned_plan);
    memset(solution, 0, sizeof *solution);
}

int ik_run(const bvh_clip *clip, const ik_request *request, json_t **result_out,
           ik_summary *summary_out, bvhd_error *err)
{
    if (result_out)
        *result_out = NULL;
    ik_solution solution;
    int rc = solve(clip, NULL, request, NULL, result_out != NULL, &solution, summary_out, err);
    if (rc || result_out == NULL)
        return rc;
    *result_out = api_ik_result_new(&solution);
    ik_solution_fini(&solution);
    if (*result_out == NULL)
        return bvhd_error_set(err, BVHD_E_NOMEM, 0, 0, "out of memory encoding the result");
    return 0;
}

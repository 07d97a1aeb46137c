/* ik_run.h - an IK goal, resolved against one clip and solved.
 *
 * An ik_goal is what a user asks for (joint names, target, solver options,
 * limits by joint name), decoded once by api/request.c from POST /ik and
 * from the stream's "ik" message alike, or filled by the CLI. ik_plan_new()
 * resolves it against one clip (names to joints, the chain built);
 * ik_plan_solve() is the one solver call of every front end. ik_run()
 * solves one ik_request (a goal plus where the starting pose comes from)
 * and encodes the IK result object, for `bvhd ik`, `bvhd ik-compare` and
 * POST /ik:
 *   {"solver","reached","error","tolerance","iterations","trace":[error
 *    after each iteration],"elapsed_us","chain":[joint names base→end],
 *    "space","target":[world x,y,z],"frame":{FRAME},
 *    "rotations":[[x,y,z,w] local rotation of every joint],
 *    "root_position":[x,y,z],"channels":[one MOTION row],
 *    "limits":"human"|"none"|"explicit" (what was applied),
 *    "pole":[world x,y,z] or null (the pole two_bone used)}
 * `channels` reproduces the solved pose exactly when fed to FK or written
 * into a BVH file.
 */
#ifndef BVHD_API_IK_RUN_H
#define BVHD_API_IK_RUN_H

#include <jansson.h>
#include <stdbool.h>

#include "core/bvh.h"
#include "core/ik.h"

enum { IK_NAME_MAX = 128, IK_MAX_LIMITS = 64 };

/* Where the target is given: world space, or the BODY root's frame at the
 * solved time (P_body + Q_body · target, the body root's global position
 * and orientation in the starting pose), so that on a playing clip it
 * travels with the character. The body root is core/rig.h's
 * rig_body_root: the humanoid map's hips, else the child of a still
 * reference root, else the clip's root. */
typedef enum { IK_SPACE_WORLD = 0, IK_SPACE_ROOT } ik_space;

const char *ik_space_name(ik_space space);

/* A rotation limit of a joint named by the user (see ik_limit). */
typedef struct {
    char joint[IK_NAME_MAX];
    double max_angle_deg;
    bool has_euler_range;
    double euler_min_deg[3];
    double euler_max_deg[3];
} ik_named_limit;

/* Which joint limits a goal asks for:
 *   IK_LIMITS_HUMAN (the default, zero): human ranges (core/ik_human.h) on
 *     every joint of the chain the clip's humanoid map knows, and for
 *     two_bone on an upperLeg->lowerLeg->foot or upperArm->lowerArm->hand
 *     chain without a pole, the knee forward / elbow backward pole. A clip
 *     that is not humanoid, or a chain of no mapped joint, gets none (the
 *     result says "limits": "none").
 *   IK_LIMITS_NONE: no limits and no default pole: today's solve exactly.
 *   IK_LIMITS_EXPLICIT: exactly the goal's `limits`, nothing else. */
typedef enum { IK_LIMITS_HUMAN = 0, IK_LIMITS_NONE, IK_LIMITS_EXPLICIT } ik_limits_mode;

/* "human", "none", "explicit"; parse returns -1 for anything else (only
 * "human" and "none" parse: explicit limits are an array). */
const char *ik_limits_mode_name(ik_limits_mode mode);
int ik_limits_mode_parse(const char *name);

/* What a user asks IK to do; plain data, no references to the wire. */
typedef struct {
    char start[IK_NAME_MAX];   /* joint names: the fixed base and the end */
    char end[IK_NAME_MAX];
    double target[3];          /* in `space`, clip units */
    ik_space space;
    ik_options options;        /* solver, iterations, tolerance, damping, pole;
                                  `limits` is set by ik_plan_new */
    ik_limits_mode limits_mode;
    int limit_count;           /* IK_LIMITS_EXPLICIT only */
    ik_named_limit limits[IK_MAX_LIMITS];
} ik_goal;

typedef enum { IK_POSE_FRAME = 0, IK_POSE_REST, IK_POSE_TIME, IK_POSE_CHANNELS } ik_pose_source;

/* One solve of ik_run: a goal and its starting pose. */
typedef struct {
    ik_goal goal;
    ik_pose_source source;      /* where the starting pose comes from */
    int frame;                  /* IK_POSE_FRAME */
    double time_s;              /* IK_POSE_TIME */
    bool loop;                  /* IK_POSE_TIME */
    const double *channels;     /* IK_POSE_CHANNELS: clip->channel_count values */
} ik_request;

/* A goal resolved against one clip: its chain and joint limits (for
 * IK_LIMITS_HUMAN, the clip's humanoid map and normalised rest are built
 * here, once per plan). */
typedef struct ik_plan ik_plan;

/* Resolve `goal` against `clip` (which must outlive the plan). Fails with
 * BVHD_E_NOT_FOUND for an unknown joint (the message names it, with the
 * closest joint name when one is close), BVHD_E_ARGUMENT for a chain that
 * cannot be built. *plan_out is NULL on failure. */
int ik_plan_new(const bvh_clip *clip, const ik_goal *goal, ik_plan **plan_out, bvhd_error *err);

/* Frees the plan; a plan that came from an ik_clip_cache goes back to it
 * instead (to be handed out again for the same chain). NULL is a no-op. */
void ik_plan_free(ik_plan *plan);

/* ---- per clip: what every plan of one clip shares ------------------------
 *
 * An ik_clip_cache belongs to one clip (which must outlive it) and is built
 * once for it: the clip's humanoid map and normalised rest (what human
 * limits and default poles are computed from, otherwise rebuilt by every
 * ik_plan_new), and a small pool of idle plans keyed by the chain's joint
 * names, the solver, whether a pole is given and the limits mode (explicit
 * limits are never pooled). A plan is taken out of the pool by one caller
 * at a time and given back by ik_plan_free, so solves on different threads
 * never share a chain's scratch memory. The humanoid part never changes
 * after ik_clip_cache_new; the pool is guarded by a mutex held only to take
 * or give back a plan. A replaced clip gets a new cache with its clip: no
 * plan or map of the old clip can be handed out for it.
 */
typedef struct ik_clip_cache ik_clip_cache;

/* Idle plans kept per clip cache; a plan given back to a full pool
 * replaces the least recently given one (which is freed). */
enum { IK_CLIP_CACHE_PLANS = 4 };

/* A new cache of `clip` (its humanoid map and rest built now). Returns 0,
 * or BVHD_E_NOMEM (*cache_out NULL). A clip that is not humanoid gets a
 * cache all the same (its plans get no human limits, as with ik_plan_new). */
int ik_clip_cache_new(const bvh_clip *clip, ik_clip_cache **cache_out, bvhd_error *err);

/* Frees the cache and its idle plans. Every plan taken from it must have
 * been given back (ik_plan_free) before. NULL is a no-op. */
void ik_clip_cache_free(ik_clip_cache *cache);

/* As ik_plan_new on the cache's clip, with the cache's humanoid map and
 * rest, and an idle plan of the same key reused when the pool has one (its
 * target, space and options are then the goal's). Same results and errors
 * as ik_plan_new. Give the plan back with ik_plan_free. */
int ik_plan_take(ik_clip_cache *cache, const ik_goal *goal, ik_plan **plan_out,
                 bvhd_error *err);

/* The texts of recent frames' starting poses (api/encode.h's
 * api_pose_texts), for writing results from those frames: a reference
 * counted, immutable set, up to IK_CLIP_CACHE_FRAMES frames per cache
 * (least recently used out). A frame's texts are built the second time it
 * is asked for within the recent frames, so a run of solves on ever new
 * frames formats nothing twice. */
enum { IK_CLIP_CACHE_FRAMES = 4 };
typedef struct ik_frame_texts ik_frame_texts;
struct api_pose_texts;

/* A new reference to the texts of frame `frame` at `precision` (jsonw's),
 * or NULL: not built yet (first ask), out of memory, or no such frame. */
ik_frame_texts *ik_clip_cache_frame_texts(ik_clip_cache *cache, int frame, int precision);
/* The texts (NULL for NULL). */
const struct api_pose_texts *ik_frame_texts_get(const ik_frame_texts *texts);
/* Let go of a reference (NULL is a no-op). */
void ik_frame_texts_release(ik_frame_texts *texts);

/* Pool counters (for tests): plans built and plans reused. */
typedef struct {
    unsigned long built;
    unsigned long reused;
} ik_clip_cache_stats;
void ik_clip_cache_stats_get(ik_clip_cache *cache, ik_clip_cache_stats *out);

/* The clip the plan was resolved against; its chain. */
const bvh_clip *ik_plan_clip(const ik_plan *plan);
const ik_chain *ik_plan_chain(const ik_plan *plan);

/* Solve the plan on a local pose of `clip` (joint_count rotations and
 * translations), writing the solved local pose and the result; the target
 * is taken to world space from the body root of the INPUT pose when the
 * goal's space is root, and written to target_world (optional). Refuses (BVHD_E_ARGUMENT)
 * a clip that is not the plan's: its buffers would not fit the chain.
 * Otherwise as ik_solve(). */
int ik_plan_solve(ik_plan *plan, const bvh_clip *clip, const double *in_rotations,
                  const double *in_translations, double *out_rotations, double *out_translations,
                  ik_result *result, double target_world[3], bvhd_error *err);

/* The pole the last ik_plan_solve used (the goal's, or the default one,
 * taken from that solve's INPUT pose), in world space; false when it used
 * none. */
bool ik_plan_pole(const ik_plan *plan, double pole_world[3]);

/* The limits the plan applies: IK_LIMITS_HUMAN only when at least one
 * human limit is on the chain, IK_LIMITS_NONE when nothing is limited. */
ik_limits_mode ik_plan_limits(const ik_plan *plan);

/* Numbers of one solve, for tables (ik-compare). */
typedef struct {
    bool reached;
    double error;
    int iterations;
    double elapsed_us;
} ik_summary;

/* One solved request, as plain data: what the IK result object carries
 * (api/encode.h writes it, as a jansson object or straight to text). The
 * pointers are into memory the solution owns (ik_solution_fini frees it);
 * chain points into the plan it keeps. */
typedef struct {
    const bvh_clip *clip;
    ik_solver solver;
    bool reached;
    double error, tolerance;
    int iterations;
    const double *trace;          /* iterations errors */
    double elapsed_us;
    const int *chain;             /* chain_count joints, base -> end */
    int chain_count;
    ik_space space;
    double target[3];             /* world */
    int frame;                    /* the FRAME's number (-1: rest or channels) */
    double time_s;
    const double *positions;      /* joint_count x 3, global, solved */
    const double *orientations;   /* joint_count x 4, global [x, y, z, w] */
    const double *rotations;      /* joint_count x 4, local, solved */
    const double *root_position;  /* 3 */
    const double *channels;       /* clip->channel_count, one MOTION row */
    ik_limits_mode limits;
    bool has_pole;
    double pole[3];
    ik_plan *owned_plan;          /* its buffers hold the arrays above */
} ik_solution;

/* Solve the request on `clip` into *out (filled on success only; release
 * it with ik_solution_fini). Errors as ik_run's. */
int ik_run_solve(const bvh_clip *clip, const ik_request *request, ik_solution *out,
                 bvhd_error *err);

/* The same on the clip of `cache`, its plan from ik_plan_take (the
 * solution's buffers are the plan's, kept with it between solves). The
 * result is ik_run_solve's on that clip, number for number. */
int ik_run_solve_cached(ik_clip_cache *cache, const ik_request *request, ik_solution *out,
                        bvhd_error *err);

/* ik_run_solve_cached with the cache's texts of the starting frame
 * (ik_clip_cache_frame_texts of request->frame, or NULL): the starting
 * pose is then the one kept with them (not computed from the MOTION row
 * again), and the channel row converts only the joints the solve moved and
 * copies the others from the texts' values. The result is
 * ik_run_solve_cached's, bit for bit;
 * texts of another frame, or a request not from a frame, are not used. */
int ik_run_solve_cached_from(ik_clip_cache *cache, const ik_request *request,
                             const ik_frame_texts *texts, ik_solution *out, bvhd_error *err);
void ik_solution_fini(ik_solution *solution);

/* Solve the request on `clip`. On success returns 0 and, when result_out
 * is non-NULL, stores a new reference to the result object; summary_out
 * (optional) receives the headline numbers. On failure returns a negative
 * bvhd_code with err naming what is wrong (an unknown joint, a frame out of
 * range, a non-finite target, ...). */
int ik_run(const bvh_clip *clip, const ik_request *request, json_t **result_out,
           ik_summary *summary_out, bvhd_error *err);

#endif

/* retarget.h - one humanoid clip's motion on another humanoid's skeleton.
 *
 * SOURCE's motion, TARGET's skeleton: the result has TARGET's joints and
 * channels (as its file lists them) and SOURCE's frame count and frame
 * time. Both clips go through their humanoid map and normalised rest pose
 * (humanoid.h, whose notation this file uses: F the facing, G_b a bone's
 * normalised global rotation, N_b its normalised local rotation).
 *
 * ---- The level facing H ----------------------------------------------------
 * humanoid.h's F takes "up" from the rest pose's hips -> head, so it leans
 * with the rest skeleton's spine (CMU's T-pose: 2.9°, a walking frame:
 * 2-6°). Carrying the motion through F alone would tilt the ground plane
 * by the difference. Retargeting uses a level facing per rig instead:
 *   up_world = the world axis (±X, ±Y or ±Z) nearest to F⁻¹·(+Y);
 *   H takes up_world -> +Y and the horizontal part of F⁻¹·(+X) (the rig's
 *   left) -> +X.
 * For the usual Y-up rig H is a turn about Y, the heading of F.
 *
 * ---- Per frame ---------------------------------------------------------------
 *   1. N_b of the source frame (humanoid_normalise), composed into G_b
 *      along the source's mapped parents.
 *   2. Each bone the target maps takes the source's G_b; a bone the source
 *      does not map takes its target parent's (so it keeps its rest
 *      relation to it: N = identity). Every G_b is then turned by
 *      D = F_t · H_t⁻¹ · H_s · F_s⁻¹, so that every bone's direction in the
 *      target's world is R = H_t⁻¹ · H_s applied to its direction in the
 *      source's world: the same motion, level on both sides.
 *   3. N_b on the target's parents, humanoid_denormalise with identity
 *      for every joint the target does not map (held at rest: identity
 *      local rotation, OFFSET translation).
 *   4. The hips' world position: P_t = R · s · P_s, s = leg_t / leg_s,
 *      where leg = upper + lower leg length at rest (hip -> knee -> ankle,
 *      the mean of both sides; independent of the rest pose's angles and
 *      of where its feet stand). The scaling is about the world origin, so
 *      a ground at height 0 stays at height 0 and the horizontal travel
 *      scales by s. The hips' own position channels carry it, or, when it
 *      has none, those of its nearest ancestor with all three; without
 *      any, the hips keep their OFFSET.
 *   5. One MOTION row of the target's channels (bvh_pose_to_channels).
 * Direction-wise the result is exact: each mapped limb's joint -> child
 * direction in canonical space (through H) is the source's. A bone's twist
 * about its own aim is carried over as a rotation from the rig's rest
 * twist (humanoid.h), so rigs whose rest twists differ differ by it.
 *
 * ---- Rest poses ----------------------------------------------------------------
 * A rig's rest is its zero pose (every R_i = identity) unless that pose does
 * not stand: retarget_rest_pick returns frame 0 for a rig whose zero pose
 * does not have both legs pointing away from the head (Bandai Namco's zero
 * pose lies along its local X axes).
 *
 * Pure: libc and libm only. retarget_plan_build and retarget_clip_new
 * allocate once; retarget_frame never allocates (caller's scratch).
 */
#ifndef BVHD_CORE_RETARGET_H
#define BVHD_CORE_RETARGET_H

#include <stdbool.h>
#include <stddef.h>

#include "bvh.h"
#include "error.h"
#include "humanoid.h"

typedef struct {
    const bvh_clip *source, *target;
    humanoid_map source_map, target_map;
    humanoid_rest source_rest, target_rest;
    double source_level[4], target_level[4]; /* H_s, H_t: rig world -> level canonical */
    double world_turn[4];                    /* R = H_t⁻¹ · H_s: source world -> target world */
    double root_turn[4];                     /* D = F_t · H_t⁻¹ · H_s · F_s⁻¹ (canonical) */
    double source_leg, target_leg;           /* upper + lower leg at rest, clip units */
    double scale;                            /* s = target_leg / source_leg */
    int translating_joint;                   /* target joint whose position channels move
                                                the hips, -1 when none */
    double translation_rest[3];              /* its OFFSET */
    double translation_frame[4];             /* its parent's rest orientation (world) */
    double hips_rest[3];                     /* the target hips' world position at rest */
} retarget_plan;

/* The rest pose humanoid_rest_build should use for `clip` (see the top of
 * this file): NULL for the zero pose, or frame 0's local rotations, written
 * into `frame0_rotations` (caller-owned, joint_count × 4) and returned. */
const double *retarget_rest_pick(const bvh_clip *clip, const humanoid_map *map,
                                 double *frame0_rotations);

/* Prepare a retargeting of `source` onto `target` with their maps (from
 * humanoid_map_build) and rest local rotations (joint_count × 4 each, NULL
 * for the zero pose; see retarget_rest_pick). Both clips must outlive the
 * plan. Returns 0, BVHD_E_ARGUMENT when a map is not humanoid (the message
 * says which clip and names the missing required bones) or a rest pose has
 * no facing, no leg length or the source has no frames, or BVHD_E_NOMEM. */
int retarget_plan_build(const bvh_clip *source, const humanoid_map *source_map,
                        const double *source_rest_rotations, const bvh_clip *target,
                        const humanoid_map *target_map, const double *target_rest_rotations,
                        retarget_plan *plan, bvhd_error *err);

/* The level facing H of a rig from its facing F (humanoid_rest.facing):
 * the world axis nearest to F⁻¹·(+Y) -> +Y, the horizontal part of
 * F⁻¹·(+X) -> +X (see the top of this file). Returns false, level
 * untouched, when the rig's left direction is vertical. */
bool retarget_level_facing(const double facing[4], double level[4]);

/* Doubles of scratch retarget_frame needs. */
size_t retarget_scratch_doubles(const retarget_plan *plan);

/* Frame `frame` (0 <= frame < source frame_count) of the source as one
 * MOTION row of the target: target->channel_count values into row_out.
 * scratch: retarget_scratch_doubles(plan) doubles. No allocation. */
void retarget_frame(const retarget_plan *plan, int frame, double *row_out, double *scratch);

/* The whole clip: a new clip with the target's joints and the source's
 * frames and frame time, ready for
 * bvh_write. Returns 0 or BVHD_E_NOMEM; *clip_out is NULL on failure. */
int retarget_clip_new(const retarget_plan *plan, bvh_clip **clip_out, bvhd_error *err);

/* ---- all of it at once ---------------------------------------------------------- */
typedef struct {
    double scale;              /* s */
    bool source_rest_frame0;   /* the rest retarget_rest_pick chose: frame 0, */
    bool target_rest_frame0;   /* else the zero pose */
} retarget_summary;

/* Map both clips (humanoid_map_build with the caller's overrides, which may
 * be NULL when their count is 0), pick their rests (retarget_rest_pick),
 * plan and run: *clip_out is a new clip (free with bvh_clip_free), summary
 * (may be NULL) says what was chosen. Errors as humanoid_map_build (the
 * message starts "source map: " or "target map: ") and
 * retarget_plan_build. */
int retarget_new(const bvh_clip *source, const humanoid_override *source_overrides,
                 int source_override_count, const bvh_clip *target,
                 const humanoid_override *target_overrides, int target_override_count,
                 bvh_clip **clip_out, retarget_summary *summary, bvhd_error *err);

#endif

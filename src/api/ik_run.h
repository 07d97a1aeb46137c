/* ik_run.h - one IK request, solved and encoded as the IK result object.
 *
 * Shared by `bvhd ik`, `bvhd ik-compare`, POST /ik and the stream's ik
 * messages, so they all answer with the same object:
 *   {"solver","reached","error","tolerance","iterations","trace":[error
 *    after each iteration],"elapsed_us","chain":[joint names base→end],"frame":{FRAME},
 *    "rotations":[[x,y,z,w] local rotation of every joint],
 *    "root_position":[x,y,z],"channels":[one MOTION row]}
 * `channels` reproduces the solved pose exactly when fed to FK or written
 * into a BVH file.
 */
#ifndef BVHD_API_IK_RUN_H
#define BVHD_API_IK_RUN_H

#include <jansson.h>
#include <stdbool.h>

#include "core/bvh.h"
#include "core/ik.h"

typedef enum { IK_POSE_FRAME = 0, IK_POSE_REST, IK_POSE_TIME, IK_POSE_CHANNELS } ik_pose_source;

typedef struct {
    const char *start;          /* joint names */
    const char *end;
    double target[3];
    ik_options options;         /* solver, iterations, tolerance, damping, pole, limits */
    ik_pose_source source;      /* where the starting pose comes from */
    int frame;                  /* IK_POSE_FRAME */
    double time_s;              /* IK_POSE_TIME */
    bool loop;                  /* IK_POSE_TIME */
    const double *channels;     /* IK_POSE_CHANNELS: clip->channel_count values */
} ik_request;

/* Numbers of one solve, for tables (ik-compare). */
typedef struct {
    bool reached;
    double error;
    int iterations;
    double elapsed_us;
} ik_summary;

/* Solve the request on `clip`. On success returns 0 and, when result_out
 * is non-NULL, stores a new reference to the result object; summary_out
 * (optional) receives the headline numbers. On failure returns a negative
 * bvhd_code with err naming what is wrong (an unknown joint, a frame out of
 * range, a non-finite target, ...). */
int ik_run(const bvh_clip *clip, const ik_request *request, json_t **result_out,
           ik_summary *summary_out, bvhd_error *err);

#endif

/* ik_options.h - the solver options of an IK request, read from JSON.
 *
 * POST /ik and the stream's "ik" message take the same optional fields:
 *   "solver"     "ccd" (default), "fabrik", "dls" or "two_bone"
 *   "iterations" an integer 1 .. IK_MAX_ITERATIONS (default 20)
 *   "tolerance"  a positive number, clip units (default 1e-3 × chain length)
 *   "damping"    a positive number, dls only (default 0.05)
 *   "pole"       [x, y, z], two_bone only: bend toward this world point
 * One reader serves both, so they accept and refuse exactly the same.
 */
#ifndef BVHD_API_IK_OPTIONS_H
#define BVHD_API_IK_OPTIONS_H

#include <jansson.h>
#include <stddef.h>

#include "core/ik.h"

/* Read the fields above from `object` into `options` (fields absent from
 * the object are left as they are). Returns 0, or -1 with a message naming
 * the bad field in `message` (`size` bytes). */
int api_ik_options_read(json_t *object, ik_options *options, char *message, size_t size);

/* [x, y, z] of finite numbers into point; 0 or -1. */
int api_json_point(json_t *value, double point[3]);

#endif

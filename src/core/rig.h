/* rig.h - which joint of a clip is its body: the joint a character travels
 * with, as opposed to a reference root that only carries it.
 *
 * Motion-capture exports often put a still "reference" joint above the body
 * (Bandai Namco's joint_Root stays at the origin while Hips walks from
 * z = -407 to 345). Anything meant to "follow the character" (IK targets in
 * space "root", the viewer's follow camera) follows the body root instead.
 */
#ifndef BVHD_CORE_RIG_H
#define BVHD_CORE_RIG_H

#include "bvh.h"
#include "humanoid.h"

/* True when joint 0 is a still reference root: it has exactly one child,
 * that child carries translation channels of its own, and the root's
 * position (its OFFSET plus its position channels) is the same in every
 * frame (within 1e-6 × (1 + |position|) on each axis). A clip with no
 * frames has no still root. */
bool rig_still_reference_root(const bvh_clip *clip);

/* The body root of `clip`, a joint index:
 *   1. the humanoid map's hips when `map` (optional; NULL: no map) maps one;
 *   2. else the only child of a still reference root (above);
 *   3. else the root, 0.
 * The same rule as the viewer's follow joint (GET /clips/{id} "body"). */
int rig_body_root(const bvh_clip *clip, const humanoid_map *map);

#endif

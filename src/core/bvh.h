/* bvh.h - the clip model, the BVH parser and the BVH writer.
 *
 * A clip is a skeleton (joints in file order, so every parent index is
 * smaller than its child's) plus MOTION rows of channel values exactly as
 * the file holds them. The rows are the clip's only per-frame data: local
 * poses are derived from a row when they are needed (bvh_clip_frame_pose,
 * fk_frame, fk_frames, sample_pose), so a clip's memory is its channel data
 * and the writer's round trip is exact.
 *
 * Frames and units: a joint's offset and position channels are in the
 * clip's own length unit (often centimetres), in the parent's local frame.
 * Rotation channels are Euler angles in degrees, composed in the order the
 * CHANNELS line lists them. Quaternions are [x, y, z, w].
 *
 * The parser takes a buffer, never a path: no I/O happens here.
 */
#ifndef BVHD_CORE_BVH_H
#define BVHD_CORE_BVH_H

#include <stdbool.h>
#include <stddef.h>

#include "error.h"

typedef enum {
    BVH_XPOSITION = 0,
    BVH_YPOSITION = 1,
    BVH_ZPOSITION = 2,
    BVH_XROTATION = 3,
    BVH_YROTATION = 4,
    BVH_ZROTATION = 5
} bvh_channel;

enum { BVH_MAX_JOINT_CHANNELS = 6 };

typedef struct {
    char *name;            /* owned; End Sites are named "<parent>_end" */
    int parent;            /* index into the clip's joints, -1 for a root */
    double offset[3];      /* OFFSET, in the parent's frame, clip units */
    int channel_count;     /* 0..6 */
    int channel_base;      /* index of this joint's first value in a MOTION row */
    unsigned char channels[BVH_MAX_JOINT_CHANNELS]; /* bvh_channel, as listed */
    bool end_site;         /* true for an "End Site" block */
} bvh_joint;

typedef struct {
    int joint_count;
    bvh_joint *joints;          /* owned, joint_count entries */
    int channel_count;          /* values per MOTION row */
    int frame_count;            /* complete rows loaded */
    double frame_time_s;        /* seconds per frame, > 0 */
    double *motion;             /* owned, frame_count × channel_count values */
    int warning_count;
    char **warnings;            /* owned, "line N: message" texts */
} bvh_clip;

/* Limits; a zero field takes its default. */
typedef struct {
    int max_joints;             /* default 1024, End Sites included */
    int max_depth;              /* default 1024 levels of nesting */
    size_t max_motion_bytes;    /* default 1 GiB of MOTION values kept (8 bytes each) */
} bvh_parse_options;

enum {
    BVH_DEFAULT_MAX_JOINTS = 1024,
    BVH_DEFAULT_MAX_DEPTH = 1024,
    BVH_MAX_WARNINGS = 16
};

/* Parse BVH text of `length` bytes (need not be NUL-terminated). On success
 * returns 0 and stores a new clip in *clip_out (free with bvh_clip_free).
 * On failure returns a negative bvhd_code, leaves *clip_out NULL and fills
 * err with the 1-based line and a message. options may be NULL. */
int bvh_parse(const char *text, size_t length, const bvh_parse_options *options,
              bvh_clip **clip_out, bvhd_error *err);

/* Free a clip and everything it owns; NULL is allowed. */
void bvh_clip_free(bvh_clip *clip);

/* Make a clip of a given skeleton with frame_count zeroed MOTION rows.
 * `joints` is copied (names duplicated, channel_base recomputed). The caller
 * fills clip->motion (and may call bvh_clip_derive()). */
int bvh_clip_new(const bvh_joint *joints, int joint_count, int frame_count,
                 double frame_time_s, bvh_clip **clip_out, bvhd_error *err);

/* The step that follows filling or changing motion. The clip keeps no
 * per-frame data besides motion (local poses are computed from it on
 * demand), so there is nothing to recompute and this returns 0; it stays so
 * that code building clips states where motion is final. */
int bvh_clip_derive(bvh_clip *clip, bvhd_error *err);

/* The local pose of one MOTION frame: joint_count rotations [x, y, z, w]
 * and joint_count translations (L_i) into caller buffers, computed from the
 * frame's MOTION row (bvh_channels_to_pose). This is the one way code
 * outside the clip model reads per-frame local poses. No allocation.
 * Returns 0, or BVHD_E_RANGE for a frame outside 0..frame_count-1 (nothing
 * written). */
int bvh_clip_frame_pose(const bvh_clip *clip, int frame, double *local_rotations,
                        double *local_translations);

/* Append a warning ("line N: ..." style text) to the clip; at most
 * BVH_MAX_WARNINGS are kept. Returns 0 or BVHD_E_NOMEM. */
int bvh_clip_add_warning(bvh_clip *clip, const char *format, ...)
    __attribute__((format(printf, 2, 3)));

/* True when the joint has all three rotation channels (X, Y and Z, in any
 * order): it can turn any way, as an IK pivot must. */
bool bvh_joint_rotates_fully(const bvh_joint *joint);

/* Index of the first joint named `name`, or -1. */
int bvh_find_joint(const bvh_clip *clip, const char *name);

/* For a name bvh_find_joint did not find: index of the joint whose name is
 * closest to it (same ignoring case, then ignoring a "mixamorig:"-style
 * namespace and separators, then a small edit distance; see names.h), or
 * -1 when no name is close. For "did you mean 'LeftHand_end'?". */
int bvh_closest_joint(const bvh_clip *clip, const char *name);

/* Name of a channel as BVH writes it ("Xposition", ...). */
const char *bvh_channel_name(bvh_channel channel);

/* Skeleton height in clip units: the vertical (Y) extent of the rest pose,
 * or its largest extent on any axis when the rest pose is flat in Y. */
double bvh_clip_height(const bvh_clip *clip);

/* Write the clip as BVH text into a new buffer (*text_out, NUL-terminated,
 * caller frees with free()). Values are written with the fewest digits
 * (15 or 17 significant) that read back to the same double. */
int bvh_write(const bvh_clip *clip, char **text_out, size_t *length_out, bvhd_error *err);

/* Compute one MOTION row (clip->channel_count values) that reproduces the
 * given local pose: rotations become Euler angles in each joint's channel
 * order, translations fill position channels. Joints without position
 * channels keep their OFFSET, so their translation is not representable and
 * is ignored. A joint with one or two rotation channels can only hold the
 * rotations those axes make; of the decompositions of its rotation, the one
 * that puts the least angle on the unlisted axes is written. */
void bvh_pose_to_channels(const bvh_clip *clip, const double *local_rotations,
                          const double *local_translations, double *row);

/* bvh_pose_to_channels of a pose that differs from a base pose in a few
 * joints: row gets what bvh_pose_to_channels(clip, local_rotations,
 * local_translations, row) gives, bit for bit, but only the joints whose
 * local rotation or translation differ (bitwise) from the base's are
 * converted; the others' values are copied from base_row, which must be
 * bvh_pose_to_channels of (base_rotations, base_translations). For an IK
 * solve, which changes only its chain. */
void bvh_pose_to_channels_from(const bvh_clip *clip, const double *local_rotations,
                               const double *local_translations, const double *base_rotations,
                               const double *base_translations, const double *base_row,
                               double *row);

/* Local rotations and translations of one MOTION row (the inverse of
 * bvh_pose_to_channels); each output holds joint_count entries. */
void bvh_channels_to_pose(const bvh_clip *clip, const double *row,
                          double *local_rotations, double *local_translations);

#endif

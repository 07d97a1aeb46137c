/* fuzz_clips.h - the small clips the fuzz harnesses run their inputs on.
 *
 * Static text, so a harness and its cmocka replay (tests/api/
 * test_fuzz_replay.c) share them without linking anything. Each has
 * different joints, so a clip replaced by another changes the skeleton
 * under a running subscription and its IK. */
#ifndef BVHD_TESTS_FUZZ_CLIPS_H
#define BVHD_TESTS_FUZZ_CLIPS_H

/* An arm Pelvis → Chest → UpperArm → Forearm → Hand → Hand_end, and a leg
 * Thigh → Thigh_end; 4 frames of 0.25 s. */
static const char fuzz_reach_bvh[] =
    "HIERARCHY\nROOT Pelvis\n{\n  OFFSET 0 0 0\n"
    "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
    "  JOINT Chest\n  {\n    OFFSET 0 8 0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n"
    "    JOINT UpperArm\n    {\n      OFFSET 3 4 0\n      CHANNELS 3 Zrotation Xrotation Yrotation\n"
    "      JOINT Forearm\n      {\n        OFFSET 5 0 0\n        CHANNELS 3 Zrotation Xrotation Yrotation\n"
    "        JOINT Hand\n        {\n          OFFSET 5 0 0\n          CHANNELS 3 Zrotation Xrotation Yrotation\n"
    "          End Site\n          {\n            OFFSET 2 0 0\n          }\n        }\n      }\n    }\n  }\n"
    "  JOINT Thigh\n  {\n    OFFSET 1 -1 0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n"
    "    End Site\n    {\n      OFFSET 0 -10 0\n    }\n  }\n}\n"
    "MOTION\nFrames: 4\nFrame Time: 0.25\n"
    "0 11 0 0 0 0 0 0 0 0 0 0 20 0 0 0 0 0 0 0 0\n"
    "1 11 0.5 0 10 0 5 0 0 30 0 10 40 0 0 0 15 0 0 0 -10\n"
    "2 11.5 1 0 20 5 10 5 0 60 -10 20 60 0 0 10 30 0 0 0 -20\n"
    "3 11 1.5 0 30 10 5 0 5 90 0 0 30 10 0 0 0 0 5 5 -30\n";

/* Hips (6 channels) → Spine → Spine_end; 2 frames of 0.5 s. */
static const char fuzz_tiny_bvh[] =
    "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n"
    "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
    "  JOINT Spine\n  {\n    OFFSET 0 5 0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n"
    "    End Site\n    {\n      OFFSET 0 5 0\n    }\n  }\n}\n"
    "MOTION\nFrames: 2\nFrame Time: 0.5\n"
    "0 0 0 0 0 0 0 0 0\n1 0 0 10 0 0 20 0 0\n";

/* The same arm names as reach on a shorter chain without positions, one
 * frame: an IK goal on UpperArm..Hand_end resolves, Forearm is gone. */
static const char fuzz_short_arm_bvh[] =
    "HIERARCHY\nROOT Pelvis\n{\n  OFFSET 0 0 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n"
    "  JOINT UpperArm\n  {\n    OFFSET 3 4 0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n"
    "    JOINT Hand\n    {\n      OFFSET 5 0 0\n      CHANNELS 1 Zrotation\n"
    "      End Site\n      {\n        OFFSET 2 0 0\n      }\n    }\n  }\n}\n"
    "MOTION\nFrames: 1\nFrame Time: 0.0333333\n"
    "0 0 0 10 0 0 45\n";

/* A clip without frames: a subscription to it is refused, and a clip
 * replaced by it ends the stream. */
static const char fuzz_no_frames_bvh[] =
    "HIERARCHY\nROOT Pelvis\n{\n  OFFSET 0 0 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n"
    "  End Site\n  {\n    OFFSET 0 1 0\n  }\n}\n"
    "MOTION\nFrames: 0\nFrame Time: 0.1\n";

static const char *const fuzz_clip_texts[] = {fuzz_reach_bvh, fuzz_tiny_bvh, fuzz_short_arm_bvh,
                                              fuzz_no_frames_bvh};
enum { FUZZ_CLIP_COUNT = sizeof fuzz_clip_texts / sizeof fuzz_clip_texts[0] };

#endif

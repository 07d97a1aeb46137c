/* fuzz_bvh_parse.c - libFuzzer target: any bytes into bvh_parse.
 *
 * Whatever the input, the parser must either refuse it with a line number
 * and a message, or load a clip that FK, sampling, the writer and a second
 * parse all accept; the writer's text must read back to the same channel
 * values. Build and run with `make fuzz` (clang, -fsanitize=fuzzer,address,
 * undefined); tests/fuzz/corpus/bvh_parse/ and tests/data/malformed/ seed it;
 * tests/api/test_fuzz_replay.c replays the seeds and tests/data/fuzz/bvh_parse/. */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "core/bvh.h"
#include "core/fk.h"
#include "core/sample.h"

int fuzz_bvh_parse_one(const uint8_t *data, size_t size);
int fuzz_bvh_parse_one(const uint8_t *data, size_t size)
{
    bvh_parse_options options = {.max_joints = 256, .max_depth = 256,
                                 .max_motion_bytes = (size_t)64 << 20};
    bvh_clip *clip = NULL;
    bvhd_error err = {0};
    int rc = bvh_parse((const char *)data, size, &options, &clip, &err);
    if (rc) {
        if (clip != NULL || err.code == 0 || err.message[0] == '\0')
            abort(); /* a refusal must say what is wrong */
        return 0;
    }
    size_t joints = (size_t)clip->joint_count;
    double *buffer = malloc(joints * 14 * sizeof *buffer);
    if (buffer) {
        fk_rest(clip, buffer, buffer + joints * 3);
        for (int f = 0; f < clip->frame_count && f < 4; f++)
            fk_frame(clip, f, buffer, buffer + joints * 3);
        if (clip->frame_count > 0) {
            sample_pose(clip, 0.37, true, buffer, buffer + joints * 4, NULL);
            fk_pose(clip, buffer, buffer + joints * 4, buffer + joints * 7, buffer + joints * 10);
        }
        free(buffer);
    }
    char *text;
    size_t length;
    if (bvh_write(clip, &text, &length, &err) == 0) {
        bvh_clip *again = NULL;
        bvhd_error err2 = {0};
        if (bvh_parse(text, length, &options, &again, &err2))
            abort(); /* the writer's output must parse */
        if (again->joint_count != clip->joint_count || again->frame_count != clip->frame_count ||
            again->channel_count != clip->channel_count)
            abort();
        for (int j = 0; j < clip->joint_count; j++) {
            const bvh_joint *a = &clip->joints[j], *b = &again->joints[j];
            for (int c = 0; c < a->channel_count; c++)
                for (int f = 0; f < clip->frame_count; f++) {
                    double va = clip->motion[(size_t)f * clip->channel_count + a->channel_base + c];
                    double vb = again->motion[(size_t)f * again->channel_count + b->channel_base + c];
                    if (va != vb)
                        abort(); /* the writer prints round-trip-exact numbers */
                }
        }
        bvh_clip_free(again);
        free(text);
    }
    bvh_clip_free(clip);
    return 0;
}

#ifndef BVHD_FUZZ_REPLAY
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    return fuzz_bvh_parse_one(data, size);
}
#endif

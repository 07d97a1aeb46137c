/* fuzz_keyframes.c - libFuzzer target: the keyframe spec decoder of
 * `bvhd keyframes` (src/cli/cmd_keyframes.c) and the keyframe job it runs
 * (src/core/keyframe.c).
 *
 * An input is a spec (JSON text). The decoder is static in the command, so
 * this file includes cmd_keyframes.c and calls build_and_write() on the
 * parsed spec, as cmd_keyframes does, writing OUT.bvh to a temporary file
 * that must then parse. The command must exit 0 (a BVH that parses) or 2
 * (a refusal on stderr); 1 is only for out of memory. Specs of more than
 * FUZZ_KEYFRAMES_MAX_FRAMES frames are skipped: filling a million frames
 * is slow, not new. stdout and stderr go to /dev/null during the call.
 * Seeds: tests/fuzz/corpus/keyframes/ (clips/walk.keys.json, the examples
 * of docs/KEYFRAMES.md); tests/api/test_fuzz_replay.c replays them and
 * tests/data/fuzz/keyframes/. */
#include <fcntl.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <unistd.h>

#include "cli/cmd_keyframes.c"
#include "server/files.h"

enum { FUZZ_KEYFRAMES_MAX_FRAMES = 2000 };

static char fuzz_keyframes_dir[64];
static char fuzz_keyframes_out[96];

static void fuzz_keyframes_remove(void)
{
    unlink(fuzz_keyframes_out);
    rmdir(fuzz_keyframes_dir);
}

static bool fuzz_keyframes_small(const json_t *root)
{
    const json_t *frames = json_object_get(root, "frames");
    if (frames && json_is_integer(frames) && json_integer_value(frames) > FUZZ_KEYFRAMES_MAX_FRAMES)
        return false;
    const json_t *fps = json_object_get(root, "fps"), *duration = json_object_get(root, "duration");
    if (json_is_number(fps) && json_is_number(duration) &&
        json_number_value(fps) * json_number_value(duration) > FUZZ_KEYFRAMES_MAX_FRAMES)
        return false;
    return true;
}

int fuzz_keyframes_one(const uint8_t *data, size_t size);
int fuzz_keyframes_one(const uint8_t *data, size_t size)
{
    if (fuzz_keyframes_dir[0] == '\0') {
        snprintf(fuzz_keyframes_dir, sizeof fuzz_keyframes_dir, "/tmp/bvhd-fuzz-keys-XXXXXX");
        if (mkdtemp(fuzz_keyframes_dir) == NULL)
            abort();
        snprintf(fuzz_keyframes_out, sizeof fuzz_keyframes_out, "%s/out.bvh", fuzz_keyframes_dir);
        atexit(fuzz_keyframes_remove);
    }
    json_error_t json_err;
    json_t *root = json_loadb((const char *)data, size, JSON_REJECT_DUPLICATES, &json_err);
    if (root == NULL)
        return 0; /* jansson's, not ours */
    if (!fuzz_keyframes_small(root)) {
        json_decref(root);
        return 0;
    }
    unlink(fuzz_keyframes_out);
    fflush(stdout);
    fflush(stderr);
    int saved_out = dup(1), saved_err = dup(2), null = open("/dev/null", O_WRONLY);
    dup2(null, 1);
    dup2(null, 2);
    spec_reader reader = {"spec.json", false, false};
    int rc = build_and_write(&reader, root, fuzz_keyframes_out);
    fflush(stdout);
    fflush(stderr);
    dup2(saved_out, 1);
    dup2(saved_err, 2);
    close(saved_out);
    close(saved_err);
    close(null);
    json_decref(root);
    if (rc == CLI_EXIT_OK) {
        char *text;
        size_t length;
        if (files_read_all(fuzz_keyframes_out, &text, &length))
            abort(); /* success wrote the clip */
        bvh_clip *clip = NULL;
        bvhd_error err = {0};
        if (bvh_parse(text, length, NULL, &clip, &err))
            abort(); /* and it reads back */
        bvh_clip_free(clip);
        free(text);
    } else if (rc != CLI_EXIT_USAGE && !(rc == CLI_EXIT_FAILURE && reader.out_of_memory)) {
        abort();
    }
    return 0;
}

#ifndef BVHD_FUZZ_REPLAY
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    return fuzz_keyframes_one(data, size);
}
#endif

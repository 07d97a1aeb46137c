/* support.c - shared pieces of the API and server tests. */
#include "support.h"

#include "../fuzz/fuzz_clips.h"

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>

#include <stdlib.h>
#include <string.h>

void *__real_realloc(void *pointer, size_t size);
void *__wrap_realloc(void *pointer, size_t size);

static size_t failing_size;

void support_fail_realloc_of(size_t size)
{
    failing_size = size;
}

void *__wrap_realloc(void *pointer, size_t size)
{
    if (failing_size != 0 && size == failing_size) {
        failing_size = 0;
        return NULL;
    }
    return __real_realloc(pointer, size);
}

bvh_clip *support_clip(const char *text)
{
    bvh_clip *clip = NULL;
    bvhd_error err = {0};
    if (bvh_parse(text, strlen(text), NULL, &clip, &err))
        fail_msg("the test clip does not parse: line %d: %s", err.line, err.message);
    return clip;
}

store_entry *support_publish(store *clips, const char *id, const char *text)
{
    store_entry *e = store_entry_new(id, support_clip(text), 7);
    assert_non_null(e);
    store_entry_retain(e);
    assert_int_equal(store_publish(clips, e), 0);
    return e;
}

const char support_tiny_bvh[] =
    "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 10 0\n"
    "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
    "  JOINT Spine\n  {\n    OFFSET 0 5 0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n"
    "    End Site\n    {\n      OFFSET 0 3 0\n    }\n  }\n}\n"
    "MOTION\nFrames: 2\nFrame Time: 0.5\n"
    "0 10 0 0 0 0 0 0 0\n1 10 0 90 0 0 0 0 0\n";

const char support_four_bvh[] =
    "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 10 0\n"
    "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
    "  JOINT Spine\n  {\n    OFFSET 0 5 0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n"
    "    JOINT Neck\n    {\n      OFFSET 0 4 0\n      CHANNELS 3 Zrotation Xrotation Yrotation\n"
    "      End Site\n      {\n        OFFSET 0 2 0\n      }\n    }\n  }\n}\n"
    "MOTION\nFrames: 2\nFrame Time: 0.5\n"
    "0 10 0 0 0 0 0 0 0 0 0 0\n1 10 0 30 0 0 0 0 0 0 0 0\n";

/* the fuzz harnesses' arm clip (tests/fuzz/fuzz_clips.h), one text for both */
const char *const support_reach_bvh = fuzz_reach_bvh;

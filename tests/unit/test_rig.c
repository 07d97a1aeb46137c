/* test_rig.c - the body root of a clip (src/core/rig.{h,c}): the humanoid
 * map's hips, else the child of a still reference root, else the root; on
 * synthetic rigs and on the shared Bandai Namco clip. */
#include "support.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/humanoid.h"
#include "core/rig.h"

/* A reference root above a "Body" that walks along z; `root_z1` is the
 * root's z in the second frame (0: still), `child_channels` the child's
 * channel list. No humanoid names. */
static bvh_clip *reference_rig(double root_z1, const char *child_channels, bool second_child)
{
    static char text[2048];
    snprintf(text, sizeof text,
             "HIERARCHY\n"
             "ROOT Reference\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
             " JOINT Body\n {\n  OFFSET 0 90 0\n  CHANNELS %s\n"
             "  JOINT Top\n  {\n   OFFSET 0 40 0\n   CHANNELS 3 Zrotation Xrotation Yrotation\n"
             "   End Site\n   {\n    OFFSET 0 10 0\n   }\n  }\n }\n"
             "%s"
             "}\nMOTION\nFrames: 3\nFrame Time: 0.0333333\n"
             "0 0 0 0 0 0 0 90 0 0 0 0 0 0 0%s\n"
             "0 0 %.17g 0 0 0 0 90 50 0 0 0 0 0 0%s\n"
             "0 0 0 0 30 0 0 90 100 0 0 0 0 0 0%s\n",
             child_channels,
             second_child ? " JOINT Other\n {\n  OFFSET 5 0 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n"
                            "  End Site\n  {\n   OFFSET 5 0 0\n  }\n }\n"
                          : "",
             second_child ? " 0 0 0" : "", root_z1, second_child ? " 0 0 0" : "",
             second_child ? " 0 0 0" : "");
    return support_parse_text(text);
}

static const char *const SIX = "6 Xposition Yposition Zposition Zrotation Xrotation Yrotation";

static void test_still_reference_root_carries_the_body(void **state)
{
    (void)state;
    bvh_clip *clip = reference_rig(0.0, SIX, false);
    assert_true(rig_still_reference_root(clip)); /* a turning root is still: only its position counts */
    assert_int_equal(rig_body_root(clip, NULL), 1);
    bvh_clip_free(clip);
}

static void test_a_moving_root_is_the_body(void **state)
{
    (void)state;
    bvh_clip *clip = reference_rig(1e-3, SIX, false);
    assert_false(rig_still_reference_root(clip));
    assert_int_equal(rig_body_root(clip, NULL), 0);
    bvh_clip_free(clip);
}

static void test_a_child_without_translation_is_not_carried(void **state)
{
    (void)state;
    /* 6 channel values per frame are kept for the child: a rotation-only
     * child reads them as ZXY rotations plus three values of Top */
    bvh_clip *clip = support_parse_text(
        "HIERARCHY\nROOT Reference\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n"
        " JOINT Body\n {\n  OFFSET 0 90 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n"
        "  End Site\n  {\n   OFFSET 0 10 0\n  }\n }\n}\n"
        "MOTION\nFrames: 2\nFrame Time: 0.0333333\n0 0 0 0 0 0\n0 0 0 10 0 0\n");
    assert_false(rig_still_reference_root(clip));
    assert_int_equal(rig_body_root(clip, NULL), 0);
    bvh_clip_free(clip);
}

static void test_a_root_with_two_children_is_the_body(void **state)
{
    (void)state;
    bvh_clip *clip = reference_rig(0.0, SIX, true);
    assert_false(rig_still_reference_root(clip));
    assert_int_equal(rig_body_root(clip, NULL), 0);
    bvh_clip_free(clip);
}

static void test_the_humanoid_hips_win(void **state)
{
    (void)state;
    bvh_clip *clip = reference_rig(0.0, SIX, false);
    humanoid_map map;
    memset(&map, 0, sizeof map);
    for (int b = 0; b < HUMANOID_BONE_COUNT; b++)
        map.joint[b] = -1;
    map.joint[HUMANOID_HIPS] = 2; /* a map that says so wins over the rule */
    assert_int_equal(rig_body_root(clip, &map), 2);
    map.joint[HUMANOID_HIPS] = -1; /* a map without hips falls back to it */
    assert_int_equal(rig_body_root(clip, &map), 1);
    bvh_clip_free(clip);
}

static void test_bandai_namco_walks_with_its_hips(void **state)
{
    (void)state;
    bvh_clip *clip = support_load_shared("bandainamco1_walk_normal_001.bvh");
    if (clip == NULL) {
        skip();
        return;
    }
    int hips = bvh_find_joint(clip, "Hips");
    assert_true(hips > 0);
    assert_string_equal(clip->joints[0].name, "joint_Root");
    assert_true(rig_still_reference_root(clip));
    assert_int_equal(rig_body_root(clip, NULL), hips);
    humanoid_map map;
    assert_int_equal(humanoid_map_build(clip, NULL, 0, &map, NULL), 0);
    assert_int_equal(rig_body_root(clip, &map), hips);
    bvh_clip_free(clip);
}

static void test_the_walk_clip_is_its_own_body(void **state)
{
    (void)state;
    char *path = support_path_join(support_data_dir(), "../../clips/walk.bvh");
    bvh_clip *clip = support_load_clip(path);
    free(path);
    assert_false(rig_still_reference_root(clip));
    assert_int_equal(rig_body_root(clip, NULL), 0);
    bvh_clip_free(clip);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_still_reference_root_carries_the_body),
        cmocka_unit_test(test_a_moving_root_is_the_body),
        cmocka_unit_test(test_a_child_without_translation_is_not_carried),
        cmocka_unit_test(test_a_root_with_two_children_is_the_body),
        cmocka_unit_test(test_the_humanoid_hips_win),
        cmocka_unit_test(test_bandai_namco_walks_with_its_hips),
        cmocka_unit_test(test_the_walk_clip_is_its_own_body),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}

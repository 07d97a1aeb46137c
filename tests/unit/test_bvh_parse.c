/* test_bvh_parse.c - the BVH parser (src/core/bvh_parse.c, bvh_clip.c).
 *
 *   - every shared file loads with the counts MANIFEST.md gives for it,
 *     and its MOTION values equal an independent strtod reading;
 *   - small hand-written texts pin each quirk the parser must accept;
 *   - tests/data/malformed/ holds one defect per file, and expected.tsv the
 *     line, message substring and error code bvh_parse must answer with;
 *   - generated hostile inputs (deep nesting, absurd counts, random
 *     mutations) must be refused quickly, without crashing or leaking.
 */
#include "support.h"

#include <malloc.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/bvh.h"
#include "core/fk.h"

/* ---- helpers ----------------------------------------------------------------------- */

/* Parse `length` bytes from an exact-size heap copy, so that any read past
 * the end is caught by AddressSanitizer. */
static int parse_exact(const char *text, size_t length, const bvh_parse_options *options,
                       bvh_clip **clip, bvhd_error *err)
{
    char *copy = malloc(length ? length : 1);
    assert_non_null(copy);
    memcpy(copy, text, length);
    int rc = bvh_parse(copy, length, options, clip, err);
    free(copy);
    return rc;
}

static bvh_clip *parse_ok(const char *text)
{
    bvh_clip *clip = NULL;
    bvhd_error err = {0};
    int rc = parse_exact(text, strlen(text), NULL, &clip, &err);
    if (rc != 0)
        fail_msg("expected to load, got rc %d line %d: %s", rc, err.line, err.message);
    assert_non_null(clip);
    assert_int_equal(err.code, 0);
    return clip;
}

/* Parse expecting failure; returns the error (line, message, code). */
static bvhd_error parse_fails(const char *text, size_t length, const bvh_parse_options *options)
{
    bvh_clip *clip = (bvh_clip *)&clip; /* a non-NULL sentinel: must be reset */
    bvhd_error err = {0};
    int rc = parse_exact(text, length, options, &clip, &err);
    if (rc == 0) {
        bvh_clip_free(clip);
        fail_msg("expected bvh_parse to refuse the text, it loaded");
    }
    assert_null(clip);
    assert_true(rc < 0);
    assert_int_equal(err.code, rc);
    return err;
}

static int has_warning(const bvh_clip *clip, const char *substring)
{
    for (int i = 0; i < clip->warning_count; i++)
        if (strstr(clip->warnings[i], substring))
            return 1;
    return 0;
}

/* Two clips hold the same skeleton and the same MOTION values, bit for bit. */
static void assert_same_clip(const bvh_clip *a, const bvh_clip *b)
{
    assert_int_equal(a->joint_count, b->joint_count);
    assert_int_equal(a->channel_count, b->channel_count);
    assert_int_equal(a->frame_count, b->frame_count);
    assert_memory_equal(&a->frame_time_s, &b->frame_time_s, sizeof(double));
    for (int j = 0; j < a->joint_count; j++) {
        const bvh_joint *x = &a->joints[j], *y = &b->joints[j];
        assert_string_equal(x->name, y->name);
        assert_int_equal(x->parent, y->parent);
        assert_int_equal(x->end_site, y->end_site);
        assert_int_equal(x->channel_count, y->channel_count);
        assert_int_equal(x->channel_base, y->channel_base);
        assert_memory_equal(x->channels, y->channels, (size_t)x->channel_count);
        assert_memory_equal(x->offset, y->offset, sizeof x->offset);
    }
    size_t values = (size_t)a->frame_count * (size_t)a->channel_count;
    if (values)
        assert_memory_equal(a->motion, b->motion, values * sizeof(double));
}

/* Structural invariants every loaded clip must satisfy. */
static void assert_clip_sane(const bvh_clip *clip)
{
    assert_true(clip->joint_count >= 1);
    assert_true(clip->frame_count >= 0);
    assert_true(isfinite(clip->frame_time_s) && clip->frame_time_s > 0.0);
    int channels = 0;
    for (int j = 0; j < clip->joint_count; j++) {
        const bvh_joint *joint = &clip->joints[j];
        assert_non_null(joint->name);
        assert_true(joint->parent >= -1 && joint->parent < j);
        assert_true(joint->channel_count >= 0 && joint->channel_count <= 6);
        assert_int_equal(joint->channel_base, channels);
        channels += joint->channel_count;
        int seen = 0;
        for (int c = 0; c < joint->channel_count; c++) {
            assert_true(joint->channels[c] <= BVH_ZROTATION);
            assert_false(seen & (1 << joint->channels[c]));
            seen |= 1 << joint->channels[c];
        }
        if (joint->end_site) {
            assert_true(joint->parent >= 0);
            assert_int_equal(joint->channel_count, 0);
        }
        if (joint->parent >= 0)
            assert_false(clip->joints[joint->parent].end_site);
        for (int a = 0; a < 3; a++)
            assert_true(isfinite(joint->offset[a]));
    }
    assert_int_equal(channels, clip->channel_count);
    size_t values = (size_t)clip->frame_count * (size_t)clip->channel_count;
    for (size_t i = 0; i < values; i++)
        assert_true(isfinite(clip->motion[i]));
    assert_true(clip->warning_count >= 0 && clip->warning_count <= BVH_MAX_WARNINGS);
}

/* ---- the shared corpus: counts from MANIFEST.md ------------------------------------- */

typedef struct {
    const char *file;
    const char *root;        /* name of the first node */
    int joints;              /* ROOT + JOINT lines */
    int end_sites;
    int channels;            /* values per MOTION row */
    int frames;              /* complete rows loaded */
    int declared;            /* the Frames: header */
    const char *frame_time;  /* the literal text after "Frame Time:" */
} corpus_entry;

static const corpus_entry CORPUS[] = {
    {"comp3360_2024_motion_walking.bvh", "RootJoint", 20, 5, 63, 182, 182, "0.016667"},
    {"comp3360_2024_motion_running.bvh", "RootJoint", 20, 5, 63, 45, 45, "0.016667"},
    {"comp3360_2024_push.bvh", "RootJoint", 20, 5, 63, 200, 200, "0.016667"},
    {"comp3360_2022_walkrandom.bvh", "Hips", 23, 5, 72, 3846, 3846, "0.016667"},
    {"comp3360_2022_runrandom.bvh", "Hips", 23, 5, 72, 3245, 3245, "0.016667"},
    {"comp3360_2022_motion_toy.bvh", "Hips", 31, 7, 96, 32, 1146, "0.008333"},
    {"cmu_cgspeed_12_01_walk.bvh", "Hips", 31, 7, 96, 524, 524, ".0083333"},
    {"cmu_cgspeed_01_01.bvh", "Hips", 31, 7, 96, 2752, 2752, ".0083333"},
    {"games105_walk_and_turn_left.bvh", "RootJoint", 20, 5, 63, 420, 420, "0.010000"},
    {"games105_labs_motion_mixamo.bvh", "mixamorig:Hips", 65, 13, 198, 250, 250, "0.016667"},
    {"lafan1resolved_geno_bind.bvh", "Hips", 75, 21, 450, 2, 2, "0.016667"},
    {"bandainamco1_walk_normal_001.bvh", "joint_Root", 22, 5, 132, 195, 195, "0.0333333"},
    {"bandainamco2_walk-turn-left_active_001.bvh", "joint_Root", 22, 5, 132, 130, 130, "0.0333333"},
    {"bvhpython20tab_test_freebvh.bvh", "mixamorig:Hips", 55, 15, 168, 69, 69, "0.0333333"},
    {"bvhpython20tab_test_mocapbank.bvh", "Hips", 19, 5, 60, 455, 455, "0.033333"},
    {"alinen_bvhpython_t-pose.bvh", "Beta:Hips", 66, 0, 162, 1, 1, "0.033333"},
    {"alinen_bvhpython_samba_dancing.bvh", "Beta:Hips", 53, 13, 162, 717, 717, "0.0333333"},
    {"fairmotion_sinusoidal.bvh", "base", 4, 0, 15, 120, 120, "0.016666666666666666"},
    {"pybvh_rotation_first_root.bvh", "Hips", 4, 2, 15, 4, 4, "0.04"},
    {"pybvh_full_precision_frame_time.bvh", "Hips", 2, 1, 9, 3, 3, "0.0417083750417"},
    {"pybvh_bvh_example.bvh", "Hips", 24, 5, 75, 75, 75, "0.033333"},
    {"assimp_boxing_toes.bvh", "Hips", 21, 5, 66, 3070, 3069, "0.010000"},
    {"pymo_av_8walk_meredith_hvha_rep1.bvh", "Hips", 23, 7, 72, 1064, 1064, "0.008333"},
};
enum { CORPUS_COUNT = sizeof CORPUS / sizeof CORPUS[0] };

/* Read the MOTION values of `text` independently: skip to the line after
 * "Frame Time:", then strtod every whitespace-separated token. Returns the
 * count read into `values` (at most `capacity`), or -1 on a bad token. */
static long read_motion_with_strtod(const char *text, double *values, long capacity)
{
    const char *p = strstr(text, "Frame Time:");
    if (p == NULL)
        return -1;
    p += strlen("Frame Time:");
    strtod(p, (char **)&p); /* the frame time itself */
    long count = 0;
    for (;;) {
        while (*p == ' ' || *p == '\t' || *p == '\r' || *p == '\n')
            p++;
        if (*p == '\0')
            return count;
        char *end;
        double v = strtod(p, &end);
        if (end == p)
            return -1;
        if (count < capacity)
            values[count] = v;
        count++;
        p = end;
    }
}

static void check_corpus_file(const char *dir, const corpus_entry *entry)
{
    char *path = support_path_join(dir, entry->file);
    size_t length;
    char *text = support_read_file(path, &length);
    if (text == NULL)
        fail_msg("%s is listed in MANIFEST.md but cannot be read", path);
    free(path);
    bvh_clip *clip = NULL;
    bvhd_error err = {0};
    int rc = bvh_parse(text, length, NULL, &clip, &err);
    if (rc != 0) {
        free(text);
        fail_msg("%s does not load: line %d: %s", entry->file, err.line, err.message);
    }
    assert_clip_sane(clip);

    int end_sites = 0, joints = 0;
    for (int j = 0; j < clip->joint_count; j++) {
        if (clip->joints[j].end_site) {
            end_sites++;
            /* "<parent>_end" (no file of the corpus has a clash) */
            char expected[512];
            snprintf(expected, sizeof expected, "%s_end",
                     clip->joints[clip->joints[j].parent].name);
            assert_string_equal(clip->joints[j].name, expected);
        } else {
            joints++;
        }
        /* files may repeat a joint name (t-pose has 13 "JOINT Site"), but
         * the names the parser makes up for End Sites must be unique */
        for (int k = 0; k < clip->joint_count; k++)
            if (k != j && (clip->joints[j].end_site || clip->joints[k].end_site) &&
                strcmp(clip->joints[j].name, clip->joints[k].name) == 0)
                fail_msg("%s: joints %d and %d are both named %s", entry->file, k, j,
                         clip->joints[j].name);
    }
    if (joints != entry->joints || end_sites != entry->end_sites ||
        clip->channel_count != entry->channels || clip->frame_count != entry->frames)
        fail_msg("%s: %d joints, %d End Sites, %d channels, %d frames; MANIFEST says %d, %d, "
                 "%d, %d", entry->file, joints, end_sites, clip->channel_count,
                 clip->frame_count, entry->joints, entry->end_sites, entry->channels,
                 entry->frames);
    assert_string_equal(clip->joints[0].name, entry->root);
    assert_int_equal(clip->joints[0].parent, -1);
    double frame_time = strtod(entry->frame_time, NULL);
    if (memcmp(&frame_time, &clip->frame_time_s, sizeof frame_time) != 0)
        fail_msg("%s: frame time %.17g, \"%s\" is %.17g", entry->file, clip->frame_time_s,
                 entry->frame_time, frame_time);

    if (entry->frames != entry->declared) {
        char declared[32];
        snprintf(declared, sizeof declared, "%d", entry->declared);
        if (!has_warning(clip, declared) || !has_warning(clip, "Frames"))
            fail_msg("%s: declares %d frames, holds %d; expected a warning naming both",
                     entry->file, entry->declared, entry->frames);
    } else if (clip->warning_count != 0) {
        fail_msg("%s: unexpected warning: %s", entry->file, clip->warnings[0]);
    }

    /* every MOTION value equals strtod's reading of its text */
    long expected_count = (long)clip->frame_count * clip->channel_count;
    double *values = malloc((size_t)(expected_count + 1) * sizeof(double));
    assert_non_null(values);
    long got = read_motion_with_strtod(text, values, expected_count + 1);
    free(text);
    assert_true(got >= expected_count);
    long mismatches = 0, first = -1;
    for (long i = 0; i < expected_count; i++)
        if (memcmp(&values[i], &clip->motion[i], sizeof(double)) != 0) {
            if (first < 0)
                first = i;
            mismatches++;
        }
    if (mismatches)
        print_message("  %s: %ld MOTION values differ from strtod, first #%ld: %.17g vs %.17g\n",
                      entry->file, mismatches, first, clip->motion[first], values[first]);
    free(values);
    bvh_clip_free(clip);
    assert_int_equal(mismatches, 0);
}

static void test_shared_corpus_counts(void **state)
{
    (void)state;
    const char *dir = support_shared_dir();
    if (dir == NULL)
        skip();
    for (int i = 0; i < CORPUS_COUNT; i++)
        check_corpus_file(dir, &CORPUS[i]);
    /* any file added to the corpus later must at least load */
    char **names;
    int count = support_list_bvh(dir, &names);
    for (int i = 0; i < count; i++) {
        int listed = 0;
        for (int k = 0; k < CORPUS_COUNT; k++)
            listed |= strcmp(names[i], CORPUS[k].file) == 0;
        if (listed)
            continue;
        print_message("  %s is not in the test's table; checking only that it loads\n", names[i]);
        char *path = support_path_join(dir, names[i]);
        bvh_clip *clip = support_load_clip(path);
        free(path);
        assert_clip_sane(clip);
        bvh_clip_free(clip);
    }
    support_free_names(names, count);
}

static void test_shared_corpus_quirks(void **state)
{
    (void)state;
    const char *dir = support_shared_dir();
    if (dir == NULL)
        skip();
    /* JOINT as the top node, 13 leaves written as CHANNELS 0 joints */
    char *path = support_path_join(dir, "alinen_bvhpython_t-pose.bvh");
    bvh_clip *clip = support_load_clip(path);
    free(path);
    int zero_channel_leaves = 0;
    for (int j = 0; j < clip->joint_count; j++) {
        int has_child = 0;
        for (int k = j + 1; k < clip->joint_count; k++)
            has_child |= clip->joints[k].parent == j;
        if (!has_child && clip->joints[j].channel_count == 0 && !clip->joints[j].end_site)
            zero_channel_leaves++;
    }
    assert_int_equal(zero_channel_leaves, 13);
    bvh_clip_free(clip);

    /* the root lists its rotations before its positions */
    path = support_path_join(dir, "pybvh_rotation_first_root.bvh");
    clip = support_load_clip(path);
    free(path);
    const unsigned char expected[6] = {BVH_ZROTATION, BVH_XROTATION, BVH_YROTATION,
                                       BVH_XPOSITION, BVH_YPOSITION, BVH_ZPOSITION};
    assert_int_equal(clip->joints[0].channel_count, 6);
    assert_memory_equal(clip->joints[0].channels, expected, 6);
    /* the root's translation comes from values 3..5 of each row */
    support_locals locals = support_clip_locals(clip);
    for (int f = 0; f < clip->frame_count; f++) {
        const double *row = clip->motion + (size_t)f * (size_t)clip->channel_count;
        const double *t = locals.translations + 3 * (size_t)f * (size_t)clip->joint_count;
        for (int a = 0; a < 3; a++)
            assert_memory_equal(&t[a], &row[3 + a], sizeof(double));
    }
    support_locals_free(&locals);
    bvh_clip_free(clip);

    /* six channels on every joint, scientific notation in OFFSETs */
    path = support_path_join(dir, "bandainamco1_walk_normal_001.bvh");
    clip = support_load_clip(path);
    free(path);
    for (int j = 0; j < clip->joint_count; j++)
        assert_int_equal(clip->joints[j].channel_count, clip->joints[j].end_site ? 0 : 6);
    bvh_clip_free(clip);
}

/* ---- hand-written texts ------------------------------------------------------------ */

static void test_end_site_naming(void **state)
{
    (void)state;
    /* Head's End Site would be "Head_end", but a joint already has that
     * name: the End Site gets another, unique name. Two joints named Hand
     * both have End Sites: their names must differ too. */
    bvh_clip *clip = parse_ok(
        "HIERARCHY\n"
        "ROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 3 Zrotation Xrotation Yrotation\n"
        " JOINT Head\n {\n  OFFSET 0 1 0\n  CHANNELS 0\n  End Site\n  {\n   OFFSET 0 1 0\n  }\n }\n"
        " JOINT Head_end\n {\n  OFFSET 1 0 0\n  CHANNELS 0\n  End Site\n  {\n   OFFSET 0 0 1\n  }\n }\n"
        " JOINT Hand\n {\n  OFFSET 2 0 0\n  CHANNELS 0\n  End Site\n  {\n   OFFSET 0 0 1\n  }\n }\n"
        " JOINT Hand\n {\n  OFFSET 3 0 0\n  CHANNELS 0\n  End Site\n  {\n   OFFSET 0 0 1\n  }\n }\n"
        "}\nMOTION\nFrames: 1\nFrame Time: 0.1\n0 0 0\n");
    assert_int_equal(clip->joint_count, 9);
    /* the joint literally named Head_end keeps its name and is found by it */
    int literal = bvh_find_joint(clip, "Head_end");
    assert_int_equal(literal, 3);
    assert_false(clip->joints[literal].end_site);
    /* Head's End Site (index 2) is an End Site named after Head, uniquely */
    const bvh_joint *head_end = &clip->joints[2];
    assert_true(head_end->end_site);
    assert_int_equal(head_end->parent, 1);
    assert_string_not_equal(head_end->name, "Head_end");
    assert_true(strncmp(head_end->name, "Head_end", 8) == 0);
    /* the literal Head_end's own End Site */
    assert_string_equal(clip->joints[4].name, "Head_end_end");
    assert_true(clip->joints[4].end_site);
    /* every End Site name differs from every other name (the two joints
     * the file itself calls Hand keep their shared name) */
    for (int j = 0; j < clip->joint_count; j++)
        for (int k = 0; k < clip->joint_count; k++)
            if (k != j && clip->joints[j].end_site)
                assert_string_not_equal(clip->joints[j].name, clip->joints[k].name);
    assert_string_equal(clip->joints[5].name, "Hand");
    assert_string_equal(clip->joints[7].name, "Hand");
    assert_true(strncmp(clip->joints[6].name, "Hand_end", 8) == 0);
    assert_true(strncmp(clip->joints[8].name, "Hand_end", 8) == 0);
    /* End Sites: channel-less leaves, flagged */
    for (int j = 0; j < clip->joint_count; j++) {
        int expect_end = j == 2 || j == 4 || j == 6 || j == 8;
        assert_int_equal(clip->joints[j].end_site, expect_end);
        if (expect_end)
            assert_int_equal(clip->joints[j].channel_count, 0);
    }
    assert_int_equal(bvh_find_joint(clip, "Nope"), -1);
    bvh_clip_free(clip);
}

static void test_leaves_top_joint_and_several_roots(void **state)
{
    (void)state;
    /* JOINT as the top node, a leaf with CHANNELS 0 and no End Site, then
     * two more ROOTs; each root's values follow in declaration order */
    bvh_clip *clip = parse_ok(
        "HIERARCHY\n"
        "JOINT Top\n{\n OFFSET 1 2 3\n CHANNELS 2 Yrotation Xrotation\n"
        " JOINT Leaf\n {\n  OFFSET 0 1 0\n  CHANNELS 0\n }\n}\n"
        "ROOT Second\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n"
        " End Site\n {\n  OFFSET 0 0 1\n }\n}\n"
        "ROOT Third\n{\n OFFSET 5 5 5\n CHANNELS 1 Zrotation\n}\n"
        "MOTION\nFrames: 2\nFrame Time: 0.5\n"
        "1 2 3 4 5 6\n"
        "7 8 9 10 11 12\n");
    assert_int_equal(clip->joint_count, 5);
    assert_string_equal(clip->joints[0].name, "Top");
    assert_int_equal(clip->joints[0].parent, -1);
    assert_false(clip->joints[0].end_site);
    assert_string_equal(clip->joints[1].name, "Leaf");
    assert_int_equal(clip->joints[1].parent, 0);
    assert_int_equal(clip->joints[1].channel_count, 0);
    assert_false(clip->joints[1].end_site);
    assert_int_equal(clip->joints[2].parent, -1);
    assert_int_equal(clip->joints[2].channel_base, 2);
    assert_string_equal(clip->joints[3].name, "Second_end");
    assert_int_equal(clip->joints[3].parent, 2);
    assert_int_equal(clip->joints[4].parent, -1);
    assert_int_equal(clip->joints[4].channel_base, 5);
    assert_int_equal(clip->channel_count, 6);
    assert_int_equal(clip->frame_count, 2);
    assert_true(clip->motion[6 + 5] == 12.0);
    /* Second's translation in frame 1 is its position channels, values
     * 2..4 of the row (Top's two rotations come first): (9, 10, 11) */
    support_locals locals = support_clip_locals(clip);
    const double *t = locals.translations + 3 * (1 * 5 + 2);
    assert_vec3_near(t, 9, 10, 11, 0.0);
    support_locals_free(&locals);
    bvh_clip_free(clip);
}

static void test_names_with_punctuation(void **state)
{
    (void)state;
    bvh_clip *clip = parse_ok(
        "HIERARCHY\n"
        "ROOT mixamorig:Hips\n{\n OFFSET 0 0 0\n CHANNELS 0\n"
        " JOINT Left-Arm.001 (copy)#2\n {\n  OFFSET 0 0 0\n  CHANNELS 0\n }\n"
        " JOINT a|b/c\\d;e,f[g]=h\n {\n  OFFSET 0 0 0\n  CHANNELS 0\n }\n"
        " JOINT Left Hand \t \n {\n  OFFSET 0 0 0\n  CHANNELS 0\n }\n"
        " JOINT \t Beta:Spine_01\t\n {\n  OFFSET 0 0 0\n  CHANNELS 0\n"
        "  End Site\n  {\n   OFFSET 0 1 0\n  }\n }\n"
        "}\nMOTION\nFrames: 0\nFrame Time: 0.1\n");
    assert_string_equal(clip->joints[0].name, "mixamorig:Hips");
    assert_string_equal(clip->joints[1].name, "Left-Arm.001 (copy)#2");
    assert_string_equal(clip->joints[2].name, "a|b/c\\d;e,f[g]=h");
    /* inner spaces kept, blanks around the name dropped */
    assert_string_equal(clip->joints[3].name, "Left Hand");
    assert_string_equal(clip->joints[4].name, "Beta:Spine_01");
    assert_string_equal(clip->joints[5].name, "Beta:Spine_01_end");
    assert_int_equal(bvh_find_joint(clip, "Left Hand"), 3);
    assert_int_equal(clip->frame_count, 0);
    assert_int_equal(clip->warning_count, 0);
    bvh_clip_free(clip);

    /* a name that is not UTF-8 loads with '?' and a warning */
    clip = parse_ok("HIERARCHY\nROOT Bad\xff\x01Name\n{\n OFFSET 0 0 0\n}\n"
                    "MOTION\nFrames: 0\nFrame Time: 0.1\n");
    assert_string_equal(clip->joints[0].name, "Bad??Name");
    assert_true(has_warning(clip, "line 2"));
    bvh_clip_free(clip);
}

/* One text, written with every kind of line break and spacing. */
static const char *const PLAIN =
    "HIERARCHY\n"
    "ROOT Hips\n"
    "{\n"
    "  OFFSET 0.5 -1 2.30099286e-05\n"
    "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
    "  JOINT Spine\n"
    "  {\n"
    "    OFFSET 0 10 0\n"
    "    CHANNELS 3 Zrotation Xrotation Yrotation\n"
    "    End Site\n"
    "    {\n"
    "      OFFSET 0 5 0\n"
    "    }\n"
    "  }\n"
    "}\n"
    "MOTION\n"
    "Frames: 3\n"
    "Frame Time: 0.0333333\n"
    "0 90 -0.000000 0 0 0 1 2 3\n"
    "1 90.5 0 10 -20 30.25 4 5 6\n"
    "2 91 .5 -1e-3 0 0 7 8 9\n";

/* PLAIN with every "\n" replaced by `eol`, blanks by `blank`, and `tail`
 * appended to every line; the final line break dropped when asked. */
static char *rewrite(const char *eol, const char *blank, const char *tail, int final_newline)
{
    size_t size = strlen(PLAIN) * 8 + 64;
    char *out = malloc(size);
    assert_non_null(out);
    size_t n = 0;
    for (const char *p = PLAIN; *p; p++) {
        const char *piece;
        char one[2] = {*p, '\0'};
        if (*p == '\n') {
            n += (size_t)snprintf(out + n, size - n, "%s", tail);
            piece = p[1] == '\0' && !final_newline ? "" : eol;
        } else if (*p == ' ') {
            piece = blank;
        } else {
            piece = one;
        }
        n += (size_t)snprintf(out + n, size - n, "%s", piece);
    }
    return out;
}

static void test_line_endings_and_spacing(void **state)
{
    (void)state;
    bvh_clip *reference = parse_ok(PLAIN);
    assert_int_equal(reference->frame_count, 3);
    assert_int_equal(reference->warning_count, 0);
    /* values read exactly, negative zero kept */
    assert_true(reference->joints[0].offset[2] == 2.30099286e-05);
    assert_true(reference->motion[2] == 0.0 && signbit(reference->motion[2]));
    assert_true(reference->motion[18 + 2] == 0.5 && reference->motion[18 + 3] == -1e-3);
    assert_true(reference->frame_time_s == 0.0333333);

    struct { const char *eol, *blank, *tail; int final_newline; } variants[] = {
        {"\r\n", " ", "", 1},       /* CRLF */
        {"\r", " ", "", 1},         /* lone CR (old Mac) */
        {"\n", "\t", "", 1},        /* tabs */
        {"\n", " \t ", "  \t", 1},  /* trailing blanks on every line */
        {"\n", " ", "", 0},         /* no final newline */
        {"\r\n", "   ", " ", 0},    /* CRLF, trailing blank, no final newline */
        {"\n\n", " ", "", 1},       /* blank lines everywhere */
    };
    for (size_t i = 0; i < sizeof variants / sizeof variants[0]; i++) {
        char *text = rewrite(variants[i].eol, variants[i].blank, variants[i].tail,
                             variants[i].final_newline);
        bvh_clip *clip = parse_ok(text);
        assert_same_clip(clip, reference);
        assert_int_equal(clip->warning_count, 0);
        bvh_clip_free(clip);
        free(text);
    }
    /* mixed endings: alternate LF, CRLF and CR line by line */
    char mixed[2048];
    size_t n = 0;
    int line = 0;
    for (const char *p = PLAIN; *p; p++) {
        if (*p == '\n') {
            const char *eol = line % 3 == 0 ? "\n" : line % 3 == 1 ? "\r\n" : "\r";
            n += (size_t)snprintf(mixed + n, sizeof mixed - n, "%s", eol);
            line++;
        } else {
            mixed[n++] = *p;
        }
    }
    mixed[n] = '\0';
    bvh_clip *clip = parse_ok(mixed);
    assert_same_clip(clip, reference);
    bvh_clip_free(clip);

    /* a UTF-8 byte order mark is skipped */
    char bom[2048];
    snprintf(bom, sizeof bom, "\xEF\xBB\xBF%s", PLAIN);
    clip = parse_ok(bom);
    assert_same_clip(clip, reference);
    bvh_clip_free(clip);
    bvh_clip_free(reference);
}

static void test_motion_wrapped_over_lines(void **state)
{
    (void)state;
    bvh_clip *reference = parse_ok(PLAIN);
    const char *motion = strstr(PLAIN, "0 90 -0.000000");
    size_t head = (size_t)(motion - PLAIN);
    /* the 27 values as one line, one per line, and wrapped at random */
    for (int mode = 0; mode < 12; mode++) {
        char text[4096];
        memcpy(text, PLAIN, head);
        size_t n = head;
        uint64_t rng = 0x1234567u + (uint64_t)mode;
        for (const char *p = motion; *p; p++) {
            if (*p == ' ' || *p == '\n') {
                const char *sep = mode == 0 ? " " : mode == 1 ? "\n"
                                : (support_random_u64(&rng) % 3 == 0 ? "\r\n  " : " \t");
                n += (size_t)snprintf(text + n, sizeof text - n, "%s", sep);
            } else {
                text[n++] = *p;
            }
        }
        text[n] = '\0';
        bvh_clip *clip = parse_ok(text);
        assert_same_clip(clip, reference);
        assert_int_equal(clip->warning_count, 0);
        bvh_clip_free(clip);
    }
    bvh_clip_free(reference);
}

static void test_channel_layouts(void **state)
{
    (void)state;
    /* 0 channels on the root, 6 with rotations first on a child, 3
     * positions only on a grandchild, 1 and 2 rotations further down */
    bvh_clip *clip = parse_ok(
        "HIERARCHY\n"
        "ROOT R\n{\n OFFSET 1 1 1\n CHANNELS 0\n"
        " JOINT A\n {\n  OFFSET 0 1 0\n"
        "  CHANNELS 6 Yrotation Xrotation Zrotation Zposition Xposition Yposition\n"
        "  JOINT B\n  {\n   OFFSET 0 2 0\n   CHANNELS 3 Zposition Yposition Xposition\n"
        "   JOINT C\n   {\n    OFFSET 0 3 0\n    CHANNELS 1 Xrotation\n"
        "    JOINT D\n    {\n     OFFSET 0 4 0\n     CHANNELS 2 Zrotation Yrotation\n"
        "    }\n   }\n  }\n }\n}\n"
        "MOTION\nFrames: 1\nFrame Time: 0.01\n"
        "10 20 30 40 50 60   70 80 90   11   12 13\n");
    assert_int_equal(clip->channel_count, 12);
    const int bases[5] = {0, 0, 6, 9, 10};
    const int counts[5] = {0, 6, 3, 1, 2};
    for (int j = 0; j < 5; j++) {
        assert_int_equal(clip->joints[j].channel_base, bases[j]);
        assert_int_equal(clip->joints[j].channel_count, counts[j]);
    }
    const unsigned char a_channels[6] = {BVH_YROTATION, BVH_XROTATION, BVH_ZROTATION,
                                         BVH_ZPOSITION, BVH_XPOSITION, BVH_YPOSITION};
    assert_memory_equal(clip->joints[1].channels, a_channels, 6);
    /* translations: R keeps its OFFSET; A takes (Xpos, Ypos, Zpos) = (50,
     * 60, 40); B (Zpos, Ypos, Xpos) = (70, 80, 90) gives (90, 80, 70); C
     * and D keep their OFFSETs */
    support_locals locals = support_clip_locals(clip);
    const double *t = locals.translations;
    assert_vec3_near(t + 0, 1, 1, 1, 0.0);
    assert_vec3_near(t + 3, 50, 60, 40, 0.0);
    assert_vec3_near(t + 6, 90, 80, 70, 0.0);
    assert_vec3_near(t + 9, 0, 3, 0, 0.0);
    assert_vec3_near(t + 12, 0, 4, 0, 0.0);
    /* C's rotation is 11 degrees about X: (sin 5.5, 0, 0, cos 5.5) */
    const double *q = locals.rotations + 4 * 3;
    double half = 5.5 * 3.14159265358979323846 / 180.0;
    assert_near(q[0], sin(half), 1e-15);
    assert_near(q[1], 0.0, 1e-15);
    assert_near(q[2], 0.0, 1e-15);
    assert_near(q[3], cos(half), 1e-15);
    support_locals_free(&locals);
    bvh_clip_free(clip);
}

/* The motion array holds the loaded rows and no more, whatever Frames:
 * declared: a server keeps every clip's motion for its lifetime, so slack
 * from a larger Frames: count, or from the array doubling for one row past
 * it, would be resident for nothing (malloc_usable_size: glibc, and exact
 * under ASan). */
static void test_motion_without_slack(void **state)
{
    (void)state;
    static const struct {
        int declared, rows;
    } cases[] = {{5, 2}, {2, 3}, {1, 2}, {40, 1}, {3, 3}};
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        char text[2048];
        int at = snprintf(text, sizeof text,
                          "HIERARCHY\nROOT R\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition "
                          "Zposition Zrotation Xrotation Yrotation\n End Site\n {\n  OFFSET 0 1 0\n }\n"
                          "}\nMOTION\nFrames: %d\nFrame Time: 0.1\n", cases[i].declared);
        for (int r = 0; r < cases[i].rows; r++)
            at += snprintf(text + at, sizeof text - (size_t)at, "%d 2 3 4 5 6\n", r);
        bvh_clip *clip = parse_ok(text);
        assert_int_equal(clip->frame_count, cases[i].rows);
        assert_true(clip->motion[(cases[i].rows - 1) * 6] == cases[i].rows - 1);
        size_t row_bytes = 6 * sizeof(double);
        size_t usable = malloc_usable_size(clip->motion);
        if (usable >= (size_t)(cases[i].rows + 1) * row_bytes)
            fail_msg("Frames: %d with %d rows: the motion array has %zu bytes for %zu of rows",
                     cases[i].declared, cases[i].rows, usable, cases[i].rows * row_bytes);
        bvh_clip_free(clip);
    }
}

static void test_frame_count_disagreements(void **state)
{
    (void)state;
    const char *hierarchy =
        "HIERARCHY\nROOT R\n{\n OFFSET 0 0 0\n CHANNELS 3 Zrotation Xrotation Yrotation\n}\n"
        "MOTION\n";
    char text[1024];
    /* a partial last row is dropped with a warning */
    snprintf(text, sizeof text, "%sFrames: 3\nFrame Time: 0.1\n1 2 3\n4 5 6\n7 8\n", hierarchy);
    bvh_clip *clip = parse_ok(text);
    assert_int_equal(clip->frame_count, 2);
    assert_true(clip->motion[5] == 6.0);
    assert_true(has_warning(clip, "partial"));
    assert_true(has_warning(clip, "Frames")); /* declared 3, loaded 2 */
    assert_int_equal(clip->warning_count, 2);
    bvh_clip_free(clip);
    /* more rows than declared: all load, with a warning */
    snprintf(text, sizeof text, "%sFrames: 1\nFrame Time: 0.1\n1 2 3\n4 5 6\n7 8 9\n", hierarchy);
    clip = parse_ok(text);
    assert_int_equal(clip->frame_count, 3);
    assert_true(clip->warning_count >= 1);
    assert_false(has_warning(clip, "partial"));
    bvh_clip_free(clip);
    /* fewer rows than declared */
    snprintf(text, sizeof text, "%sFrames: 10\nFrame Time: 0.1\n1 2 3\n", hierarchy);
    clip = parse_ok(text);
    assert_int_equal(clip->frame_count, 1);
    assert_true(has_warning(clip, "Frames"));
    assert_int_equal(clip->warning_count, 1);
    bvh_clip_free(clip);
    /* no rows at all */
    snprintf(text, sizeof text, "%sFrames: 0\nFrame Time: 0.1\n", hierarchy);
    clip = parse_ok(text);
    assert_int_equal(clip->frame_count, 0);
    assert_int_equal(clip->warning_count, 0);
    bvh_clip_free(clip);
    /* "Frames :" and "Frame Time :" spelled with a space, tab separators */
    snprintf(text, sizeof text, "%sFrames :\t2\nFrame Time :\t0.1\n1 2 3\n4 5 6\n", hierarchy);
    clip = parse_ok(text);
    assert_int_equal(clip->frame_count, 2);
    assert_int_equal(clip->warning_count, 0);
    bvh_clip_free(clip);
    /* a huge declared count with little data behind it loads what is there */
    snprintf(text, sizeof text, "%sFrames: 4000000\nFrame Time: 0.1\n1 2 3\n4 5 6\n", hierarchy);
    double start = support_now_s();
    clip = parse_ok(text);
    assert_true(support_now_s() - start < 1.0);
    assert_int_equal(clip->frame_count, 2);
    assert_true(has_warning(clip, "4000000"));
    bvh_clip_free(clip);
}

static void test_skeleton_without_channels(void **state)
{
    (void)state;
    /* no channel anywhere: the rows hold nothing to count, so the skeleton
     * has one pose whatever Frames: declares, with a warning */
    bvh_clip *clip = parse_ok("HIERARCHY\nROOT R\n{\n OFFSET 0 1 0\n CHANNELS 0\n"
                              " End Site\n {\n  OFFSET 0 1 0\n }\n}\n"
                              "MOTION\nFrames: 3\nFrame Time: 0.1\n");
    assert_int_equal(clip->channel_count, 0);
    assert_int_equal(clip->frame_count, 1);
    assert_int_equal(clip->warning_count, 1);
    assert_non_null(strstr(clip->warnings[0], "no channels"));
    double positions[6], orientations[8];
    assert_int_equal(fk_frame(clip, 0, positions, orientations), 0);
    assert_vec3_near(positions + 3, 0, 2, 0, 0.0);
    assert_int_equal(fk_frame(clip, 1, positions, orientations), BVHD_E_RANGE);
    bvh_clip_free(clip);
    /* a tiny text declaring millions of frames costs nothing */
    clip = parse_ok("HIERARCHY\nROOT R\n{ OFFSET 0 0 0 }\nMOTION Frames: 19000000 Frame Time: 0.1");
    assert_int_equal(clip->frame_count, 1);
    bvh_clip_free(clip);
}

static void test_brace_on_the_name_line(void **state)
{
    (void)state;
    /* "ROOT Hips {" and "End Site {": the brace is not part of the name */
    bvh_clip *clip = parse_ok("HIERARCHY\nROOT Hips {\n OFFSET 0 0 0\n"
                              " CHANNELS 3 Xrotation Yrotation Zrotation\n"
                              " JOINT Left Arm\t{\n  OFFSET 1 0 0\n  CHANNELS 0\n }\n"
                              " End Site {\n  OFFSET 0 1 0\n }\n}\n"
                              "MOTION\nFrames: 1\nFrame Time: 0.1\n0 0 0\n");
    assert_int_equal(clip->joint_count, 3);
    assert_string_equal(clip->joints[0].name, "Hips");
    assert_string_equal(clip->joints[1].name, "Left Arm");
    assert_string_equal(clip->joints[2].name, "Hips_end");
    bvh_clip_free(clip);
}

static void test_error_contract(void **state)
{
    (void)state;
    const char *bad = "HIERARCHY\nROOT R\n{\n OFFSET 0 0 x\n}\n";
    /* err and options may be NULL */
    bvh_clip *clip = NULL;
    int rc = bvh_parse(bad, strlen(bad), NULL, &clip, NULL);
    assert_int_equal(rc, BVHD_E_SYNTAX);
    assert_null(clip);
    /* the first error wins: an error already recorded is not overwritten */
    bvhd_error err = {0};
    bvhd_error_set(&err, BVHD_E_IO, 7, 0, "earlier");
    rc = bvh_parse(bad, strlen(bad), NULL, &clip, &err);
    assert_int_equal(rc, BVHD_E_SYNTAX);
    assert_int_equal(err.code, BVHD_E_IO);
    assert_int_equal(err.line, 7);
    assert_string_equal(err.message, "earlier");
    /* the text need not be NUL-terminated: only `length` bytes are read */
    const char *good = "HIERARCHY\nROOT R\n{\n OFFSET 0 0 0\n CHANNELS 1 Zrotation\n}\n"
                       "MOTION\nFrames: 1\nFrame Time: 0.1\n5\n";
    size_t length = strlen(good);
    char *copy = malloc(length + 6);
    assert_non_null(copy);
    memcpy(copy, good, length);
    memcpy(copy + length, "6 7 8", 5); /* bytes past the end are not read */
    copy[length + 5] = '\0';
    rc = bvh_parse(copy, length, NULL, &clip, NULL);
    free(copy);
    assert_int_equal(rc, 0);
    assert_int_equal(clip->frame_count, 1);
    assert_int_equal(clip->warning_count, 0);
    bvh_clip_free(clip);
    bvh_clip_free(NULL);
}

/* ---- the malformed corpus ------------------------------------------------------------ */

static void test_malformed_corpus(void **state)
{
    (void)state;
    char *dir = support_path_join(support_data_dir(), "malformed");
    char *table_path = support_path_join(dir, "expected.tsv");
    size_t table_length;
    char *table = support_read_file(table_path, &table_length);
    if (table == NULL)
        fail_msg("cannot read %s (set BVHD_TEST_DATA to the project's tests/data)", table_path);
    free(table_path);
    char **names;
    int name_count = support_list_bvh(dir, &names);
    int *covered = calloc((size_t)name_count + 1, sizeof(int));
    assert_non_null(covered);
    int rows = 0, failures = 0;
    char *save = NULL;
    for (char *row = strtok_r(table, "\n", &save); row; row = strtok_r(NULL, "\n", &save)) {
        if (row[0] == '#' || row[0] == '\0')
            continue;
        char *fields[4] = {NULL, NULL, NULL, NULL};
        char *field_save = NULL;
        int field_count = 0;
        for (char *f = strtok_r(row, "\t", &field_save); f && field_count < 4;
             f = strtok_r(NULL, "\t", &field_save))
            fields[field_count++] = f;
        if (field_count < 3)
            fail_msg("expected.tsv: row %d has %d fields", rows + 1, field_count);
        const char *file = fields[0];
        int expected_line = atoi(fields[1]);
        const char *substring = fields[2];
        const char *code = field_count > 3 ? fields[3] : NULL;
        rows++;
        for (int i = 0; i < name_count; i++)
            if (strcmp(names[i], file) == 0)
                covered[i] = 1;
        char *path = support_path_join(dir, file);
        size_t length;
        char *text = support_read_file(path, &length);
        free(path);
        if (text == NULL) {
            print_message("  %s: listed but missing\n", file);
            failures++;
            continue;
        }
        bvh_clip *clip = NULL;
        bvhd_error err = {0};
        double start = support_now_s();
        int rc = parse_exact(text, length, NULL, &clip, &err);
        double elapsed = support_now_s() - start;
        free(text);
        if (rc == 0) {
            print_message("  %s: loaded (%d joints, %d frames), expected line %d: %s\n", file,
                          clip->joint_count, clip->frame_count, expected_line, substring);
            bvh_clip_free(clip);
            failures++;
            continue;
        }
        int ok = clip == NULL && err.code == rc && err.line == expected_line &&
                 strstr(err.message, substring) != NULL &&
                 (code == NULL || strcmp(bvhd_code_name(rc), code) == 0) && elapsed < 0.5;
        if (!ok) {
            print_message("  %s: got %s line %d \"%s\" (%.3f s); expected %s line %d \"%s\"\n",
                          file, bvhd_code_name(rc), err.line, err.message, elapsed,
                          code ? code : "any", expected_line, substring);
            failures++;
        }
    }
    for (int i = 0; i < name_count; i++)
        if (!covered[i]) {
            print_message("  %s: in malformed/ but not in expected.tsv\n", names[i]);
            failures++;
        }
    print_message("  malformed corpus: %d files, %d failures\n", rows, failures);
    free(covered);
    support_free_names(names, name_count);
    free(table);
    free(dir);
    assert_true(rows >= 20);
    assert_int_equal(failures, 0);
}

/* ---- limits ------------------------------------------------------------------------ */

/* A chain `depth` joints deep, every level a JOINT with CHANNELS 0, closed
 * properly, with an End Site at the bottom and no frames. */
static char *deep_chain(int depth, size_t *length_out)
{
    size_t size = (size_t)depth * 64 + 256;
    char *text = malloc(size);
    assert_non_null(text);
    size_t n = (size_t)snprintf(text, size, "HIERARCHY\nROOT j0\n{\nOFFSET 0 1 0\nCHANNELS 0\n");
    for (int i = 1; i < depth; i++)
        n += (size_t)snprintf(text + n, size - n, "JOINT j%d\n{\nOFFSET 0 1 0\nCHANNELS 0\n", i);
    n += (size_t)snprintf(text + n, size - n, "End Site\n{\nOFFSET 0 1 0\n}\n");
    for (int i = 0; i < depth; i++)
        text[n++] = '}', text[n++] = '\n';
    n += (size_t)snprintf(text + n, size - n, "MOTION\nFrames: 0\nFrame Time: 0.1\n");
    *length_out = n;
    return text;
}

static void test_deep_hierarchy(void **state)
{
    (void)state;
    size_t length;
    char *text = deep_chain(200000, &length);
    /* default limits: refused as a limit, quickly */
    double start = support_now_s();
    bvhd_error err = parse_fails(text, length, NULL);
    double elapsed = support_now_s() - start;
    assert_int_equal(err.code, BVHD_E_LIMIT);
    assert_true(err.line > 0);
    assert_true(elapsed < 2.0);
    /* raising only the joint limit: the depth limit still refuses it */
    bvh_parse_options options = {.max_joints = 300000};
    err = parse_fails(text, length, &options);
    assert_int_equal(err.code, BVHD_E_LIMIT);
    assert_non_null(strstr(err.message, "deeper"));
    /* with both limits raised it loads: the parser must not recurse */
    options.max_depth = 300000;
    bvh_clip *clip = NULL;
    bvhd_error ok = {0};
    start = support_now_s();
    int rc = bvh_parse(text, length, &options, &clip, &ok);
    elapsed = support_now_s() - start;
    if (rc != 0)
        fail_msg("200000-deep chain with raised limits: rc %d line %d: %s", rc, ok.line,
                 ok.message);
    assert_int_equal(clip->joint_count, 200001);
    assert_int_equal(clip->joints[200000].parent, 199999);
    assert_true(clip->joints[200000].end_site);
    assert_near(bvh_clip_height(clip), 200000.0, 1e-6);
    assert_true(elapsed < 5.0);
    bvh_clip_free(clip);
    free(text);
}

static void test_joint_and_depth_limits(void **state)
{
    (void)state;
    size_t length;
    char *text = deep_chain(9, &length); /* 9 joints + 1 End Site, 10 levels */
    bvh_parse_options options = {.max_joints = 10};
    bvh_clip *clip = NULL;
    assert_int_equal(bvh_parse(text, length, &options, &clip, NULL), 0);
    assert_int_equal(clip->joint_count, 10);
    bvh_clip_free(clip);
    options.max_joints = 9; /* the End Site is the tenth */
    bvhd_error err = parse_fails(text, length, &options);
    assert_int_equal(err.code, BVHD_E_LIMIT);
    assert_non_null(strstr(err.message, "more than 9 joints"));
    /* lines 1-5 hold HIERARCHY and j0, "JOINT ji" is line 4 i + 2, and the
     * End Site follows j8 on line 38 */
    assert_int_equal(err.line, 38);
    options.max_joints = 3;
    err = parse_fails(text, length, &options);
    assert_int_equal(err.code, BVHD_E_LIMIT);
    assert_int_equal(err.line, 14); /* "JOINT j3", the fourth joint */
    /* depth: 10 levels fit in 10, not in 9 */
    options = (bvh_parse_options){.max_depth = 10};
    assert_int_equal(bvh_parse(text, length, &options, &clip, NULL), 0);
    bvh_clip_free(clip);
    options.max_depth = 9;
    err = parse_fails(text, length, &options);
    assert_int_equal(err.code, BVHD_E_LIMIT);
    free(text);
}

static void test_motion_memory_limits(void **state)
{
    (void)state;
    /* 60 joints of 6 channels: 360 values a row */
    size_t size = 1 << 16;
    char *text = malloc(size);
    assert_non_null(text);
    size_t n = (size_t)snprintf(text, size, "HIERARCHY\n");
    for (int i = 0; i < 60; i++)
        n += (size_t)snprintf(text + n, size - n,
                              "ROOT r%d\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition "
                              "Zposition Zrotation Xrotation Yrotation\n}\n", i);
    size_t hierarchy = n;
    /* an absurd declared count: refused as a limit, at once, before any
     * allocation of that size (999999999999 rows of 360 doubles is 2.9e15
     * bytes, past AddressSanitizer's largest allocation: it would abort) */
    n += (size_t)snprintf(text + n, size - n, "MOTION\nFrames: 999999999999\nFrame Time: 0.01\n0\n");
    double start = support_now_s();
    bvhd_error err = parse_fails(text, n, NULL);
    assert_true(support_now_s() - start < 0.5);
    assert_int_equal(err.code, BVHD_E_LIMIT);
    assert_int_equal(err.line, 2 + 5 * 60 + 1);
    /* within the default but past a small configured limit */
    n = hierarchy + (size_t)snprintf(text + hierarchy, size - hierarchy,
                                     "MOTION\nFrames: 100\nFrame Time: 0.01\n");
    bvh_parse_options options = {.max_motion_bytes = 50 * 1024};
    err = parse_fails(text, n, &options);
    assert_int_equal(err.code, BVHD_E_LIMIT);
    /* a lying header: Frames: 1, but more rows than the limit allows */
    n = hierarchy + (size_t)snprintf(text + hierarchy, size - hierarchy,
                                     "MOTION\nFrames: 1\nFrame Time: 0.01\n");
    for (int i = 0; i < 360 * 40 && n + 4 < size; i++)
        n += (size_t)snprintf(text + n, size - n, "0 ");
    options.max_motion_bytes = 10 * 1024; /* 3 rows of 360 values */
    err = parse_fails(text, n, &options);
    assert_int_equal(err.code, BVHD_E_LIMIT);
    /* and without the limit the same text loads, 40 rows */
    bvh_clip *clip = NULL;
    assert_int_equal(parse_exact(text, n, NULL, &clip, NULL), 0);
    assert_int_equal(clip->frame_count, 40);
    bvh_clip_free(clip);
    free(text);
}

/* The memory limit counts what a clip keeps per frame, its MOTION row (8
 * bytes a value), not the derived local poses it no longer stores: a limit
 * of exactly two rows admits Frames: 2 and refuses the value that would
 * start a third row, on its line. */
static void test_motion_limit_counts_the_rows_kept(void **state)
{
    (void)state;
    /* 30 joints of 3 channels: 90 values, 720 bytes a row */
    char text[8192];
    int n = snprintf(text, sizeof text, "HIERARCHY\n");
    for (int i = 0; i < 30; i++)
        n += snprintf(text + n, sizeof text - (size_t)n,
                      "ROOT r%d\n{\nOFFSET 0 0 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n}\n", i);
    int hierarchy = n;
    const int motion_line = 2 + 5 * 30; /* the line of MOTION */
    bvh_parse_options options = {.max_motion_bytes = 2 * 90 * sizeof(double)};
    for (int rows = 1; rows <= 3; rows++) {
        n = hierarchy + snprintf(text + hierarchy, sizeof text - (size_t)hierarchy,
                                 "MOTION\nFrames: %d\nFrame Time: 0.01\n", rows);
        for (int row = 0; row < rows; row++) {
            for (int v = 0; v < 90; v++)
                n += snprintf(text + n, sizeof text - (size_t)n, v ? " %d" : "%d", row + v);
            n += snprintf(text + n, sizeof text - (size_t)n, "\r\n");
        }
        bvh_clip *clip = NULL;
        bvhd_error err = {0};
        int rc = parse_exact(text, (size_t)n, &options, &clip, &err);
        if (rows <= 2) {
            if (rc != 0)
                fail_msg("%d rows within a 2-row limit: refused: line %d: %s", rows, err.line,
                         err.message);
            assert_int_equal(clip->frame_count, rows);
            assert_true(clip->motion[rows * 90 - 1] == rows - 1 + 89);
            bvh_clip_free(clip);
        } else {
            /* Frames: 3 is refused at once, on its line */
            assert_int_equal(rc, BVHD_E_LIMIT);
            assert_int_equal(err.line, motion_line + 1);
        }
    }
    /* a header that says 1 frame over three rows: the first value of the
     * third row (line motion_line + 5) is the one past the limit */
    memcpy(strstr(text + hierarchy, "Frames: 3"), "Frames: 1", 9);
    bvhd_error err = parse_fails(text, (size_t)n, &options);
    assert_int_equal(err.code, BVHD_E_LIMIT);
    assert_int_equal(err.line, motion_line + 5);
}

/* ---- mutations ------------------------------------------------------------------------ */

static const char *const SEED =
    "HIERARCHY\n"
    "ROOT Hips\n{\n\tOFFSET 0 0 0\n"
    "\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
    "\tJOINT Spine\n\t{\n\t\tOFFSET 0 10 0\n\t\tCHANNELS 3 Zrotation Xrotation Yrotation\n"
    "\t\tEnd Site\n\t\t{\n\t\t\tOFFSET 0 5 0\n\t\t}\n\t}\n"
    "\tJOINT Leg\n\t{\n\t\tOFFSET 2 -9 0\n\t\tCHANNELS 2 Xrotation Zrotation\n\t}\n}\n"
    "ROOT Prop\n{\n\tOFFSET 1 1 1\n\tCHANNELS 0\n}\n"
    "MOTION\nFrames: 3\nFrame Time: 0.033333\n"
    "0 90 0 0 0 0 0 0 0 1 2\n"
    "1 90.5 -0.000000 10 2.5e-3 0 5 0 .5 3 4\n"
    "2 91 0 20 0 0 5 1 0 5 6\n";

static int count_lines(const char *text, size_t length)
{
    int lines = 1;
    for (size_t i = 0; i < length; i++)
        if (text[i] == '\n' || (text[i] == '\r' && (i + 1 >= length || text[i + 1] != '\n')))
            lines++;
    return lines;
}

static void test_mutation_fuzz(void **state)
{
    (void)state;
    static const char interesting[] = "{}\n\r \t-+.eE0123456789:\0\xff";
    static const char *const words[] = {"ROOT", "JOINT", "End Site", "{", "}", "OFFSET",
                                        "CHANNELS 6", "MOTION", "Frames:", "Frame Time:",
                                        "1e999", "-", "999999999999", "\r", "\n"};
    const size_t seed_length = strlen(SEED);
    char buffer[4096];
    uint64_t rng = 0xC0FFEE1234567ull;
    int loaded = 0, refused = 0;
    for (int iteration = 0; iteration < 6000; iteration++) {
        size_t length = seed_length;
        memcpy(buffer, SEED, length);
        int mutations = 1 + (int)(support_random_u64(&rng) % 4);
        for (int m = 0; m < mutations; m++) {
            size_t at = length ? (size_t)(support_random_u64(&rng) % length) : 0;
            switch (support_random_u64(&rng) % 7) {
            case 0: /* random byte */
                if (length)
                    buffer[at] = (char)(support_random_u64(&rng) & 0xFF);
                break;
            case 1: /* a byte that matters to the grammar */
                if (length)
                    buffer[at] = interesting[support_random_u64(&rng) % (sizeof interesting - 1)];
                break;
            case 2: /* truncate */
                length = at;
                break;
            case 3: { /* delete a span */
                size_t span = (size_t)(support_random_u64(&rng) % 16);
                if (at + span > length)
                    span = length - at;
                memmove(buffer + at, buffer + at + span, length - at - span);
                length -= span;
                break;
            }
            case 4: { /* duplicate a span */
                size_t span = (size_t)(support_random_u64(&rng) % 40);
                if (at + span > length)
                    span = length - at;
                if (length + span < sizeof buffer) {
                    memmove(buffer + at + span, buffer + at, length - at);
                    length += span;
                }
                break;
            }
            default: { /* insert a keyword */
                const char *word = words[support_random_u64(&rng) % (sizeof words / sizeof words[0])];
                size_t w = strlen(word);
                if (length + w + 1 < sizeof buffer) {
                    memmove(buffer + at + w + 1, buffer + at, length - at);
                    memcpy(buffer + at, word, w);
                    buffer[at + w] = ' ';
                    length += w + 1;
                }
                break;
            }
            }
        }
        bvh_clip *clip = NULL;
        bvhd_error err = {0};
        int rc = parse_exact(buffer, length, NULL, &clip, &err);
        if (rc == 0) {
            loaded++;
            assert_non_null(clip);
            assert_clip_sane(clip);
            /* whatever loads must survive FK and write back to loadable text */
            double *positions = malloc((size_t)clip->joint_count * 3 * sizeof(double));
            double *orientations = malloc((size_t)clip->joint_count * 4 * sizeof(double));
            assert_true(positions && orientations);
            for (int f = 0; f < clip->frame_count; f++)
                assert_int_equal(fk_frame(clip, f, positions, orientations), 0);
            free(positions);
            free(orientations);
            char *written = NULL;
            size_t written_length = 0;
            assert_int_equal(bvh_write(clip, &written, &written_length, NULL), 0);
            bvh_clip *again = NULL;
            bvhd_error again_err = {0};
            if (parse_exact(written, written_length, NULL, &again, &again_err) != 0)
                fail_msg("iteration %d: written text does not load: line %d: %s", iteration,
                         again_err.line, again_err.message);
            assert_int_equal(again->joint_count, clip->joint_count);
            assert_int_equal(again->frame_count, clip->frame_count);
            bvh_clip_free(again);
            free(written);
            bvh_clip_free(clip);
        } else {
            refused++;
            assert_null(clip);
            assert_int_equal(err.code, rc);
            if (!(err.line >= 1 && err.line <= count_lines(buffer, length)))
                fail_msg("iteration %d: error line %d of a %d-line text: %s", iteration,
                         err.line, count_lines(buffer, length), err.message);
            assert_true(err.message[0] != '\0');
        }
    }
    print_message("  mutation fuzz: %d loaded, %d refused\n", loaded, refused);
    assert_true(loaded > 0 && refused > 0);
}


/* ---- truncated files ---------------------------------------------------------------- */

/* Offset just past the MOTION header's Frame Time value ("Time" appears nowhere before it). */
static size_t header_end(const char *text, size_t *value_start)
{
    const char *p = strstr(text, "Time");
    assert_non_null(p);
    p = strchr(p, ':');
    assert_non_null(p);
    p++;
    while (*p == ' ' || *p == '\t')
        p++;
    *value_start = (size_t)(p - text);
    while (*p && *p != ' ' && *p != '\t' && *p != '\r' && *p != '\n')
        p++;
    return (size_t)(p - text);
}

/* Cut `text` at every byte offset up to the end of its MOTION header: a
 * cut loads only once the header is complete (a positive frame time has
 * been read), and every other cut is refused with a message about the end
 * of file and nothing else, on a line the cut text has. parse_exact copies
 * exactly `cut` bytes to the heap, unterminated, so AddressSanitizer stops
 * any read past the end. */
static void check_every_cut(const char *label, const char *text)
{
    size_t value_start;
    size_t end = header_end(text, &value_start);
    int refused = 0;
    for (size_t cut = 0; cut <= end; cut++) {
        bvh_clip *clip = NULL;
        bvhd_error err = {0};
        int rc = parse_exact(text, cut, NULL, &clip, &err);
        if (rc == 0) {
            char value[64] = "";
            if (cut > value_start && cut - value_start < sizeof value)
                memcpy(value, text + value_start, cut - value_start);
            if (!(cut > value_start && strtod(value, NULL) > 0.0))
                fail_msg("%s cut at %zu of %zu bytes loads; only a complete header may",
                         label, cut, end);
            assert_clip_sane(clip);
            bvh_clip_free(clip);
            continue;
        }
        refused++;
        assert_null(clip);
        if (strstr(err.message, "end of file") == NULL)
            fail_msg("%s cut at %zu (...\"%.20s\"): line %d: \"%s\" does not say end of file",
                     label, cut, cut >= 20 ? text + cut - 20 : text, err.line, err.message);
        if (!(err.line >= 1 && err.line <= count_lines(text, cut)))
            fail_msg("%s cut at %zu: line %d of a %d-line text", label, cut, err.line,
                     count_lines(text, cut));
    }
    assert_true(refused > 0);
}

static void test_truncated_hierarchy_every_offset(void **state)
{
    (void)state;
    check_every_cut("PLAIN", PLAIN);
    check_every_cut("SEED", SEED);
    char *crlf = rewrite("\r\n", " ", "", 1);
    check_every_cut("PLAIN with CRLF", crlf);
    free(crlf);
    char *spaced = rewrite("\n", " \t", " ", 1);
    check_every_cut("PLAIN with trailing blanks", spaced);
    free(spaced);
    check_every_cut("braces on name lines, 'Frames :'",
                    "HIERARCHY\nROOT Hips {\n OFFSET 0 0 0\n CHANNELS 3 Xrotation Yrotation Zrotation\n"
                    " JOINT Left Arm\t{\n  OFFSET 1 0 0\n  CHANNELS 0\n }\n"
                    " End Site {\n  OFFSET 0 1 0\n }\n}\n"
                    "MOTION\nFrames : 1\nFrame Time : 0.1\n0 0 0\n");
}

static void test_truncated_messages(void **state)
{
    (void)state;
    struct { const char *text; int line; const char *message; } cases[] = {
        {"HIER", 1, "expected 'HIERARCHY', found end of file after 'HIER'"},
        {"HIERARCHY\nRO", 2, "unexpected end of file after 'RO' (expected ROOT, JOINT or MOTION)"},
        {"HIERARCHY\nROOT ", 2, "unexpected end of file after 'ROOT' (expected a joint name)"},
        {"HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHA", 5,
         "unexpected end of file after 'CHA' inside joint 'Hips' (expected OFFSET, CHANNELS, "
         "JOINT, End Site or '}')"},
        {"HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n End Site\n {\n  OFF\n", 7,
         "unexpected end of file after 'OFF' inside the End Site of joint 'Hips' (expected "
         "OFFSET or '}')"},
        {"HIERARCHY\nROOT Hips\n{\n OFFSET 1 2", 4, "expected a number for OFFSET, found end of file"},
        {"HIERARCHY\nROOT Hips\n{\n OFFSET 1 2 1e-", 4,
         "expected a number for OFFSET, found end of file after '1e-'"},
        {"HIERARCHY\nROOT Hips\n{\n OFFSET 1 2 3\n CHANNELS 2 Xrotation", 5,
         "unexpected end of file in a CHANNELS list (2 channels declared, 1 listed)"},
        {"HIERARCHY\nROOT Hips\n{\n OFFSET 1 2 3\n CHANNELS 2 Xrotation Yrot\n", 5,
         "unexpected end of file in a CHANNELS list (2 channels declared, 1 listed)"},
        {"HIERARCHY\nROOT Hips\n{\n OFFSET 1 2 3\n End Si", 5,
         "expected 'Site' after 'End', found end of file after 'Si'"},
        {"HIERARCHY\nROOT Hips\n{\n OFFSET 1 2 3\n}\nMOT", 6,
         "unexpected end of file after 'MOT' (expected ROOT, JOINT or MOTION)"},
        {"HIERARCHY\nROOT Hips\n{\n OFFSET 1 2 3\n}\nMOTION\nFram", 7,
         "expected 'Frames:', found end of file after 'Fram'"},
        {"HIERARCHY\nROOT Hips\n{\n OFFSET 1 2 3\n}\nMOTION\nFrames: ", 7,
         "unexpected end of file after 'Frames:' (expected the frame count)"},
        {"HIERARCHY\nROOT Hips\n{\n OFFSET 1 2 3\n}\nMOTION\nFrames: 2\nFrame Time:", 8,
         "unexpected end of file after 'Frame Time:' (expected a positive number)"},
        {"HIERARCHY\nROOT Hips\n{\n OFFSET 1 2 3\n}\nMOTION\nFrames: 2\nFrame Time: 0.0", 8,
         "Frame Time: found end of file after '0.0' (expected a positive number)"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        bvhd_error err = parse_fails(cases[i].text, strlen(cases[i].text), NULL);
        if (err.line != cases[i].line || strcmp(err.message, cases[i].message) != 0)
            fail_msg("case %zu: line %d \"%s\", expected line %d \"%s\"", i, err.line,
                     err.message, cases[i].line, cases[i].message);
    }
    /* a wrong word is still a wrong word: only a start of what the grammar
     * expects, as the last word, is taken for a cut */
    bvhd_error err = parse_fails("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHX", 40, NULL);
    assert_string_equal(err.message, "unexpected 'CHX' in a joint");
    const char *text = "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 -\n}\n";
    err = parse_fails(text, strlen(text), NULL);
    assert_string_equal(err.message, "expected a number for OFFSET, found '-'");
}

/* The MOTION loop counts lines only when a message needs one (from the
 * start of the rows): a bad value and the partial-row warning name the same line as the tokenizer would, with LF,
 * CRLF, lone CR and blank lines between the rows. */
static void test_motion_lines_with_every_line_ending(void **state)
{
    (void)state;
    const char *head = "HIERARCHY\nROOT R\n{\n OFFSET 0 0 0\n CHANNELS 3 Zrotation Xrotation "
                       "Yrotation\n}\nMOTION\nFrames: 5\nFrame Time: 0.1\n";
    const char *endings[] = {"\n", "\r\n", "\r", "\n\n", " \r\n\r"};
    const int breaks[] = {1, 1, 1, 2, 2};
    for (int e = 0; e < 5; e++)
        for (int bad_row = 0; bad_row < 5; bad_row++) {
            char text[1024];
            int n = snprintf(text, sizeof text, "%s", head);
            for (int row = 0; row < 5; row++)
                n += snprintf(text + n, sizeof text - (size_t)n, "%s 12.5 -3.25%s",
                              row == bad_row ? "1x" : "1", endings[e]);
            int expected = 10 + bad_row * breaks[e];
            bvhd_error err = parse_fails(text, (size_t)n, NULL);
            if (err.line != expected || strcmp(err.message, "motion value '1x' is not a number"))
                fail_msg("ending %d, row %d: line %d \"%s\", expected line %d", e, bad_row,
                         err.line, err.message, expected);
            /* the same rows cut after two values of the bad row */
            n = snprintf(text, sizeof text, "%s", head);
            for (int row = 0; row < bad_row; row++)
                n += snprintf(text + n, sizeof text - (size_t)n, "1 12.5 -3.25%s", endings[e]);
            n += snprintf(text + n, sizeof text - (size_t)n, "1 12.5");
            bvh_clip *clip = parse_ok(text);
            char warning[64];
            snprintf(warning, sizeof warning, "line %d: partial last frame (2 of 3", expected);
            if (!has_warning(clip, warning))
                fail_msg("ending %d, row %d: no \"%s\" (first: %s)", e, bad_row, warning,
                         clip->warning_count ? clip->warnings[0] : "-");
            bvh_clip_free(clip);
        }
}

/* A MOTION section cut inside its last value, also right after a sign, a
 * point or an exponent mark, loads the complete rows and drops the partial
 * one with a warning. A lone sign with more data after it stays an error. */
static void test_motion_cut_inside_a_value(void **state)
{
    (void)state;
    const char *head = "HIERARCHY\nROOT R\n{\n OFFSET 0 0 0\n CHANNELS 3 Zrotation Xrotation "
                       "Yrotation\n}\nMOTION\nFrames: 2\nFrame Time: 0.1\n1 2 3\n";
    const char *tails[] = {"4 1.5 -", "4 1.5 +", "4 1.5 .", "4 1.5 -.", "4 1.5 1e", "4 1.5 1e-",
                           "4 1.5 2.5E+", "4 -", "-", "4 1.5 -\n", "4 1.5 -  \r\n"};
    for (size_t i = 0; i < sizeof tails / sizeof tails[0]; i++) {
        char text[512];
        snprintf(text, sizeof text, "%s%s", head, tails[i]);
        bvh_clip *clip = NULL;
        bvhd_error err = {0};
        int rc = parse_exact(text, strlen(text), NULL, &clip, &err);
        if (rc != 0)
            fail_msg("tail \"%s\": refused: line %d: %s", tails[i], err.line, err.message);
        assert_int_equal(clip->frame_count, 1);
        assert_true(clip->motion[2] == 3.0);
        if (!has_warning(clip, "line 11: partial last frame"))
            fail_msg("tail \"%s\": no partial-frame warning (%d warnings, first: %s)", tails[i],
                     clip->warning_count, clip->warning_count ? clip->warnings[0] : "-");
        assert_true(has_warning(clip, "Frames: declares 2 frames, 1 complete frames loaded"));
        bvh_clip_free(clip);
    }
    /* the warning is the one any cut in the last row gives */
    char text[512];
    snprintf(text, sizeof text, "%s4 1.5 -", head);
    bvh_clip *clip = parse_ok(text);
    assert_true(has_warning(clip, "line 11: partial last frame (2 of 3 values) dropped"));
    bvh_clip_free(clip);
    /* not at the end: errors, as before */
    const char *bad[] = {"4 - 6\n", "4 5 -\n7 8 9\n", "4 5 1.5.", "4 5 1e5e", "4 5 -x"};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        snprintf(text, sizeof text, "%s%s", head, bad[i]);
        bvhd_error err = parse_fails(text, strlen(text), NULL);
        assert_int_equal(err.line, 11);
        assert_non_null(strstr(err.message, "is not a number"));
    }
    /* a cut at any byte of the MOTION rows loads the complete rows */
    const char *rows = strstr(PLAIN, "0 90 -0.000000");
    size_t start = (size_t)(rows - PLAIN), length = strlen(PLAIN);
    for (size_t cut = start; cut <= length; cut++) {
        bvh_clip *c = NULL;
        bvhd_error err = {0};
        if (parse_exact(PLAIN, cut, NULL, &c, &err) != 0)
            fail_msg("PLAIN cut at %zu (\"...%.12s\"): line %d: %s", cut, PLAIN + cut - 12,
                     err.line, err.message);
        assert_clip_sane(c);
        bvh_clip_free(c);
    }
}

/* Found by fuzzing: an OFFSET number of over 120 bytes with a long exponent
 * as the last bytes of the input. The number's slow path read its exponent
 * with atoi, past `length`, into whatever followed the buffer. */
static void test_long_number_at_end_of_input(void **state)
{
    (void)state;
    char text[256];
    int n = snprintf(text, sizeof text, "HIERARCHY\nROOT a\n{\nOFFSET 0 0 4073709551615.8");
    while (n < 172 - 63)
        text[n++] = '0';
    text[n++] = 'E';
    while (n < 172)
        text[n++] = '0';
    assert_int_equal(n, 172);
    bvhd_error err = parse_fails(text, 172, NULL); /* exact-size heap copy, no NUL */
    assert_string_equal(err.message, "end of file inside a joint: missing '}' for a opened at line 3");
    /* the same number closed properly: read as 4073709551615.8 */
    memcpy(text + 172, "\n}\nMOTION\nFrames: 0\nFrame Time: 1\n", 33);
    bvh_clip *clip = NULL;
    assert_int_equal(parse_exact(text, 172 + 33, NULL, &clip, &err), 0);
    assert_true(clip->joints[0].offset[2] == 4073709551615.8);
    bvh_clip_free(clip);
}

/* A MOTION value past DBL_MAX reads as infinity and is refused with its
 * line; the largest double and values just under the overflow midpoint
 * load. Values of every length up to the very end of an exact-size buffer
 * (the digit reader takes 8 bytes at a time) load with strtod's bits. */
static void test_motion_overflow_refused_and_values_at_end(void **state)
{
    (void)state;
    const char *head = "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 1 Xposition\n}\n"
                       "MOTION\nFrames: 2\nFrame Time: 1\n1\n";
    const char *too_big[] = {"1e309", "-2e308", "1.797693134862315808e308",
                             "179769313486231580793728971405303415079934132710037826936173778980"
                             "444968292764750946649017977587207096330286416692887910946555547851"
                             "940402630657488671505820681908902000708383676273854845817711531764"
                             "475730270069855571366959622842914819860834936475292719074168444365"
                             "510704342711559699508093042880177904174497792"};
    char text[1024];
    for (size_t i = 0; i < sizeof too_big / sizeof *too_big; i++) {
        int n = snprintf(text, sizeof text, "%s%s\n", head, too_big[i]);
        bvhd_error err = parse_fails(text, (size_t)n, NULL);
        assert_int_equal(err.line, 11);
        assert_non_null(strstr(err.message, "is not finite"));
    }
    const char *fits[] = {"1.7976931348623157e308", "1.797693134862315807e308", "-1e308",
                          "4.9406564584124654e-324", "1e-400"};
    for (size_t i = 0; i < sizeof fits / sizeof *fits; i++) {
        int n = snprintf(text, sizeof text, "%s%s", head, fits[i]);
        bvh_clip *clip = NULL;
        bvhd_error err = {0};
        assert_int_equal(parse_exact(text, (size_t)n, NULL, &clip, &err), 0);
        double expected = strtod(fits[i], NULL);
        assert_memory_equal(&clip->motion[1], &expected, sizeof expected);
        bvh_clip_free(clip);
    }
    for (int digits = 1; digits <= 24; digits++) {
        int n = snprintf(text, sizeof text, "%s-", head);
        for (int d = 0; d < digits; d++) {
            if (d == digits / 2 && digits > 1)
                text[n++] = '.';
            text[n++] = (char)('1' + (d * 7) % 9);
        }
        text[n] = '\0';
        bvh_clip *clip = NULL;
        bvhd_error err = {0};
        assert_int_equal(parse_exact(text, (size_t)n, NULL, &clip, &err), 0);
        assert_int_equal(clip->frame_count, 2);
        double expected = strtod(text + strlen(head), NULL);
        assert_memory_equal(&clip->motion[1], &expected, sizeof expected);
        bvh_clip_free(clip);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_shared_corpus_counts),
        cmocka_unit_test(test_shared_corpus_quirks),
        cmocka_unit_test(test_end_site_naming),
        cmocka_unit_test(test_leaves_top_joint_and_several_roots),
        cmocka_unit_test(test_names_with_punctuation),
        cmocka_unit_test(test_line_endings_and_spacing),
        cmocka_unit_test(test_motion_wrapped_over_lines),
        cmocka_unit_test(test_channel_layouts),
        cmocka_unit_test(test_frame_count_disagreements),
        cmocka_unit_test(test_motion_without_slack),
        cmocka_unit_test(test_skeleton_without_channels),
        cmocka_unit_test(test_brace_on_the_name_line),
        cmocka_unit_test(test_error_contract),
        cmocka_unit_test(test_malformed_corpus),
        cmocka_unit_test(test_deep_hierarchy),
        cmocka_unit_test(test_joint_and_depth_limits),
        cmocka_unit_test(test_motion_memory_limits),
        cmocka_unit_test(test_mutation_fuzz),
        cmocka_unit_test(test_truncated_hierarchy_every_offset),
        cmocka_unit_test(test_truncated_messages),
        cmocka_unit_test(test_motion_cut_inside_a_value),
        cmocka_unit_test(test_motion_lines_with_every_line_ending),
        cmocka_unit_test(test_motion_limit_counts_the_rows_kept),
        cmocka_unit_test(test_long_number_at_end_of_input),
        cmocka_unit_test(test_motion_overflow_refused_and_values_at_end),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}

/* test_humanoid.c - the humanoid map and the normalised rest pose
 * (src/core/humanoid.{h,c}).
 *
 * Synthetic rigs are BVH texts built here from one T-pose skeleton (Y up,
 * facing +Z, left = +X), optionally with the upper arms lowered by a known
 * rotation (A-pose), turned as a whole, under a root joint, or with limb
 * names that carry no side. The corpus test maps every shared file, lists
 * the ones that are not humanoid with the reason, and checks the T-pose
 * each file's corrections give and the normalise/denormalise round trip.
 */
#include "support.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/fk.h"
#include "core/humanoid.h"
#include "core/quat.h"

/* ---- helpers ---------------------------------------------------------------------- */

/* Angle of the rotation between a and b (either sign), accurate near zero. */
static double quat_angle_deg(const double a[4], const double b[4])
{
    double inverse[4], d[4];
    quat_conjugate(inverse, b);
    quat_mul(d, a, inverse);
    double v = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    return 2.0 * atan2(v, fabs(d[3])) * BVHD_RAD_TO_DEG;
}

static double vec_angle_deg(const double a[3], const double b[3])
{
    double c = vec3_dot(a, b) / (vec3_length(a) * vec3_length(b));
    if (c > 1.0)
        c = 1.0;
    if (c < -1.0)
        c = -1.0;
    return acos(c) * BVHD_RAD_TO_DEG;
}

static int bone(const char *name)
{
    int b = humanoid_bone_find(name);
    if (b < 0)
        fail_msg("no bone '%s'", name);
    return b;
}

static const char *mapped_name(const bvh_clip *clip, const humanoid_map *map, const char *bone_name)
{
    int j = map->joint[bone(bone_name)];
    return j < 0 ? "(missing)" : clip->joints[j].name;
}

/* ---- the synthetic rig -------------------------------------------------------------- */

typedef struct {
    double arm_rotation_left[4];  /* applied to everything below the left upper arm */
    double arm_rotation_right[4];
    double whole[4];              /* applied to every offset */
    bool root_above_hips;
    bool unsided;                 /* limb joints named without a side */
} rig_options;

static rig_options rig_default(void)
{
    rig_options o;
    memset(&o, 0, sizeof o);
    quat_identity(o.arm_rotation_left);
    quat_identity(o.arm_rotation_right);
    quat_identity(o.whole);
    return o;
}

typedef struct {
    char *text;
    size_t length, capacity;
    const rig_options *options;
    int depth;
    int joints;
} rig_text;

static void emit(rig_text *t, const char *format, ...) __attribute__((format(printf, 2, 3)));
static void emit(rig_text *t, const char *format, ...)
{
    for (;;) {
        va_list args;
        va_start(args, format);
        size_t room = t->capacity - t->length;
        int n = vsnprintf(t->text + t->length, room, format, args);
        va_end(args);
        assert_true(n >= 0);
        if ((size_t)n < room) {
            t->length += (size_t)n;
            return;
        }
        t->capacity = t->capacity * 2 + (size_t)n + 64;
        t->text = realloc(t->text, t->capacity);
        assert_non_null(t->text);
    }
}

/* Open a joint block with an offset rotated by `rotation` and then the whole turn. */
static void open_joint(rig_text *t, const char *keyword, const char *name, double x, double y,
                       double z, const double rotation[4])
{
    double v[3] = {x, y, z};
    if (rotation)
        quat_rotate(v, rotation, v);
    quat_rotate(v, t->options->whole, v);
    emit(t, "%*s%s %s\n%*s{\n%*s  OFFSET %.17g %.17g %.17g\n", 2 * t->depth, "", keyword, name,
         2 * t->depth, "", 2 * t->depth, "", v[0], v[1], v[2]);
    if (strcmp(keyword, "End") == 0) {
        /* no channels */
    } else if (strcmp(keyword, "ROOT") == 0) {
        emit(t, "%*s  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n",
             2 * t->depth, "");
        t->joints += 1;
    } else {
        emit(t, "%*s  CHANNELS 3 Zrotation Xrotation Yrotation\n", 2 * t->depth, "");
        t->joints += 1;
    }
    t->depth++;
}

static void close_joint(rig_text *t)
{
    t->depth--;
    emit(t, "%*s}\n", 2 * t->depth, "");
}

static void leaf(rig_text *t, double x, double y, double z, const double *rotation)
{
    open_joint(t, "End", "Site", x, y, z, rotation);
    close_joint(t);
}

static void arm(rig_text *t, double sign)
{
    const rig_options *o = t->options;
    const double *r = sign > 0 ? o->arm_rotation_left : o->arm_rotation_right;
    const char *side = o->unsided ? "" : sign > 0 ? "Left" : "Right";
    char name[64];
    snprintf(name, sizeof name, "%sShoulder", side);
    open_joint(t, "JOINT", name, 4 * sign, 8, 0, NULL);
    snprintf(name, sizeof name, "%sArm", side);
    open_joint(t, "JOINT", name, 12 * sign, 0, 0, NULL);
    snprintf(name, sizeof name, "%sForeArm", side);
    open_joint(t, "JOINT", name, 26 * sign, 0, 0, r);
    snprintf(name, sizeof name, "%sHand", side);
    open_joint(t, "JOINT", name, 24 * sign, 0, 0, r);
    leaf(t, 9 * sign, 0, 0, r);
    close_joint(t);
    close_joint(t);
    close_joint(t);
    close_joint(t);
}

static void leg(rig_text *t, double sign)
{
    const char *side = t->options->unsided ? "" : sign > 0 ? "Left" : "Right";
    char name[64];
    snprintf(name, sizeof name, "%sUpLeg", side);
    open_joint(t, "JOINT", name, 9 * sign, -6, 0, NULL);
    snprintf(name, sizeof name, "%sLeg", side);
    open_joint(t, "JOINT", name, 0, -42, 0, NULL);
    snprintf(name, sizeof name, "%sFoot", side);
    open_joint(t, "JOINT", name, 0, -41, 0, NULL);
    snprintf(name, sizeof name, "%sToeBase", side);
    open_joint(t, "JOINT", name, 0, -7, 12, NULL);
    leaf(t, 0, 0, 6, NULL);
    close_joint(t);
    close_joint(t);
    close_joint(t);
    close_joint(t);
}

/* The rig as BVH text, one MOTION row of zeros; the caller frees. */
static bvh_clip *make_rig(const rig_options *options)
{
    rig_text t = {malloc(4096), 0, 4096, options, 0, 0};
    assert_non_null(t.text);
    emit(&t, "HIERARCHY\n");
    if (options->root_above_hips)
        open_joint(&t, "ROOT", "Root", 0, 0, 0, NULL);
    open_joint(&t, options->root_above_hips ? "JOINT" : "ROOT", "Hips", 0, 95, 0, NULL);
    open_joint(&t, "JOINT", "Spine", 0, 10, 0, NULL);
    open_joint(&t, "JOINT", "Chest", 0, 12, 0, NULL);
    open_joint(&t, "JOINT", "Neck", 0, 22, 0, NULL);
    open_joint(&t, "JOINT", "Head", 0, 8, 0, NULL);
    leaf(&t, 0, 16, 0, NULL);
    close_joint(&t);
    close_joint(&t);
    arm(&t, 1.0);
    arm(&t, -1.0);
    close_joint(&t);
    close_joint(&t);
    leg(&t, 1.0);
    leg(&t, -1.0);
    close_joint(&t);
    if (options->root_above_hips) {
        /* a root's own CHANNELS line is 6, the Hips below it 3 */
        close_joint(&t);
    }
    int channels = 3 * t.joints + 3;
    emit(&t, "MOTION\nFrames: 1\nFrame Time: 0.0333333\n");
    for (int c = 0; c < channels; c++)
        emit(&t, c ? " 0" : "0");
    emit(&t, "\n");
    bvh_clip *clip = support_parse_text(t.text);
    free(t.text);
    return clip;
}

static void build(const bvh_clip *clip, humanoid_map *map, humanoid_rest *rest)
{
    bvhd_error err = {0};
    int rc = humanoid_map_build(clip, NULL, 0, map, &err);
    if (rc)
        fail_msg("humanoid_map_build: %d %s", rc, err.message);
    assert_true(map->humanoid);
    rc = humanoid_rest_build(clip, map, NULL, rest, &err);
    if (rc)
        fail_msg("humanoid_rest_build: %d %s", rc, err.message);
}

static void random_pose(const bvh_clip *clip, uint64_t *seed, double max_angle_deg, double *local)
{
    for (int j = 0; j < clip->joint_count; j++) {
        double axis[3] = {support_random_range(seed, -1, 1), support_random_range(seed, -1, 1),
                          support_random_range(seed, -1, 1)};
        double n = vec3_length(axis);
        if (n < 1e-3) {
            vec3_set(axis, 0, 1, 0);
            n = 1.0;
        }
        vec3_scale(axis, axis, 1.0 / n);
        quat_from_axis_angle(local + 4 * j, axis,
                             support_random_range(seed, -max_angle_deg, max_angle_deg) * BVHD_DEG_TO_RAD);
    }
}

/* ---- names -------------------------------------------------------------------------- */

static void test_names(void **state)
{
    (void)state;
    static const struct { const char *joint, *bone; } cases[] = {
        {"LeftUpLeg", "leftUpperLeg"}, {"LHipJoint", NULL}, {"UpperArm_L", "leftUpperArm"},
        {"mixamorig:LeftArm", "leftUpperArm"}, {"Beta:RightForeArm", "rightLowerArm"},
        {"lShoulder", "leftShoulder"}, {"lTorso_Clavicle", "leftShoulder"},
        {"rToeJoint", "rightToes"}, {"torso_head", "head"}, {"RootJoint", NULL},
        {"joint_Root", NULL}, {"LeftHand_End", NULL}, {"HeadTop_End", NULL},
        {"RightForeArmEnd", NULL}, {"mixamorig:LeftHandThumb1", "leftThumbMetacarpal"},
        {"LeftHandThumb4", NULL}, {"RightHandPinky3", "rightLittleDistal"},
        {"LeftHandIndex1", "leftIndexProximal"}, {"LThumb", "leftThumbMetacarpal"},
        {"LeftFingerBase", NULL}, {"Spine1", "chest"}, {"Spine2", "upperChest"},
        {"Beta:Hips", "hips"}, {"hand.R", "rightHand"}, {"upper_arm.L", "leftUpperArm"},
        {"thigh_r", "rightUpperLeg"}, {"LeftEye", "leftEye"}, {"Ab", "spine"},
        {"Foot_R", "rightFoot"}, {"rKnee", "rightLowerLeg"}, {"LeftCollar", "leftShoulder"},
        {"HandLeft", "leftHand"}, {"LowerBack", NULL}, {"Neck1", NULL},
        {"index_02_l", "leftIndexIntermediate"}, {"UpLeg", NULL}, /* no side: structure decides */
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        int got = humanoid_bone_from_name(cases[i].joint);
        int want = cases[i].bone ? bone(cases[i].bone) : -1;
        if (got != want)
            fail_msg("'%s' -> %s, expected %s", cases[i].joint,
                     got >= 0 ? humanoid_bone_get(got)->name : "none",
                     cases[i].bone ? cases[i].bone : "none");
    }
    char stem[32], last[32];
    assert_int_equal(humanoid_name_parse("mixamorig:LeftHandIndex1", stem, last, sizeof stem),
                     HUMANOID_LEFT);
    assert_string_equal(stem, "handindex1");
    assert_string_equal(last, "index1");
    assert_int_equal(humanoid_name_parse("Shoulder_L", stem, last, sizeof stem), HUMANOID_LEFT);
    assert_string_equal(stem, "shoulder");
    assert_int_equal(humanoid_name_parse("LHipJoint", stem, NULL, sizeof stem), HUMANOID_LEFT);
    assert_string_equal(stem, "hipjoint");
    assert_int_equal(humanoid_name_parse("LowerArm_L", stem, NULL, sizeof stem), HUMANOID_LEFT);
    assert_string_equal(stem, "lowerarm");
    assert_int_equal(humanoid_name_parse("RootJoint", stem, NULL, sizeof stem), HUMANOID_CENTER);
    assert_string_equal(stem, "rootjoint");
}

static void test_bone_table(void **state)
{
    (void)state;
    int required = 0;
    for (int b = 0; b < HUMANOID_BONE_COUNT; b++) {
        const humanoid_bone_info *info = humanoid_bone_get(b);
        assert_non_null(info);
        assert_true(info->parent < b); /* parents come first */
        assert_int_equal(humanoid_bone_find(info->name), b);
        required += info->required;
    }
    assert_int_equal(HUMANOID_BONE_COUNT, 55);
    assert_int_equal(required, 15);
    assert_null(humanoid_bone_get(HUMANOID_BONE_COUNT));
    assert_int_equal(humanoid_bone_closest("leftUperArm"), bone("leftUpperArm"));
}

/* ---- synthetic rigs ------------------------------------------------------------------ */

static void test_tpose_rig_normalises_to_identity(void **state)
{
    (void)state;
    rig_options o = rig_default();
    bvh_clip *clip = make_rig(&o);
    humanoid_map map;
    humanoid_rest rest;
    build(clip, &map, &rest);
    assert_int_equal(map.mapped_count, 21);
    for (int b = 0; b < HUMANOID_BONE_COUNT; b++)
        assert_true(map.joint[b] < 0 || map.why[b] == HUMANOID_WHY_NAME);
    double identity[4] = {0, 0, 0, 1};
    assert_true(quat_angle_deg(rest.facing, identity) < 1e-9);
    double *scratch = malloc(sizeof(double) * 4 * (size_t)clip->joint_count);
    double normalised[HUMANOID_BONE_COUNT * 4];
    support_locals locals = support_clip_locals(clip);
    humanoid_normalise(clip, &map, &rest, locals.rotations, normalised, scratch);
    for (int b = 0; b < HUMANOID_BONE_COUNT; b++)
        if (quat_angle_deg(normalised + 4 * b, identity) > 1e-9)
            fail_msg("%s: %g degrees from identity", humanoid_bone_get(b)->name,
                     quat_angle_deg(normalised + 4 * b, identity));
    free(scratch);
    support_locals_free(&locals);
    bvh_clip_free(clip);
}

static void test_apose_gives_back_the_arm_rotation(void **state)
{
    (void)state;
    rig_options o = rig_default();
    double z[3] = {0, 0, 1};
    quat_from_axis_angle(o.arm_rotation_left, z, -40.0 * BVHD_DEG_TO_RAD);  /* left arm down */
    quat_from_axis_angle(o.arm_rotation_right, z, 35.0 * BVHD_DEG_TO_RAD);  /* right arm down */
    bvh_clip *clip = make_rig(&o);
    humanoid_map map;
    humanoid_rest rest;
    build(clip, &map, &rest);
    double *scratch = malloc(sizeof(double) * 4 * (size_t)clip->joint_count);
    double normalised[HUMANOID_BONE_COUNT * 4];
    support_locals locals = support_clip_locals(clip);
    humanoid_normalise(clip, &map, &rest, locals.rotations, normalised, scratch);
    double identity[4] = {0, 0, 0, 1};
    for (int b = 0; b < HUMANOID_BONE_COUNT; b++) {
        const double *want = b == HUMANOID_LEFT_UPPER_ARM    ? o.arm_rotation_left
                             : b == HUMANOID_RIGHT_UPPER_ARM ? o.arm_rotation_right
                                                             : identity;
        if (quat_angle_deg(normalised + 4 * b, want) > 1e-9)
            fail_msg("%s: %g degrees off", humanoid_bone_get(b)->name,
                     quat_angle_deg(normalised + 4 * b, want));
    }
    /* and back: the T-pose (all identity) puts the A-pose rig's arms along ±X */
    double tpose[HUMANOID_BONE_COUNT * 4];
    for (int b = 0; b < HUMANOID_BONE_COUNT; b++)
        quat_identity(tpose + 4 * b);
    double *local = malloc(sizeof(double) * 4 * (size_t)clip->joint_count);
    double *positions = malloc(sizeof(double) * 3 * (size_t)clip->joint_count);
    humanoid_denormalise(clip, &map, &rest, tpose, NULL, local, scratch);
    fk_pose(clip, local, locals.translations, positions, scratch);
    double d[3];
    vec3_sub(d, positions + 3 * map.joint[HUMANOID_LEFT_HAND], positions + 3 * map.joint[HUMANOID_LEFT_UPPER_ARM]);
    double x[3] = {1, 0, 0};
    assert_true(vec_angle_deg(d, x) < 1e-9);
    free(positions);
    free(local);
    free(scratch);
    support_locals_free(&locals);
    bvh_clip_free(clip);
}

static void test_turned_rig_gives_the_same_normalised_pose(void **state)
{
    (void)state;
    rig_options o = rig_default();
    bvh_clip *straight = make_rig(&o);
    double y[3] = {0, 1, 0};
    quat_from_axis_angle(o.whole, y, 90.0 * BVHD_DEG_TO_RAD); /* +Z -> +X: faces +X */
    bvh_clip *turned = make_rig(&o);
    humanoid_map map_a, map_b;
    humanoid_rest rest_a, rest_b;
    build(straight, &map_a, &rest_a);
    build(turned, &map_b, &rest_b);
    int n = straight->joint_count;
    double *pose_a = malloc(sizeof(double) * 4 * (size_t)n);
    double *pose_b = malloc(sizeof(double) * 4 * (size_t)n);
    double *scratch = malloc(sizeof(double) * 4 * (size_t)n);
    uint64_t seed = 0x5eed1234u;
    double inverse_whole[4];
    quat_conjugate(inverse_whole, o.whole);
    for (int trial = 0; trial < 20; trial++) {
        random_pose(straight, &seed, 120.0, pose_a);
        for (int j = 0; j < n; j++) { /* the same motion seen in the turned world */
            double t[4];
            quat_mul(t, o.whole, pose_a + 4 * j);
            quat_mul(pose_b + 4 * j, t, inverse_whole);
        }
        double na[HUMANOID_BONE_COUNT * 4], nb[HUMANOID_BONE_COUNT * 4];
        humanoid_normalise(straight, &map_a, &rest_a, pose_a, na, scratch);
        humanoid_normalise(turned, &map_b, &rest_b, pose_b, nb, scratch);
        for (int b = 0; b < HUMANOID_BONE_COUNT; b++)
            if (quat_angle_deg(na + 4 * b, nb + 4 * b) > 1e-9)
                fail_msg("trial %d, %s: %g degrees apart", trial, humanoid_bone_get(b)->name,
                         quat_angle_deg(na + 4 * b, nb + 4 * b));
    }
    free(pose_a);
    free(pose_b);
    free(scratch);
    bvh_clip_free(straight);
    bvh_clip_free(turned);
}

static void test_root_above_the_hips(void **state)
{
    (void)state;
    rig_options o = rig_default();
    o.root_above_hips = true;
    bvh_clip *clip = make_rig(&o);
    humanoid_map map;
    humanoid_rest rest;
    build(clip, &map, &rest);
    assert_string_equal(mapped_name(clip, &map, "hips"), "Hips");
    assert_int_equal(humanoid_map_bone_of(&map, 0), -1); /* Root is no bone */
    int n = clip->joint_count;
    double *pose = malloc(sizeof(double) * 4 * (size_t)n);
    double *back = malloc(sizeof(double) * 4 * (size_t)n);
    double *scratch = malloc(sizeof(double) * 4 * (size_t)n);
    uint64_t seed = 77;
    random_pose(clip, &seed, 90.0, pose);
    double normalised[HUMANOID_BONE_COUNT * 4];
    humanoid_normalise(clip, &map, &rest, pose, normalised, scratch);
    /* the root's turn is absorbed into the hips: N_hips = R_root · R_hips */
    double want[4];
    quat_mul(want, pose + 0, pose + 4 * map.joint[HUMANOID_HIPS]);
    assert_true(quat_angle_deg(normalised + 4 * HUMANOID_HIPS, want) < 1e-9);
    /* onto the rig with its root at rest: the hips carry the root's turn */
    humanoid_denormalise(clip, &map, &rest, normalised, NULL, back, scratch);
    double identity[4] = {0, 0, 0, 1};
    assert_true(quat_angle_deg(back + 0, identity) < 1e-12);
    assert_true(quat_angle_deg(back + 4 * map.joint[HUMANOID_HIPS], want) < 1e-9);
    free(pose);
    free(back);
    free(scratch);
    bvh_clip_free(clip);
}

static void test_unsided_limbs_by_geometry(void **state)
{
    (void)state;
    rig_options o = rig_default();
    o.unsided = true;
    bvh_clip *clip = make_rig(&o);
    humanoid_map map;
    bvhd_error err = {0};
    assert_int_equal(humanoid_map_build(clip, NULL, 0, &map, &err), 0);
    assert_true(map.humanoid);
    /* the first leg written is at +X: on a rig facing +Z (toes), that is the left */
    int left_leg = map.joint[HUMANOID_LEFT_UPPER_LEG];
    assert_true(left_leg >= 0);
    assert_true(clip->joints[left_leg].offset[0] > 0);
    assert_int_equal(map.why[HUMANOID_LEFT_UPPER_LEG], HUMANOID_WHY_STRUCTURE);
    assert_true(clip->joints[map.joint[HUMANOID_LEFT_SHOULDER]].offset[0] > 0);
    assert_true(clip->joints[map.joint[HUMANOID_RIGHT_HAND]].offset[0] < 0);
    bvh_clip_free(clip);
}

static void test_overrides(void **state)
{
    (void)state;
    rig_options o = rig_default();
    bvh_clip *clip = make_rig(&o);
    humanoid_map map;
    bvhd_error err = {0};
    humanoid_override fix[] = {{"leftToes", "LeftFoot"}, {"leftFoot", "LeftLeg"}};
    assert_int_equal(humanoid_map_build(clip, fix, 2, &map, &err), 0);
    assert_string_equal(mapped_name(clip, &map, "leftToes"), "LeftFoot");
    assert_int_equal(map.why[HUMANOID_LEFT_TOES], HUMANOID_WHY_OVERRIDE);
    humanoid_override bad_bone[] = {{"leftUperArm", "LeftArm"}};
    assert_int_equal(humanoid_map_build(clip, bad_bone, 1, &map, &err), BVHD_E_NOT_FOUND);
    assert_string_equal(err.message, "unknown humanoid bone 'leftUperArm'; did you mean 'leftUpperArm'?");
    memset(&err, 0, sizeof err);
    humanoid_override bad_joint[] = {{"leftUpperArm", "LeftArmm"}};
    assert_int_equal(humanoid_map_build(clip, bad_joint, 1, &map, &err), BVHD_E_NOT_FOUND);
    assert_string_equal(err.message, "leftUpperArm: unknown joint 'LeftArmm'; did you mean 'LeftArm'?");
    memset(&err, 0, sizeof err);
    humanoid_override twice[] = {{"leftUpperArm", "LeftArm"}, {"rightUpperArm", "LeftArm"}};
    assert_int_equal(humanoid_map_build(clip, twice, 2, &map, &err), BVHD_E_ARGUMENT);
    bvh_clip_free(clip);
}

/* ---- the corpus ------------------------------------------------------------------------ */

/* Files that are not humanoid, and why (checked: they must not map). */
static const struct { const char *file, *reason; } not_humanoid[] = {
    {"fairmotion_sinusoidal.bvh", "a 4-joint synthetic chain (base/child1..3), no body"},
    {"pybvh_full_precision_frame_time.bvh", "a parser fixture: Hips and Head only"},
    {"pybvh_rotation_first_root.bvh", "a parser fixture: Hips, Spine, Head and one LeftLeg"},
};

static const char *not_humanoid_reason(const char *file)
{
    for (size_t i = 0; i < sizeof not_humanoid / sizeof not_humanoid[0]; i++)
        if (strcmp(not_humanoid[i].file, file) == 0)
            return not_humanoid[i].reason;
    return NULL;
}

typedef struct {
    int humanoid_files;
    double worst_arm_deg, worst_leg_deg, worst_facing_deg, worst_feet_deg, worst_roundtrip;
} corpus_stats;

static void canonical(const humanoid_rest *rest, const double *positions, int from, int to,
                      double out[3])
{
    double d[3];
    vec3_sub(d, positions + 3 * to, positions + 3 * from);
    quat_rotate(out, rest->facing, d);
}

static int check_corpus_clip(const bvh_clip *clip, const char *name, void *context)
{
    corpus_stats *stats = context;
    humanoid_map map;
    bvhd_error err = {0};
    if (humanoid_map_build(clip, NULL, 0, &map, &err)) {
        print_error("%s: %s\n", name, err.message);
        return 1;
    }
    const char *reason = not_humanoid_reason(name);
    if (reason) {
        print_message("  %-44s not humanoid (%d required missing): %s\n", name,
                      map.missing_required_count, reason);
        return map.humanoid ? 1 : 0;
    }
    if (!map.humanoid) {
        print_error("%s: %d required bones missing\n", name, map.missing_required_count);
        return 1;
    }
    stats->humanoid_files++;
    humanoid_rest rest;
    if (humanoid_rest_build(clip, &map, NULL, &rest, &err)) {
        print_error("%s: %s\n", name, err.message);
        return 1;
    }
    int n = clip->joint_count;
    double *local = malloc(sizeof(double) * 4 * (size_t)n);
    double *back = malloc(sizeof(double) * 4 * (size_t)n);
    double *scratch = malloc(sizeof(double) * 4 * (size_t)n);
    double *translations = malloc(sizeof(double) * 3 * (size_t)n);
    double *positions = malloc(sizeof(double) * 3 * (size_t)n);
    assert_true(local && back && scratch && translations && positions);
    /* the normalised T-pose on this rig, in canonical world */
    double tpose[HUMANOID_BONE_COUNT * 4];
    for (int b = 0; b < HUMANOID_BONE_COUNT; b++)
        quat_identity(tpose + 4 * b);
    humanoid_denormalise(clip, &map, &rest, tpose, NULL, local, scratch);
    for (int j = 0; j < n; j++)
        vec3_copy(translations + 3 * j, clip->joints[j].offset);
    fk_pose(clip, local, translations, positions, scratch);
    double arm = 0, legs = 0, facing = 0, feet = 0, d[3];
    static const double X[3] = {1, 0, 0}, NX[3] = {-1, 0, 0}, DOWN[3] = {0, -1, 0},
                        UP[3] = {0, 1, 0}, FWD[3] = {0, 0, 1};
    canonical(&rest, positions, map.joint[HUMANOID_LEFT_UPPER_ARM], map.joint[HUMANOID_LEFT_LOWER_ARM], d);
    arm = fmax(arm, vec_angle_deg(d, X));
    canonical(&rest, positions, map.joint[HUMANOID_RIGHT_UPPER_ARM], map.joint[HUMANOID_RIGHT_LOWER_ARM], d);
    arm = fmax(arm, vec_angle_deg(d, NX));
    canonical(&rest, positions, map.joint[HUMANOID_LEFT_LOWER_ARM], map.joint[HUMANOID_LEFT_HAND], d);
    arm = fmax(arm, vec_angle_deg(d, X));
    canonical(&rest, positions, map.joint[HUMANOID_RIGHT_LOWER_ARM], map.joint[HUMANOID_RIGHT_HAND], d);
    arm = fmax(arm, vec_angle_deg(d, NX));
    const int leg_pairs[4][2] = {{HUMANOID_LEFT_UPPER_LEG, HUMANOID_LEFT_LOWER_LEG},
                                 {HUMANOID_LEFT_LOWER_LEG, HUMANOID_LEFT_FOOT},
                                 {HUMANOID_RIGHT_UPPER_LEG, HUMANOID_RIGHT_LOWER_LEG},
                                 {HUMANOID_RIGHT_LOWER_LEG, HUMANOID_RIGHT_FOOT}};
    for (int k = 0; k < 4; k++) {
        canonical(&rest, positions, map.joint[leg_pairs[k][0]], map.joint[leg_pairs[k][1]], d);
        legs = fmax(legs, vec_angle_deg(d, DOWN));
    }
    /* facing: lateral from the upper legs, up from the hips to the head */
    double lateral[3], up[3], forward[3];
    canonical(&rest, positions, map.joint[HUMANOID_RIGHT_UPPER_LEG], map.joint[HUMANOID_LEFT_UPPER_LEG], lateral);
    canonical(&rest, positions, map.joint[HUMANOID_HIPS], map.joint[HUMANOID_HEAD], up);
    lateral[1] = 0.0;
    vec3_cross(forward, lateral, up);
    facing = fmax(vec_angle_deg(forward, FWD), vec_angle_deg(up, UP));
    for (int side = 0; side < 2; side++) {
        int foot = side ? HUMANOID_RIGHT_FOOT : HUMANOID_LEFT_FOOT;
        int toes = side ? HUMANOID_RIGHT_TOES : HUMANOID_LEFT_TOES;
        if (map.joint[toes] < 0)
            continue;
        canonical(&rest, positions, map.joint[foot], map.joint[toes], d);
        d[1] = 0.0;
        if (vec3_length(d) > 0)
            feet = fmax(feet, vec_angle_deg(d, FWD));
    }
    /* every frame to normalised and back */
    double roundtrip = 0.0;
    double normalised[HUMANOID_BONE_COUNT * 4];
    for (int f = 0; f < clip->frame_count; f++) {
        double *frame = local;
        assert_int_equal(bvh_clip_frame_pose(clip, f, frame, translations), 0);
        humanoid_normalise(clip, &map, &rest, frame, normalised, scratch);
        humanoid_denormalise(clip, &map, &rest, normalised, frame, back, scratch);
        for (int k = 0; k < 4 * n; k++)
            roundtrip = fmax(roundtrip, fabs(back[k] - frame[k]));
    }
    print_message("  %-44s %2d bones; T-pose arms %.2g deg, legs %.2g deg, facing %.2g deg, "
                  "feet %.2g deg; round trip %.2g over %d frames\n",
                  name, map.mapped_count, arm, legs, facing, feet, roundtrip, clip->frame_count);
    stats->worst_arm_deg = fmax(stats->worst_arm_deg, arm);
    stats->worst_leg_deg = fmax(stats->worst_leg_deg, legs);
    stats->worst_facing_deg = fmax(stats->worst_facing_deg, facing);
    stats->worst_feet_deg = fmax(stats->worst_feet_deg, feet);
    stats->worst_roundtrip = fmax(stats->worst_roundtrip, roundtrip);
    int failures = 0;
    if (arm > 3.0 || legs > 3.0 || facing > 5.0 || feet > 3.0 || !(roundtrip <= 1e-9)) {
        print_error("%s: outside the bounds\n", name);
        failures = 1;
    }
    free(local);
    free(back);
    free(scratch);
    free(translations);
    free(positions);
    return failures;
}

static void test_corpus_maps_and_normalises(void **state)
{
    (void)state;
    corpus_stats stats;
    memset(&stats, 0, sizeof stats);
    int failures = support_each_shared_clip(check_corpus_clip, &stats);
    if (failures < 0)
        skip();
    print_message("  %d humanoid files; worst: arms %.3g deg, legs %.3g deg, facing %.3g deg, "
                  "feet %.3g deg, round trip %.3g\n",
                  stats.humanoid_files, stats.worst_arm_deg, stats.worst_leg_deg,
                  stats.worst_facing_deg, stats.worst_feet_deg, stats.worst_roundtrip);
    assert_int_equal(failures, 0);
    assert_int_equal(stats.humanoid_files, 20);
}

static void expect(const char *file, const char *bone_name, const char *joint, humanoid_why why)
{
    bvh_clip *clip = support_load_shared(file);
    if (!clip)
        skip();
    humanoid_map map;
    assert_int_equal(humanoid_map_build(clip, NULL, 0, &map, NULL), 0);
    const char *got = mapped_name(clip, &map, bone_name);
    if (strcmp(got, joint) != 0 || (joint[0] != '(' && map.why[bone(bone_name)] != why))
        fail_msg("%s: %s is '%s' (%s), expected '%s' (%s)", file, bone_name, got,
                 humanoid_why_name(map.why[bone(bone_name)]), joint, humanoid_why_name(why));
    bvh_clip_free(clip);
}

static void test_known_corpus_mappings(void **state)
{
    (void)state;
    if (!support_shared_dir())
        skip();
    expect("cmu_cgspeed_01_01.bvh", "leftUpperLeg", "LeftUpLeg", HUMANOID_WHY_NAME);
    expect("cmu_cgspeed_01_01.bvh", "hips", "Hips", HUMANOID_WHY_NAME);
    bvh_clip *cmu = support_load_shared("cmu_cgspeed_01_01.bvh");
    humanoid_map map;
    assert_int_equal(humanoid_map_build(cmu, NULL, 0, &map, NULL), 0);
    assert_int_equal(humanoid_map_bone_of(&map, bvh_find_joint(cmu, "LHipJoint")), -1);
    bvh_clip_free(cmu);
    expect("bandainamco1_walk_normal_001.bvh", "leftUpperArm", "UpperArm_L", HUMANOID_WHY_NAME);
    expect("bandainamco1_walk_normal_001.bvh", "hips", "Hips", HUMANOID_WHY_NAME);
    /* the course rig: lTorso_Clavicle is the clavicle, so lShoulder (its
     * child, whose child is lElbow) turns the upper arm */
    expect("comp3360_2024_motion_walking.bvh", "leftShoulder", "lTorso_Clavicle", HUMANOID_WHY_NAME);
    expect("comp3360_2024_motion_walking.bvh", "leftUpperArm", "lShoulder", HUMANOID_WHY_STRUCTURE);
    expect("comp3360_2024_motion_walking.bvh", "hips", "RootJoint", HUMANOID_WHY_STRUCTURE);
    expect("comp3360_2024_motion_walking.bvh", "spine", "pelvis_lowerback", HUMANOID_WHY_STRUCTURE);
    expect("comp3360_2024_motion_walking.bvh", "head", "torso_head", HUMANOID_WHY_NAME);
    expect("games105_labs_motion_mixamo.bvh", "leftUpperArm", "mixamorig:LeftArm", HUMANOID_WHY_NAME);
    expect("assimp_boxing_toes.bvh", "leftUpperArm", "LeftShoulder", HUMANOID_WHY_STRUCTURE);
    expect("bvhpython20tab_test_mocapbank.bvh", "spine", "Chest", HUMANOID_WHY_STRUCTURE);
    expect("alinen_bvhpython_t-pose.bvh", "leftThumbMetacarpal", "Beta:LeftHandThumb1", HUMANOID_WHY_NAME);
    expect("pybvh_bvh_example.bvh", "rightUpperArm", "RightArm", HUMANOID_WHY_NAME);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_names),
        cmocka_unit_test(test_bone_table),
        cmocka_unit_test(test_tpose_rig_normalises_to_identity),
        cmocka_unit_test(test_apose_gives_back_the_arm_rotation),
        cmocka_unit_test(test_turned_rig_gives_the_same_normalised_pose),
        cmocka_unit_test(test_root_above_the_hips),
        cmocka_unit_test(test_unsided_limbs_by_geometry),
        cmocka_unit_test(test_overrides),
        cmocka_unit_test(test_corpus_maps_and_normalises),
        cmocka_unit_test(test_known_corpus_mappings),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}

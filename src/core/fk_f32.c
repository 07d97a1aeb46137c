/* fk_f32.c - whole-clip FK with float32 results (fk.h: fk_frames_f32).
 *
 * For outputs that are float32 anyway (the f32 dump, binary frames). The
 * vector paths compute in float32 with FMA, 8 frames per AVX2 vector or 16
 * per AVX-512 vector (fk_f32_kernel.h, chosen at run time); the scalar path
 * is fk_frame's double arithmetic rounded to float32 at the end. Float32
 * keeps positions within a few 1e-7 of the skeleton's height of the double
 * path; the accuracy bar (1e-5 x height against the scipy oracle) is tested
 * on every frame of the shared clips (test_fk.c, fk_oracle.test.mjs).
 */
#include <stdint.h>
#include <string.h>

#include "clip_local.h"
#include "fk.h"
#include "fk_block.h"
#include "quat.h"

/* The polynomial's range: |angle| below this many degrees (float32 holds
 * such an angle to 6e-5 degree); other lanes take the scalar path. */
#define FK_F32_ANGLE_LIMIT 1440.0f
/* 1.5 · 2^23: x + M rounds x to an integer in the low mantissa bits. */
#define FK_F32_ROUND_MAGIC 12582912.0f
#define FK_F32_HALF_DEG_TO_RAD ((float)(3.14159265358979323846 / 360.0))
/* sin x = x + x^3 (S3 + x^2 (S5 + x^2 (S7 + x^2 S9))), cos x = 1 - x^2/2 +
 * x^4 (C4 + x^2 (C6 + x^2 (C8 + x^2 C10))) on |x| <= pi/2: least-squares fits
 * reweighted toward the minimax error (in float32, the absolute error of
 * either is 1.2e-7, about float32's rounding at 1). */
#define FK_F32_S3 (-0.16666659712791443f)
#define FK_F32_S5 0.00833306647837162f
#define FK_F32_S7 (-0.00019809602235909551f)
#define FK_F32_S9 2.6057791728817392e-06f
#define FK_F32_C4 0.041666656732559204f
#define FK_F32_C6 (-0.0013888569083064795f)
#define FK_F32_C8 2.476930239936337e-05f
#define FK_F32_C10 (-2.619379131374444e-07f)
enum {
    FK_F32_MAX_CHANNELS = 768, /* more: the scalar path */
    FK_F32_MAX_JOINTS = 512    /* more: the scalar path */
};

/* What the vector block needs of a joint, made once per call (fk_f32_plan):
 * no channel decoding or parent search per block. */
typedef struct {
    float offset[3];
    short position[3]; /* lanes row of the channel that replaces offset[a], or -1 */
    short rotation[BVH_MAX_JOINT_CHANNELS]; /* lanes rows of the rotation channels, in order */
    unsigned char axis[BVH_MAX_JOINT_CHANNELS]; /* their axes: 0 x, 1 y, 2 z */
    unsigned char rotations;
    unsigned char order; /* three rotations: 9 axis[0] + 3 axis[1] + axis[2]; else 27 */
    unsigned char depth; /* slot on the depth stack; the parent's is depth - 1 */
    unsigned char from_previous; /* the parent is the previous joint (its state is at hand) */
    unsigned char saved; /* a child other than the next joint reads this one's slot */
} fk_f32_joint;

/* fk_frame's arithmetic in double on a depth stack, rounded to float32 on
 * store: `count` frames first, first + step, ... (inside the clip), joints in
 * depth-first order of depth < FK_BLOCK_MAX_DEPTH. */
static void fk_f32_scalar(const bvh_clip *clip, int first, int count, int step,
                          float *positions, float *orientations)
{
    size_t joints = (size_t)clip->joint_count, channels = (size_t)clip->channel_count;
    double stack_q[FK_BLOCK_MAX_DEPTH][4], stack_p[FK_BLOCK_MAX_DEPTH][3];
    int path[FK_BLOCK_MAX_DEPTH];
    for (int k = 0; k < count; k++) {
        const double *row = clip->motion + ((size_t)first + (size_t)k * (size_t)step) * channels;
        float *out_p = positions + (size_t)k * joints * 3;
        float *out_q = orientations ? orientations + (size_t)k * joints * 4 : NULL;
        int top = -1;
        for (int j = 0; j < clip->joint_count; j++) {
            double r[4], l[3];
            clip_joint_local(&clip->joints[j], row, r, l);
            int parent = clip->joints[j].parent;
            while (top >= 0 && path[top] != parent)
                top--;
            top++;
            path[top] = j;
            double *p = stack_p[top], *q = stack_q[top];
            if (parent < 0) {
                vec3_copy(p, l);
                quat_copy(q, r);
            } else {
                double rotated[3];
                quat_rotate(rotated, stack_q[top - 1], l);
                vec3_add(p, stack_p[top - 1], rotated);
                quat_mul(q, stack_q[top - 1], r);
            }
            for (int a = 0; a < 3; a++)
                out_p[3 * j + a] = (float)p[a];
            if (out_q)
                for (int a = 0; a < 4; a++)
                    out_q[4 * j + a] = (float)q[a];
        }
    }
}

/* The block's plan of every joint (joints in depth-first order, depth below
 * FK_BLOCK_MAX_DEPTH: fk_block_max_depth has checked). */
static void fk_f32_plan(const bvh_clip *clip, fk_f32_joint *plan)
{
    for (int j = 0; j < clip->joint_count; j++) {
        const bvh_joint *joint = &clip->joints[j];
        fk_f32_joint *out = &plan[j];
        out->rotations = 0;
        out->saved = 0;
        out->from_previous = joint->parent >= 0 && joint->parent == j - 1;
        if (joint->parent >= 0 && !out->from_previous)
            plan[joint->parent].saved = 1;
        out->depth = joint->parent < 0 ? 0 : (unsigned char)(plan[joint->parent].depth + 1);
        for (int a = 0; a < 3; a++) {
            out->offset[a] = (float)joint->offset[a];
            out->position[a] = -1;
        }
        for (int c = 0; c < joint->channel_count; c++) {
            int channel = joint->channels[c];
            short row = (short)(joint->channel_base + c);
            if (channel < BVH_XROTATION) {
                out->position[channel] = row;
            } else {
                out->rotation[out->rotations] = row;
                out->axis[out->rotations] = (unsigned char)(channel - BVH_XROTATION);
                out->rotations++;
            }
        }
        out->order = out->rotations == 3
                         ? (unsigned char)(out->axis[0] * 9 + out->axis[1] * 3 + out->axis[2])
                         : 27;
    }
}

#if defined(__x86_64__) && defined(__GNUC__)

#include <immintrin.h>

/* The AVX-512 path's half-angle sin and cos (fk_f32_kernel.h): sin(d/2)
 * = d (T1 + d^2 (T3 + d^2 T5)), cos(d/2) = 1 + d^2 (T2 + d^2 T4) for d in
 * degrees, |d| <= 11.25 (Taylor terms of x = d pi / 360), and the sin and
 * cos of 11.25 i degrees for i = 0..31 (from double sin and cos of 0-78.75
 * degrees rounded to float32, the other quadrants by symmetry). */
#define FK_F32_T1 0.008726646259971648f
#define FK_F32_T3 (-1.1076201946266225e-07f)
#define FK_F32_T5 4.2175050723851717e-13f
#define FK_F32_T2 (-3.807717747333857e-05f)
#define FK_F32_T4 2.4164524072268705e-10f
static const float fk_f32_half_sin[32] __attribute__((aligned(64))) = {
    0.0f, 0x1.8f8b84p-3f, 0x1.87de2ap-2f, 0x1.1c73b4p-1f,
    0x1.6a09e6p-1f, 0x1.a9b662p-1f, 0x1.d906bcp-1f, 0x1.f6297cp-1f,
    0x1.000000p+0f, 0x1.f6297cp-1f, 0x1.d906bcp-1f, 0x1.a9b662p-1f,
    0x1.6a09e6p-1f, 0x1.1c73b4p-1f, 0x1.87de2ap-2f, 0x1.8f8b84p-3f,
    0.0f, -0x1.8f8b84p-3f, -0x1.87de2ap-2f, -0x1.1c73b4p-1f,
    -0x1.6a09e6p-1f, -0x1.a9b662p-1f, -0x1.d906bcp-1f, -0x1.f6297cp-1f,
    -0x1.000000p+0f, -0x1.f6297cp-1f, -0x1.d906bcp-1f, -0x1.a9b662p-1f,
    -0x1.6a09e6p-1f, -0x1.1c73b4p-1f, -0x1.87de2ap-2f, -0x1.8f8b84p-3f};
static const float fk_f32_half_cos[32] __attribute__((aligned(64))) = {
    0x1.000000p+0f, 0x1.f6297cp-1f, 0x1.d906bcp-1f, 0x1.a9b662p-1f,
    0x1.6a09e6p-1f, 0x1.1c73b4p-1f, 0x1.87de2ap-2f, 0x1.8f8b84p-3f,
    0.0f, -0x1.8f8b84p-3f, -0x1.87de2ap-2f, -0x1.1c73b4p-1f,
    -0x1.6a09e6p-1f, -0x1.a9b662p-1f, -0x1.d906bcp-1f, -0x1.f6297cp-1f,
    -0x1.000000p+0f, -0x1.f6297cp-1f, -0x1.d906bcp-1f, -0x1.a9b662p-1f,
    -0x1.6a09e6p-1f, -0x1.1c73b4p-1f, -0x1.87de2ap-2f, -0x1.8f8b84p-3f,
    0.0f, 0x1.8f8b84p-3f, 0x1.87de2ap-2f, 0x1.1c73b4p-1f,
    0x1.6a09e6p-1f, 0x1.a9b662p-1f, 0x1.d906bcp-1f, 0x1.f6297cp-1f};
/* (1 - (sin^2 + cos^2)) / 2 of the entries above, i mod 16 (period 8) */
static const float fk_f32_half_beta[16] __attribute__((aligned(64))) = {
    0.0f, 0x1.ef8118p-26f, 0x1.ea371cp-26f, 0x1.014becp-27f,
    0x1.26055cp-26f, 0x1.014becp-27f, 0x1.ea371cp-26f, 0x1.ef8118p-26f,
    0.0f, 0x1.ef8118p-26f, 0x1.ea371cp-26f, 0x1.014becp-27f,
    0x1.26055cp-26f, 0x1.014becp-27f, 0x1.ea371cp-26f, 0x1.ef8118p-26f};

#define KW 8
#define KTARGET __attribute__((target("avx2,fma,prfchw")))
#define KNAME(x) x##_avx2
#define KFMA(a, b, c) ((vf_avx2)_mm256_fmadd_ps((__m256)(a), (__m256)(b), (__m256)(c)))
#define KUNPACKLO(a, b) ((vf_avx2)_mm256_unpacklo_ps((__m256)(a), (__m256)(b)))
#define KUNPACKHI(a, b) ((vf_avx2)_mm256_unpackhi_ps((__m256)(a), (__m256)(b)))
#define KSHUFFLE(a, b, imm) ((vf_avx2)_mm256_shuffle_ps((__m256)(a), (__m256)(b), (imm)))
#include "fk_f32_kernel.h"
#undef KW
#undef KTARGET
#undef KNAME
#undef KFMA
#undef KUNPACKLO
#undef KUNPACKHI
#undef KSHUFFLE

#define KW 16
#define KTARGET __attribute__((target("avx512f,fma,prfchw")))
#define KNAME(x) x##_avx512
#define KFMA(a, b, c) ((vf_avx512)_mm512_fmadd_ps((__m512)(a), (__m512)(b), (__m512)(c)))
#define KUNPACKLO(a, b) ((vf_avx512)_mm512_unpacklo_ps((__m512)(a), (__m512)(b)))
#define KUNPACKHI(a, b) ((vf_avx512)_mm512_unpackhi_ps((__m512)(a), (__m512)(b)))
#define KSHUFFLE(a, b, imm) ((vf_avx512)_mm512_shuffle_ps((__m512)(a), (__m512)(b), (imm)))
#include "fk_f32_kernel.h"
#undef KW
#undef KTARGET
#undef KNAME
#undef KFMA
#undef KUNPACKLO
#undef KUNPACKHI
#undef KSHUFFLE

#endif

static int avx512_available(void)
{
    return fk_block_avx512_available();
}

static int f32_path_available(fk_path path)
{
    if (path == FK_PATH_AVX512)
        return avx512_available();
    return fk_path_available(path);
}

fk_path fk_path_auto_f32(void)
{
    if (avx512_available())
        return FK_PATH_AVX512;
    return fk_path_auto();
}

int fk_frames_f32_on(fk_path path, const bvh_clip *clip, int first, int end, int step,
                     float *positions, float *orientations)
{
    int depth = fk_block_max_depth(clip);
    if (depth < 0 || depth >= FK_BLOCK_MAX_DEPTH)
        return BVHD_E_ARGUMENT;
    int count = fk_range_count(clip, first, end, step);
    if (count <= 0)
        return count;
    if (path == FK_PATH_AUTO)
        path = fk_path_auto_f32();
    if (!f32_path_available(path) || clip->channel_count > FK_F32_MAX_CHANNELS ||
        clip->joint_count > FK_F32_MAX_JOINTS)
        path = FK_PATH_SCALAR;
    int done = 0;
#if defined(__x86_64__) && defined(__GNUC__)
    if (path == FK_PATH_AVX512 || path == FK_PATH_AVX2) {
        fk_f32_joint plan[FK_F32_MAX_JOINTS];
        fk_f32_plan(clip, plan);
        /* a range shorter than one AVX-512 block can still fill AVX2 ones */
        if (path == FK_PATH_AVX512 && count < 16 && f32_path_available(FK_PATH_AVX2))
            path = FK_PATH_AVX2;
        if (path == FK_PATH_AVX512 && count >= 16) {
            frames_avx512(clip, plan, first, count, step, positions, orientations);
            done = count;
        } else if (path == FK_PATH_AVX2 && count >= 8) {
            frames_avx2(clip, plan, first, count, step, positions, orientations);
            done = count;
        }
    }
#endif
    size_t joints = (size_t)clip->joint_count;
    if (done < count)
        fk_f32_scalar(clip, first + done * step, count - done, step,
                      positions + (size_t)done * joints * 3,
                      orientations ? orientations + (size_t)done * joints * 4 : NULL);
    return count;
}

int fk_frames_f32(const bvh_clip *clip, int first, int end, int step, float *positions,
                  float *orientations)
{
    return fk_frames_f32_on(FK_PATH_AUTO, clip, first, end, step, positions, orientations);
}

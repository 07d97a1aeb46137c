/* fk_block.c - whole-clip FK four frames at a time, AVX2 (see fk_block.h).
 *
 * Structure of arrays across frames: every value of the computation (a
 * channel's angle, a quaternion component, a position coordinate) is one
 * vector holding that value for four consecutive frames of the range, so a
 * joint's work is done once per four frames with no shuffles between
 * lanes. Per block of four frames, joints in file order:
 *
 *   1. each channel's values for the four frames are loaded into a vector;
 *      a rotation channel's half-angle sine and cosine come from the
 *      whole-degree table plus short polynomials (clip_local.h), and turn
 *      the local rotation; a position channel replaces an OFFSET component;
 *   2. Q_i = Q_parent · R_i and P_i = P_parent + Q_parent · L_i, the
 *      parent's state read from a stack indexed by depth (only the path
 *      from the root is live in a depth-first joint list);
 *   3. the four frames' results are transposed back to fk_frames' layout.
 *
 * Every lane performs the same IEEE operations in the same order as the
 * scalar code (clip_local.h, quat.h; no FMA contraction, which ISO C mode
 * leaves off), so results are bit-identical to fk_frame's. A lane whose
 * angle the fast path does not cover (|a| >= CLIP_ANGLE_LIMIT, NaN) makes
 * the block be redone by fk_frame.
 */
#include "fk_block.h"

#include <stdint.h>

#include "clip_local.h"
#include "fk.h"

int fk_block_max_depth(const bvh_clip *clip)
{
    int path[FK_BLOCK_MAX_DEPTH + 1];
    int top = -1, deepest = -1;
    for (int j = 0; j < clip->joint_count; j++) {
        int parent = clip->joints[j].parent;
        while (top >= 0 && path[top] != parent)
            top--;
        if (parent >= 0 && top < 0)
            return -1;
        top++;
        if (top > deepest)
            deepest = top;
        if (top >= FK_BLOCK_MAX_DEPTH)
            return top;
        path[top] = j;
    }
    return deepest;
}

#if defined(__x86_64__) && defined(__GNUC__)

#include <immintrin.h>

#define FK_AVX2 __attribute__((target("avx2,fma")))

int fk_block_avx2_available(void)
{
    return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
}

int fk_block_avx512_available(void)
{
    return __builtin_cpu_supports("avx512f");
}

/* Four doubles, one per frame of the block. GCC's vector operators act
 * lane by lane with the same IEEE semantics as the scalar expressions. */
typedef double v4d __attribute__((vector_size(32)));

typedef struct {
    v4d q[4]; /* global orientation [x, y, z, w] */
    v4d p[3]; /* global position */
} joint_state;

/* Half-angle sin and cos of four angles (clip_half_sincos_deg, per lane).
 * Lanes beyond the fast path's range are computed as 0 and flagged in *bad. */
static inline FK_AVX2 void half_sincos(v4d angle, v4d *sin_out, v4d *cos_out, __m256d *bad)
{
    const v4d magic = _mm256_set1_pd(CLIP_ROUND_MAGIC);
    __m256d magnitude = _mm256_andnot_pd(_mm256_set1_pd(-0.0), angle);
    __m256d out = _mm256_cmp_pd(magnitude, _mm256_set1_pd(CLIP_ANGLE_LIMIT), _CMP_NLT_UQ);
    *bad = _mm256_or_pd(*bad, out);
    v4d a = _mm256_blendv_pd(angle, _mm256_setzero_pd(), out);

    v4d turns = (a * (1.0 / 720.0) + magic) - magic;
    v4d half = (a - turns * 720.0) * 0.5;
    v4d whole = (half + magic) - magic;
    v4d r = (half - whole) * (3.14159265358979323846 / 180.0);
    v4d r2 = r * r;
    v4d sin_r = r + r * r2 * (CLIP_S3 + r2 * CLIP_S5);
    v4d cos_r = 1.0 + r2 * (CLIP_C2 + r2 * (CLIP_C4 + r2 * CLIP_C6));
    __m128i index = _mm256_cvtpd_epi32(whole + 180.0);
    index = _mm_add_epi32(index, index);
    v4d sin_k = _mm256_i32gather_pd(clip_sincos_table, index, 8);
    v4d cos_k = _mm256_i32gather_pd(clip_sincos_table + 1, index, 8);
    *sin_out = sin_k * cos_r + cos_k * sin_r;
    *cos_out = cos_k * cos_r - sin_k * sin_r;
}

/* Store the four lanes of (a, b, c, d) as four rows of 4 (or 3) doubles. */
static inline FK_AVX2 void store_rows(v4d a, v4d b, v4d c, v4d d, double *rows[4], int width)
{
    __m256d t0 = _mm256_unpacklo_pd(a, b), t1 = _mm256_unpackhi_pd(a, b);
    __m256d t2 = _mm256_unpacklo_pd(c, d), t3 = _mm256_unpackhi_pd(c, d);
    __m256d f0 = _mm256_permute2f128_pd(t0, t2, 0x20);
    __m256d f1 = _mm256_permute2f128_pd(t1, t3, 0x20);
    __m256d f2 = _mm256_permute2f128_pd(t0, t2, 0x31);
    __m256d f3 = _mm256_permute2f128_pd(t1, t3, 0x31);
    if (width == 4) {
        _mm256_storeu_pd(rows[0], f0);
        _mm256_storeu_pd(rows[1], f1);
        _mm256_storeu_pd(rows[2], f2);
        _mm256_storeu_pd(rows[3], f3);
    } else {
        const __m256i three = _mm256_set_epi64x(0, -1, -1, -1);
        _mm256_maskstore_pd(rows[0], three, f0);
        _mm256_maskstore_pd(rows[1], three, f1);
        _mm256_maskstore_pd(rows[2], three, f2);
        _mm256_maskstore_pd(rows[3], three, f3);
    }
}

/* One block: frames row[0..3] into the outputs' slices out_p[i], out_q[i].
 * Returns nonzero when a lane needs the scalar path. */
static FK_AVX2 int block(const bvh_clip *clip, const double *row[4], double *out_p[4],
                         double *out_q[4])
{
    joint_state stack[FK_BLOCK_MAX_DEPTH];
    int path[FK_BLOCK_MAX_DEPTH];
    int top = -1;
    __m256d bad = _mm256_setzero_pd();
    const v4d zero = _mm256_setzero_pd(), one = _mm256_set1_pd(1.0);
    for (int j = 0; j < clip->joint_count; j++) {
        const bvh_joint *joint = &clip->joints[j];
        /* 1. the local pose */
        v4d r[4] = {zero, zero, zero, one};
        v4d l[3];
        for (int a = 0; a < 3; a++)
            l[a] = _mm256_set1_pd(joint->offset[a]);
        int base = joint->channel_base, turned = 0;
        for (int c = 0; c < joint->channel_count; c++) {
            int channel = joint->channels[c];
            v4d value = _mm256_set_pd(row[3][base + c], row[2][base + c], row[1][base + c],
                                      row[0][base + c]);
            if (channel < BVH_XROTATION) {
                l[channel] = value;
                continue;
            }
            v4d s, k;
            half_sincos(value, &s, &k, &bad);
            if (!turned) {
                r[channel - BVH_XROTATION] = s;
                r[3] = k;
                turned = 1;
                continue;
            }
            v4d x = r[0], y = r[1], z = r[2], w = r[3];
            if (channel == BVH_XROTATION) {
                r[0] = w * s + x * k; r[1] = y * k + z * s;
                r[2] = z * k - y * s; r[3] = w * k - x * s;
            } else if (channel == BVH_YROTATION) {
                r[0] = x * k - z * s; r[1] = w * s + y * k;
                r[2] = x * s + z * k; r[3] = w * k - y * s;
            } else {
                r[0] = x * k + y * s; r[1] = y * k - x * s;
                r[2] = w * s + z * k; r[3] = w * k - z * s;
            }
        }
        /* 2. the global pose, from the parent's on the depth stack */
        int parent = joint->parent;
        while (top >= 0 && path[top] != parent)
            top--;
        joint_state *self = &stack[++top];
        path[top] = j;
        if (parent < 0) {
            for (int a = 0; a < 3; a++)
                self->p[a] = l[a];
            for (int a = 0; a < 4; a++)
                self->q[a] = r[a];
        } else {
            const v4d *q = stack[top - 1].q, *pp = stack[top - 1].p;
            /* quat_rotate(rotated, q, l) */
            v4d tx = 2.0 * (q[1] * l[2] - q[2] * l[1]);
            v4d ty = 2.0 * (q[2] * l[0] - q[0] * l[2]);
            v4d tz = 2.0 * (q[0] * l[1] - q[1] * l[0]);
            v4d rx = l[0] + q[3] * tx + (q[1] * tz - q[2] * ty);
            v4d ry = l[1] + q[3] * ty + (q[2] * tx - q[0] * tz);
            v4d rz = l[2] + q[3] * tz + (q[0] * ty - q[1] * tx);
            self->p[0] = pp[0] + rx;
            self->p[1] = pp[1] + ry;
            self->p[2] = pp[2] + rz;
            /* quat_mul(self->q, q, r) */
            v4d x = q[3] * r[0] + q[0] * r[3] + q[1] * r[2] - q[2] * r[1];
            v4d y = q[3] * r[1] - q[0] * r[2] + q[1] * r[3] + q[2] * r[0];
            v4d z = q[3] * r[2] + q[0] * r[1] - q[1] * r[0] + q[2] * r[3];
            v4d w = q[3] * r[3] - q[0] * r[0] - q[1] * r[1] - q[2] * r[2];
            self->q[0] = x; self->q[1] = y; self->q[2] = z; self->q[3] = w;
        }
        /* 3. back to one row per frame */
        double *p_rows[4], *q_rows[4];
        for (int i = 0; i < FK_BLOCK_FRAMES; i++) {
            p_rows[i] = out_p[i] + 3 * j;
            q_rows[i] = out_q[i] + 4 * j;
        }
        store_rows(self->p[0], self->p[1], self->p[2], zero, p_rows, 3);
        store_rows(self->q[0], self->q[1], self->q[2], self->q[3], q_rows, 4);
    }
    return _mm256_movemask_pd(bad);
}

FK_AVX2 void fk_block_avx2(const bvh_clip *clip, int first, int count, int step,
                           double *positions, double *orientations)
{
    size_t joints = (size_t)clip->joint_count, channels = (size_t)clip->channel_count;
    for (int k = 0; k + FK_BLOCK_FRAMES <= count; k += FK_BLOCK_FRAMES) {
        const double *row[4];
        double *out_p[4], *out_q[4];
        for (int i = 0; i < FK_BLOCK_FRAMES; i++) {
            size_t frame = (size_t)first + (size_t)(k + i) * (size_t)step;
            row[i] = clip->motion + frame * channels;
            out_p[i] = positions + (size_t)(k + i) * joints * 3;
            out_q[i] = orientations + (size_t)(k + i) * joints * 4;
        }
        if (block(clip, row, out_p, out_q))
            for (int i = 0; i < FK_BLOCK_FRAMES; i++)
                fk_frame(clip, first + (k + i) * step, out_p[i], out_q[i]);
    }
}

#else

int fk_block_avx2_available(void)
{
    return 0;
}

int fk_block_avx512_available(void)
{
    return 0;
}

void fk_block_avx2(const bvh_clip *clip, int first, int count, int step, double *positions,
                   double *orientations)
{
    size_t joints = (size_t)clip->joint_count;
    for (int k = 0; k < count; k++)
        fk_frame(clip, first + k * step, positions + (size_t)k * joints * 3,
                 orientations + (size_t)k * joints * 4);
}

#endif

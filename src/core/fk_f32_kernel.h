/* fk_f32_kernel.h - the float32 whole-clip FK block, written once for any
 * vector width (internal to fk_f32.c, which includes it once per width).
 *
 * Before including, fk_f32.c defines:
 *   KW          lanes (frames) per vector: 8 (AVX2) or 16 (AVX-512)
 *   KTARGET     the function attribute that enables the instruction set
 *   KNAME(x)    x with the width's suffix (x##_avx2, x##_avx512)
 *   KFMA(a,b,c) a·b + c rounded once (the width's FMA intrinsic)
 *   KUNPACKLO, KUNPACKHI, KSHUFFLE(a,b,imm)  the width's unpacklo_ps,
 *               unpackhi_ps and shuffle_ps (each within 128-bit lanes)
 * and the per-joint plan fk_f32_joint (which lanes rows feed a joint, its
 * offset as float32, its slot on the depth stack), made once per call.
 *
 * Structure of arrays across frames: every value (a channel's angle, a
 * quaternion component, a position coordinate) is one vector holding it for
 * KW frames. Per block of KW frames:
 *   1. the block's MOTION values are copied, as float32, channel-major into
 *      `lanes` (one row of KW floats per channel);
 *   2. per joint, root to leaves, straight from the plan: each rotation
 *      channel's half-angle sin and cos (AVX-512: a 32-entry table read by
 *      register permutes, not gathers, and short polynomials; AVX2: longer
 *      polynomials), the first two single-axis factors multiplied with 4 products
 *      instead of 16, then Q_i = Q_parent · R_i and P_i = P_parent + Q_parent
 *      · L_i from the parent's: the previous joint's, kept in registers, when
 *      the parent is the previous joint (most joints), else the parent's slot
 *      on the depth stack, which only joints with a later child write;
 *   3. the joint's position (and, when asked, orientation) goes to each
 *      frame's row by a 4 x KW transpose and one 16-byte store per frame;
 *      the output rows of the next block are prefetched for writing as the
 *      joints go (without it, about a third of the time went to the stores'
 *      misses on clips whose output outgrows L2).
 * Returns nonzero when a lane's angle is outside the polynomial's range
 * (|a| >= FK_F32_ANGLE_LIMIT or NaN): the caller redoes that block.
 */

typedef float KNAME(vf) __attribute__((vector_size(4 * KW)));
typedef int32_t KNAME(vi) __attribute__((vector_size(4 * KW)));
#define VF KNAME(vf)
#define VI KNAME(vi)

typedef struct {
    VF q[4]; /* global orientation [x, y, z, w] */
    VF p[3]; /* global position */
} KNAME(state);

static inline KTARGET VF KNAME(splat)(float value)
{
    VF zero = {0};
    return zero + value; /* a scalar operand is broadcast to every lane */
}

static inline KTARGET VF KNAME(load)(const float *at)
{
    VF value;
    memcpy(&value, at, sizeof value);
    return value;
}

/* The 4 x 4 transpose inside each 128-bit lane: lane m of out[a] is
 * [r[0], r[1], r[2], r[3]]'s element a of lane m (8 shuffles). */
static inline KTARGET void KNAME(transpose4)(const VF r[4], VF out[4])
{
    VF t0 = KUNPACKLO(r[0], r[1]); /* r0.0 r1.0 r0.1 r1.1 */
    VF t1 = KUNPACKHI(r[0], r[1]); /* r0.2 r1.2 r0.3 r1.3 */
    VF t2 = KUNPACKLO(r[2], r[3]);
    VF t3 = KUNPACKHI(r[2], r[3]);
    out[0] = KSHUFFLE(t0, t2, 0x44);
    out[1] = KSHUFFLE(t0, t2, 0xEE);
    out[2] = KSHUFFLE(t1, t3, 0x44);
    out[3] = KSHUFFLE(t1, t3, 0xEE);
}

/* transpose4 of [x, y, z, z] with 6 shuffles: lane m of out[a] is [x_a,
 * y_a, z_a, z_a] of lane m. */
static inline KTARGET void KNAME(transpose3)(VF x, VF y, VF z, VF out[4])
{
    VF t0 = KUNPACKLO(x, y); /* x.0 y.0 x.1 y.1 */
    VF t1 = KUNPACKHI(x, y); /* x.2 y.2 x.3 y.3 */
    out[0] = KSHUFFLE(t0, z, 0x04);
    out[1] = KSHUFFLE(t0, z, 0x5E);
    out[2] = KSHUFFLE(t1, z, 0xA4);
    out[3] = KSHUFFLE(t1, z, 0xFE);
}

#if KW == 16
/* The block's MOTION values as float32, channel-major: lanes[c·KW + i] is
 * channel c of frame i (rows[i]), for c below channels rounded up to 8 (the
 * rows past the last channel hold zeros). Per 8 channels: each frame's 8
 * doubles to 8 floats (a masked load for the last, short group: masked-off
 * lanes neither load nor fault), then a 16 x 8 transpose in registers by
 * four rounds of two-source permutes (32 vpermt2ps; no trip through memory):
 *   1. frames f and f + 8 interleaved: channel c's pair at 2c;
 *   2. with f + 4's: four frames of channels 0-3 (or 4-7) per vector;
 *   3. with f + 2's: eight frames of two channels;
 *   4. with f + 1's: one channel's 16 frames, in frame order. */
static inline KTARGET void KNAME(load_lanes)(const double *const rows[KW], size_t channels,
                                             float *lanes)
{
    const __m512i s1 = _mm512_setr_epi32(0, 16, 1, 17, 2, 18, 3, 19, 4, 20, 5, 21, 6, 22, 7, 23);
    const __m512i s2[2] = {
        _mm512_setr_epi32(0, 1, 16, 17, 2, 3, 18, 19, 4, 5, 20, 21, 6, 7, 22, 23),
        _mm512_setr_epi32(8, 9, 24, 25, 10, 11, 26, 27, 12, 13, 28, 29, 14, 15, 30, 31)};
    const __m512i s3[2] = {
        _mm512_setr_epi32(0, 1, 2, 3, 16, 17, 18, 19, 4, 5, 6, 7, 20, 21, 22, 23),
        _mm512_setr_epi32(8, 9, 10, 11, 24, 25, 26, 27, 12, 13, 14, 15, 28, 29, 30, 31)};
    const __m512i s4[2] = {
        _mm512_setr_epi32(0, 16, 4, 20, 2, 18, 6, 22, 1, 17, 5, 21, 3, 19, 7, 23),
        _mm512_setr_epi32(8, 24, 12, 28, 10, 26, 14, 30, 9, 25, 13, 29, 11, 27, 15, 31)};
    for (size_t c = 0; c < channels; c += 8) {
        size_t left = channels - c < 8 ? channels - c : 8;
        __mmask8 mask = (__mmask8)((1u << left) - 1u);
        __m512 frame[KW], x[8], y[4][2], z[2][2][2];
        _Pragma("GCC unroll 16")
        for (int i = 0; i < KW; i++)
            frame[i] = _mm512_castps256_ps512(
                _mm512_cvtpd_ps(_mm512_maskz_loadu_pd(mask, rows[i] + c)));
        _Pragma("GCC unroll 8")
        for (int f = 0; f < 8; f++)
            x[f] = _mm512_permutex2var_ps(frame[f], s1, frame[f + 8]);
        _Pragma("GCC unroll 4")
        for (int f = 0; f < 4; f++)
            for (int h = 0; h < 2; h++)
                y[f][h] = _mm512_permutex2var_ps(x[f], s2[h], x[f + 4]);
        _Pragma("GCC unroll 2")
        for (int f = 0; f < 2; f++)
            for (int h = 0; h < 2; h++)
                for (int p = 0; p < 2; p++)
                    z[f][h][p] = _mm512_permutex2var_ps(y[f][h], s3[p], y[f + 2][h]);
        _Pragma("GCC unroll 2")
        for (int h = 0; h < 2; h++)
            for (int p = 0; p < 2; p++)
                for (int e = 0; e < 2; e++)
                    _mm512_storeu_ps(lanes + (c + (size_t)(4 * h + 2 * p + e)) * KW,
                                     _mm512_permutex2var_ps(z[0][h][p], s4[e], z[1][h][p]));
    }
}
#else
/* The block's MOTION values as float32, channel-major: lanes[c·KW + i] is
 * channel c of frame i (rows[i]), for c below channels rounded up to 8 (the
 * rows past the last channel hold zeros). Per 8 channels: each frame's 8
 * doubles to 8 floats in `part` (a masked load for the last, short group:
 * masked-off lanes neither load nor fault), then per 4 channels one vector
 * per 4 frames k, 4 + k, ... built by 128-bit loads (the inserts from memory
 * take no shuffle) and a 4 x 4 transpose inside each 128-bit lane (8
 * shuffles per 4 channels of KW frames). */
static inline KTARGET void KNAME(load_lanes)(const double *const rows[KW], size_t channels,
                                             float *lanes)
{
    float part[KW][8];
    for (size_t c = 0; c < channels; c += 8) {
        size_t left = channels - c < 8 ? channels - c : 8;
#if KW == 16
        __mmask8 mask = (__mmask8)((1u << left) - 1u);
        for (int i = 0; i < KW; i++)
            _mm256_storeu_ps(part[i], _mm512_cvtpd_ps(_mm512_maskz_loadu_pd(mask, rows[i] + c)));
#else
        const int64_t ramp[8] = {0, 1, 2, 3, 4, 5, 6, 7};
        __m256i index_lo = _mm256_loadu_si256((const __m256i *)ramp);
        __m256i index_hi = _mm256_loadu_si256((const __m256i *)(ramp + 4));
        __m256i limit = _mm256_set1_epi64x((long long)left);
        __m256i mask_lo = _mm256_cmpgt_epi64(limit, index_lo);
        __m256i mask_hi = _mm256_cmpgt_epi64(limit, index_hi);
        for (int i = 0; i < KW; i++) {
            __m128 lo = _mm256_cvtpd_ps(_mm256_maskload_pd(rows[i] + c, mask_lo));
            __m128 hi = _mm256_cvtpd_ps(_mm256_maskload_pd(rows[i] + c + 4, mask_hi));
            _mm_storeu_ps(part[i], lo);
            _mm_storeu_ps(part[i] + 4, hi);
        }
#endif
        _Pragma("GCC unroll 2")
        for (int h = 0; h < 8; h += 4) {
            VF r[4];
            _Pragma("GCC unroll 4")
            for (int k = 0; k < 4; k++) {
#if KW == 16
                __m512 v = _mm512_castps128_ps512(_mm_loadu_ps(part[k] + h));
                v = _mm512_insertf32x4(v, _mm_loadu_ps(part[4 + k] + h), 1);
                v = _mm512_insertf32x4(v, _mm_loadu_ps(part[8 + k] + h), 2);
                r[k] = (VF)_mm512_insertf32x4(v, _mm_loadu_ps(part[12 + k] + h), 3);
#else
                __m256 v = _mm256_castps128_ps256(_mm_loadu_ps(part[k] + h));
                r[k] = (VF)_mm256_insertf128_ps(v, _mm_loadu_ps(part[4 + k] + h), 1);
#endif
            }
            /* lane m of r[k] is frame 4m + k's channels c + h ... c + h + 3 */
            VF out[4];
            KNAME(transpose4)(r, out);
            _Pragma("GCC unroll 4")
            for (int a = 0; a < 4; a++)
                memcpy(lanes + (c + (size_t)h + (size_t)a) * KW, &out[a], sizeof out[a]);
        }
    }
}

#endif

/* One frame's 4 floats of a transposed group: all 4 at `at`, or (three)
 * only the first 3, for the last joint's position, whose fourth float
 * would land past the frame's row. */
static inline KTARGET void KNAME(put)(float *at, __m128 v, int three)
{
    if (three) {
        _mm_storel_pi((__m64 *)at, v);
        _mm_store_ss(at + 2, _mm_movehl_ps(v, v));
    } else {
        _mm_storeu_ps(at, v);
    }
}

/* A transposed group's 4 floats per frame to the frames' rows: frame 4k +
 * m's are u[m]'s 128-bit chunk k, stored at out + (4k + m) x stride (three:
 * only the first 3). */
static inline KTARGET void KNAME(put_rows)(const VF u[4], float *out, size_t stride, int three)
{
#if KW == 16
    _Pragma("GCC unroll 4")
    for (int m = 0; m < 4; m++) {
        __m512 v = (__m512)u[m];
        KNAME(put)(out + (size_t)m * stride, _mm512_castps512_ps128(v), three);
        KNAME(put)(out + (size_t)(4 + m) * stride, _mm512_extractf32x4_ps(v, 1), three);
        KNAME(put)(out + (size_t)(8 + m) * stride, _mm512_extractf32x4_ps(v, 2), three);
        KNAME(put)(out + (size_t)(12 + m) * stride, _mm512_extractf32x4_ps(v, 3), three);
    }
#else
    _Pragma("GCC unroll 4")
    for (int m = 0; m < 4; m++) {
        __m256 v = (__m256)u[m];
        KNAME(put)(out + (size_t)m * stride, _mm256_castps256_ps128(v), three);
        KNAME(put)(out + (size_t)(4 + m) * stride, _mm256_extractf128_ps(v, 1), three);
    }
#endif
}

/* Frame i's [a_i, b_i, c_i, d_i] to out + i x stride, every frame of the
 * block. */
static inline KTARGET void KNAME(store4)(VF a, VF b, VF c, VF d, float *out, size_t stride)
{
    const VF r[4] = {a, b, c, d};
    VF u[4];
    KNAME(transpose4)(r, u);
    KNAME(put_rows)(u, out, stride, 0);
}

/* Frame i's [x_i, y_i, z_i] to out + i x stride, every frame of the block,
 * by 16-byte stores whose fourth float is overwritten by the next joint's x
 * (joints go in order), except for the last joint (last), which stores only
 * 3. */
static inline KTARGET void KNAME(store3)(VF x, VF y, VF z, float *out, size_t stride, int last)
{
    VF u[4];
    KNAME(transpose3)(x, y, z, u);
    KNAME(put_rows)(u, out, stride, last);
}

/* *largest per lane: the larger of it and |angle|'s bits, as unsigned
 * integers (ordered as |angle|, NaN above all), for the block's one range
 * check. */
static inline KTARGET void KNAME(raise_largest)(VI *largest, VF angle)
{
    VI magnitude = (VI)angle & 0x7fffffff;
#if KW == 16
    *largest = (VI)_mm512_max_epu32((__m512i)*largest, (__m512i)magnitude);
#else
    *largest = (VI)_mm256_max_epu32((__m256i)*largest, (__m256i)magnitude);
#endif
}

#if KW == 16
/* sin and cos of half of `angle` (degrees, 16 lanes), exactly signed. With
 * k = round(a / 22.5) and d = a - 22.5 k (exact, |d| <= 11.25), a/2 =
 * 11.25 k + d/2: sin and cos of 11.25 k degrees come from 32-entry tables
 * (k mod 32: the half angle's period is 360 degrees) by two-source permutes
 * indexed by the rounding's own low bits, those of d/2 from short Taylor
 * polynomials in d (remainders below 2e-9), and the sums of angles give the
 * pair. *sign is left alone (no sign to apply). |angle|'s bits (as unsigned
 * integers, ordered as |angle|, NaN above all) raise *largest, which the
 * block compares with the range once. */
static inline KTARGET void KNAME(half_sincos)(VF angle, VF *sin_out, VF *cos_out, VI *sign,
                                              VI *largest)
{
    (void)sign;
    const VF magic = KNAME(splat)(FK_F32_ROUND_MAGIC);
    KNAME(raise_largest)(largest, angle);
    VF rounded = KFMA(angle, KNAME(splat)(1.0f / 22.5f), magic);
    VF k = rounded - magic;
    VF d = KFMA(k, KNAME(splat)(-22.5f), angle);
    VF t = d * d;
    VF sin_d = d * KFMA(t, KFMA(t, KNAME(splat)(FK_F32_T5), KNAME(splat)(FK_F32_T3)),
                        KNAME(splat)(FK_F32_T1));
    /* cos - 1, plus half the entry's shortfall from unit norm (the float32
     * entries all fall short, by up to 5.8e-8; uncorrected, every turn would
     * shrink the quaternions a little, and the positions with them) */
    VF beta = (VF)_mm512_permutexvar_ps((__m512i)rounded, _mm512_load_ps(fk_f32_half_beta));
    VF cos_d_1 = KFMA(t, KFMA(t, KNAME(splat)(FK_F32_T4), KNAME(splat)(FK_F32_T2)), beta);
    __m512 sin_lo = _mm512_load_ps(fk_f32_half_sin), sin_hi = _mm512_load_ps(fk_f32_half_sin + 16);
    __m512 cos_lo = _mm512_load_ps(fk_f32_half_cos), cos_hi = _mm512_load_ps(fk_f32_half_cos + 16);
    VF sin_k = (VF)_mm512_permutex2var_ps(sin_lo, (__m512i)rounded, sin_hi);
    VF cos_k = (VF)_mm512_permutex2var_ps(cos_lo, (__m512i)rounded, cos_hi);
    /* sin_k + (sin_k (cos_d - 1) + cos_k sin_d), likewise the cos: the
     * table entries pass with one rounding */
    *sin_out = KFMA(sin_k, cos_d_1, KFMA(cos_k, sin_d, sin_k));
    *cos_out = KFMA(cos_k, cos_d_1, KFMA(-sin_k, sin_d, cos_k));
}
#else
/* sin and cos of half of `angle` (degrees, KW lanes), up to a common sign.
 * With n = round(a/360) and d = a - 360 n (|d| <= 180), a/2 = 180 n + d/2:
 * the polynomials give sin and cos of x = d/2 in radians (|x| <= pi/2), and
 * the true pair is (-1)^n times them; n's parity (the low bit of the
 * rounding's float) goes into *sign's top bit, for the caller to apply once
 * per joint. |angle|'s bits (as unsigned integers, ordered as |angle|, NaN
 * above all) raise *largest, which the block compares with the range once. */
static inline KTARGET void KNAME(half_sincos)(VF angle, VF *sin_out, VF *cos_out, VI *sign,
                                              VI *largest)
{
    const VF magic = KNAME(splat)(FK_F32_ROUND_MAGIC);
    KNAME(raise_largest)(largest, angle);
    VF rounded = KFMA(angle, KNAME(splat)(1.0f / 360.0f), magic);
    *sign ^= (VI)rounded << 31;
    VF n = rounded - magic;
    VF d = KFMA(n, KNAME(splat)(-360.0f), angle);
    VF x = d * KNAME(splat)(FK_F32_HALF_DEG_TO_RAD);
    VF x2 = x * x;
    *sin_out = KFMA(KFMA(KFMA(KFMA(x2, KNAME(splat)(FK_F32_S9), KNAME(splat)(FK_F32_S7)), x2,
                              KNAME(splat)(FK_F32_S5)), x2, KNAME(splat)(FK_F32_S3)),
                    x2 * x, x);
    *cos_out = KFMA(KFMA(KFMA(KFMA(KFMA(x2, KNAME(splat)(FK_F32_C10), KNAME(splat)(FK_F32_C8)),
                                   x2, KNAME(splat)(FK_F32_C6)), x2, KNAME(splat)(FK_F32_C4)),
                         x2, KNAME(splat)(-0.5f)), x2, KNAME(splat)(1.0f));
}

#endif

/* rotation · (s·axis, c), in place (clip_turn's formulas, with FMA). */
static inline KTARGET void KNAME(turn)(VF r[4], int axis, VF s, VF c)
{
    VF x = r[0], y = r[1], z = r[2], w = r[3];
    if (axis == 0) {
        r[0] = KFMA(w, s, x * c); r[1] = KFMA(y, c, z * s);
        r[2] = KFMA(z, c, -(y * s)); r[3] = KFMA(w, c, -(x * s));
    } else if (axis == 1) {
        r[0] = KFMA(x, c, -(z * s)); r[1] = KFMA(w, s, y * c);
        r[2] = KFMA(x, s, z * c); r[3] = KFMA(w, c, -(y * s));
    } else {
        r[0] = KFMA(x, c, y * s); r[1] = KFMA(y, c, -(x * s));
        r[2] = KFMA(w, s, z * c); r[3] = KFMA(w, c, -(z * s));
    }
}

/* r = the product of three single-axis turns about axes a, b, c (constants
 * once inlined, so r stays in registers), given each one's half-angle sin
 * and cos. */
static inline KTARGET void KNAME(rot3)(VF r[4], int a, int b, int c, const VF s[3],
                                       const VF k[3])
{
    const VF zero = {0};
    r[0] = r[1] = r[2] = zero;
    r[a] = s[0];
    r[3] = k[0];
    if (b != a) {
        /* (s1 e1 + c1)(s2 e2 + c2) = c1 c2 + c1 s2 e2 + s1 c2 e1 + s1 s2 (e1 x e2) */
        int third = 3 - a - b;
        VF ss = s[0] * s[1];
        r[3] = k[0] * k[1];
        r[b] = k[0] * s[1];
        r[a] = s[0] * k[1];
        r[third] = b == (a + 1) % 3 ? ss : -ss;
    } else {
        KNAME(turn)(r, b, s[1], k[1]);
    }
    KNAME(turn)(r, c, s[2], k[2]);
}

#define KROT3_CASE(a, b, c)                                                                   \
    case (a) * 9 + (b) * 3 + (c):                                                             \
        KNAME(rot3)(r, a, b, c, s, k);                                                        \
        break;
#define KROT3_CASES(a, b)                                                                     \
    KROT3_CASE(a, b, 0) KROT3_CASE(a, b, 1) KROT3_CASE(a, b, 2)

/* One block of KW frames: `lanes` holds the block's channels (row c = the
 * KW frames' values of channel c), out_p / out_q the first frame's rows, the
 * others following at joint_count x 3 / x 4 floats (out_q NULL: orientations
 * are not written); next_p / next_q (or NULL) the next block's, prefetched
 * for writing. Returns nonzero when a lane needs the scalar path. */
static KTARGET int KNAME(block)(const fk_f32_joint *plan, int joint_count, const float *lanes,
                                float *out_p, float *out_q, const float *next_p,
                                const float *next_q)
{
    KNAME(state) stack[FK_BLOCK_MAX_DEPTH];
    VI largest = {0}; /* the largest |angle| of each lane, as unsigned integer bits */
    const VF zero = {0}, one = KNAME(splat)(1.0f);
    const int orientations = out_q != NULL;
    VF gq[4] = {zero, zero, zero, one}, gp[3] = {zero, zero, zero}; /* the last joint's */
    for (int j = 0; j < joint_count; j++) {
        const fk_f32_joint *joint = &plan[j];
        /* 1. the local pose */
        VF l[3];
        _Pragma("GCC unroll 4")
        for (int a = 0; a < 3; a++)
            l[a] = joint->position[a] < 0 ? KNAME(splat)(joint->offset[a])
                                          : KNAME(load)(lanes + (size_t)joint->position[a] * KW);
        VF r[4] = {zero, zero, zero, one};
        VI sign = {0};
        if (joint->order < 27) {
            /* the common case: three turns, each order its own straight code */
            VF s[3], k[3];
            _Pragma("GCC unroll 4")
            for (int t = 0; t < 3; t++)
                KNAME(half_sincos)(KNAME(load)(lanes + (size_t)joint->rotation[t] * KW), &s[t],
                                   &k[t], &sign, &largest);
            switch (joint->order) {
                KROT3_CASES(0, 0) KROT3_CASES(0, 1) KROT3_CASES(0, 2)
                KROT3_CASES(1, 0) KROT3_CASES(1, 1) KROT3_CASES(1, 2)
                KROT3_CASES(2, 0) KROT3_CASES(2, 1) KROT3_CASES(2, 2)
            }
        } else {
            for (int t = 0; t < joint->rotations; t++) {
                VF s, k;
                KNAME(half_sincos)(KNAME(load)(lanes + (size_t)joint->rotation[t] * KW), &s, &k,
                                   &sign, &largest);
                KNAME(turn)(r, joint->axis[t], s, k);
            }
        }
        if (orientations) /* positions do not depend on the quaternion's sign */
            _Pragma("GCC unroll 4")
            for (int a = 0; a < 4; a++)
                r[a] = (VF)((VI)r[a] ^ sign);
        /* 2. the global pose: a root's is its local one; another joint's
         * from its parent's, the previous joint's in registers or its slot on
         * the depth stack */
        if (joint->depth == 0) {
            _Pragma("GCC unroll 4")
            for (int a = 0; a < 3; a++)
                gp[a] = l[a];
            _Pragma("GCC unroll 4")
            for (int a = 0; a < 4; a++)
                gq[a] = r[a];
        } else {
            VF pq[4], pp[3];
            if (joint->from_previous) {
                _Pragma("GCC unroll 4")
                for (int a = 0; a < 4; a++)
                    pq[a] = gq[a];
                _Pragma("GCC unroll 4")
                for (int a = 0; a < 3; a++)
                    pp[a] = gp[a];
            } else {
                const KNAME(state) *up = &stack[joint->depth - 1];
                _Pragma("GCC unroll 4")
                for (int a = 0; a < 4; a++)
                    pq[a] = up->q[a];
                _Pragma("GCC unroll 4")
                for (int a = 0; a < 3; a++)
                    pp[a] = up->p[a];
            }
            const VF *q = pq;
            /* t = 2 (q.xyz x l); rotated = l + w t + q.xyz x t */
            VF tx = KFMA(q[1], l[2], -(q[2] * l[1]));
            VF ty = KFMA(q[2], l[0], -(q[0] * l[2]));
            VF tz = KFMA(q[0], l[1], -(q[1] * l[0]));
            tx = tx + tx; ty = ty + ty; tz = tz + tz;
            gp[0] = pp[0] + KFMA(q[3], tx, l[0]) + KFMA(q[1], tz, -(q[2] * ty));
            gp[1] = pp[1] + KFMA(q[3], ty, l[1]) + KFMA(q[2], tx, -(q[0] * tz));
            gp[2] = pp[2] + KFMA(q[3], tz, l[2]) + KFMA(q[0], ty, -(q[1] * tx));
            /* Q = q · r (r = 1 for a joint without rotations: an End Site) */
            if (joint->rotations == 0) {
                _Pragma("GCC unroll 4")
                for (int a = 0; a < 4; a++)
                    gq[a] = q[a];
            } else {
                gq[0] = KFMA(q[3], r[0], KFMA(q[0], r[3], KFMA(q[1], r[2], -(q[2] * r[1]))));
                gq[1] = KFMA(q[3], r[1], KFMA(q[1], r[3], KFMA(q[2], r[0], -(q[0] * r[2]))));
                gq[2] = KFMA(q[3], r[2], KFMA(q[2], r[3], KFMA(q[0], r[1], -(q[1] * r[0]))));
                gq[3] = KFMA(q[3], r[3], -KFMA(q[0], r[0], KFMA(q[1], r[1], q[2] * r[2])));
            }
        }
        if (joint->saved) {
            KNAME(state) *self = &stack[joint->depth];
            _Pragma("GCC unroll 4")
            for (int a = 0; a < 3; a++)
                self->p[a] = gp[a];
            _Pragma("GCC unroll 4")
            for (int a = 0; a < 4; a++)
                self->q[a] = gq[a];
        }
        /* 3. to the frames' rows; the next block's rows are fetched for writing
         * meanwhile, a joint's share at a time */
        if (next_p) {
            const char *at = (const char *)next_p + (size_t)j * KW * 3 * sizeof(float);
            for (size_t o = 0; o < KW * 3 * sizeof(float); o += 64)
                __builtin_prefetch(at + o, 1, 3);
        }
        if (next_q) {
            const char *at = (const char *)next_q + (size_t)j * KW * 4 * sizeof(float);
            for (size_t o = 0; o < KW * 4 * sizeof(float); o += 64)
                __builtin_prefetch(at + o, 1, 3);
        }
        if (j == joint_count - 1)
            KNAME(store3)(gp[0], gp[1], gp[2], out_p + 3 * (size_t)j, 3 * (size_t)joint_count, 1);
        else
            KNAME(store3)(gp[0], gp[1], gp[2], out_p + 3 * (size_t)j, 3 * (size_t)joint_count, 0);
        if (orientations)
            KNAME(store4)(gq[0], gq[1], gq[2], gq[3], out_q + 4 * (size_t)j, 4 * (size_t)joint_count);
    }
    /* the range's float32 bits, ordered as raise_largest's */
    const uint32_t limit_bits = ((union { float f; uint32_t u; }){FK_F32_ANGLE_LIMIT}).u;
    int any = 0;
    for (int i = 0; i < KW; i++)
        any |= (uint32_t)largest[i] >= limit_bits;
    return any;
}

/* FK of `count` frames first, first + step, ... (count >= KW) into the
 * float32 outputs, KW frames per block; when count is not a multiple of KW
 * the last block is frames count - KW ... count - 1, overlapping the one
 * before it (each lane's arithmetic does not depend on its neighbours, so
 * the frames written twice get the same values). A block with a lane out of
 * range is redone by the scalar path. */
static KTARGET void KNAME(frames)(const bvh_clip *clip, const fk_f32_joint *plan, int first,
                                  int count, int step, float *positions, float *orientations)
{
    size_t joints = (size_t)clip->joint_count, channels = (size_t)clip->channel_count;
    float lanes[FK_F32_MAX_CHANNELS * KW];
    int last = count - KW;
    for (int k = 0;; k += KW) {
        if (k > last)
            k = last;
        float *out_p = positions + (size_t)k * joints * 3;
        float *out_q = orientations ? orientations + (size_t)k * joints * 4 : NULL;
        int next = k + KW < last ? k + KW : last;
        const double *rows[KW];
        for (int i = 0; i < KW; i++)
            rows[i] = clip->motion + ((size_t)first + (size_t)(k + i) * (size_t)step) * channels;
        KNAME(load_lanes)(rows, channels, lanes);
        if (KNAME(block)(plan, clip->joint_count, lanes, out_p, out_q,
                         k < last ? positions + (size_t)next * joints * 3 : NULL,
                         k < last && out_q ? orientations + (size_t)next * joints * 4 : NULL))
            fk_f32_scalar(clip, first + k * step, KW, step, out_p, out_q);
        if (k == last)
            break;
    }
}

#undef KROT3_CASE
#undef KROT3_CASES
#undef VF
#undef VI

/* fk_block.h - whole-clip FK four frames at a time (internal to fk.c),
 * and the CPU checks of the core's vector kernels (fk.c, fk_f32.c,
 * ik_ccd.c's FMA instance).
 *
 * Not part of the public API: fk_frames (fk.h) is. */
#ifndef BVHD_CORE_FK_BLOCK_H
#define BVHD_CORE_FK_BLOCK_H

#include "bvh.h"

enum {
    FK_BLOCK_FRAMES = 4,    /* frames per block: one AVX2 vector of doubles */
    FK_BLOCK_MAX_DEPTH = 64 /* deeper skeletons take the scalar path */
};

/* Nonzero when this CPU runs AVX2 and FMA code. */
int fk_block_avx2_available(void);

/* Nonzero when this CPU runs AVX-512F code. */
int fk_block_avx512_available(void);

/* Depth (root = 0) of the deepest joint, or -1 when a joint's parent is not
 * on the path from the root to the previous joint. */
int fk_block_max_depth(const bvh_clip *clip);

/* FK of `count` frames first, first + step, ... (all inside the clip) into
 * positions / orientations as fk_frames lays them out, AVX2 code. Only
 * call when fk_block_avx2_available() and fk_block_max_depth(clip) is in
 * [0, FK_BLOCK_MAX_DEPTH). Bit-identical to fk_frame on every frame. */
void fk_block_avx2(const bvh_clip *clip, int first, int count, int step, double *positions,
                   double *orientations);

#endif

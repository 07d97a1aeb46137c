/* le_bytes.h - little-endian writers for the binary formats (HTTP frames,
 * stream frames, `bvhd fk --format f32`), whatever the host's byte order. */
#ifndef BVHD_API_LE_BYTES_H
#define BVHD_API_LE_BYTES_H

#include <stdint.h>
#include <string.h>

static inline void le_put_u32(unsigned char *p, uint32_t v)
{
    p[0] = v & 0xff; p[1] = (v >> 8) & 0xff; p[2] = (v >> 16) & 0xff; p[3] = v >> 24;
}

/* v rounded to float32. */
static inline void le_put_f32(unsigned char *p, double v)
{
    float f = (float)v;
    uint32_t bits;
    memcpy(&bits, &f, sizeof bits);
    le_put_u32(p, bits);
}

static inline void le_put_f64(unsigned char *p, double v)
{
    uint64_t bits;
    memcpy(&bits, &v, sizeof bits);
    le_put_u32(p, (uint32_t)bits);
    le_put_u32(p + 4, (uint32_t)(bits >> 32));
}

#endif

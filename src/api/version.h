/* version.h - the bvhd version, reported by `bvhd --version`, the stream's
 * hello message and the Server header. */
#ifndef BVHD_API_VERSION_H
#define BVHD_API_VERSION_H

#define BVHD_VERSION "0.1.0"

#endif

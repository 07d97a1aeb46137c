/* library.h - the clips directory: load every *.bvh at start. */
#ifndef BVHD_SERVER_LIBRARY_H
#define BVHD_SERVER_LIBRARY_H

#include "server/config.h"
#include "server/store.h"

/* Load every "*.bvh" of cfg->clips_dir (in name order) into the store,
 * logging one line per clip to stderr (loaded: joints, frames, ms; or
 * refused: "file:line: message") and a summary. A bad file never stops
 * the load. Returns the number of clips loaded, or -1 when the directory
 * cannot be read. */
int library_load(store *clips, const config *cfg);

#endif

/* library.h - the clips directory kept in step with the clip store.
 *
 * The directory is the truth, shared by every replica that serves it: a
 * clip is served under id X while clips_dir/X.bvh exists and parses. This
 * module turns what it finds there into store entries; server/watch.h
 * decides when to look (inotify events, periodic rescans, SIGHUP).
 *
 * Rules, for every "*.bvh" whose name is a valid clip id:
 * - a file is read only once its content is complete: inotify reported
 *   it closed after writing or moved into the directory, or its identity
 *   (files.h: device, inode, size, mtime) held still across two looks at
 *   least LIBRARY_SETTLE_S apart, or its mtime is LIBRARY_AGE_S old. A file
 *   inotify saw modified and not yet closed is never read;
 * - a file whose identity is the served entry's (entry->source) is not
 *   read again, so this replica's own uploads are not reloaded;
 * - a file that fails to parse is logged once per identity as
 *   "bvhd: clip refused: FILE:LINE: message"; the clip served under its id,
 *   if any, stays;
 * - a replaced file publishes a new entry (the store keeps the old one
 *   alive for its readers); a removed file removes the clip.
 *
 * Writers of clips_dir in this process (PUT, DELETE) and the publishing
 * step here hold library_writer_lock, and a file is published only if,
 * under that lock, it still has the identity that was read. So whichever
 * of this replica's upload and its watcher comes last, the store ends
 * with what the directory holds. Between replicas, the file system orders
 * the renames; every replica converges on the last one.
 *
 * Times are passed in (library_time), so tests drive the rules without
 * waiting. All functions but library_writer_lock are for one thread: the
 * watcher's (or, before it starts, the caller's).
 */
#ifndef BVHD_SERVER_LIBRARY_H
#define BVHD_SERVER_LIBRARY_H

#include <pthread.h>
#include <stdbool.h>

#include "server/config.h"
#include "server/files.h"
#include "server/metrics.h"
#include "server/store.h"

/* A second look this long after the first one (seconds), identity unchanged,
 * loads a file nothing else vouches for. */
#define LIBRARY_SETTLE_S 1.0
/* A file whose mtime is this much older than the wall clock loads at the
 * first look (seconds; covers file systems with 1-2 s mtime steps). */
#define LIBRARY_AGE_S 2.0

/* Now, on the monotonic clock (for settling) and the wall clock (for
 * mtime ages), both in seconds. */
typedef struct {
    double monotonic_s;
    double wall_s;
} library_time;

/* The current time of both clocks. */
library_time library_now(void);

/* ---- the pure rule ------------------------------------------------------ */

typedef enum {
    LIBRARY_UNCHANGED, /* served (or refused) as it is: nothing to do */
    LIBRARY_WAIT,      /* maybe still being written: look again later */
    LIBRARY_LOAD,      /* complete: read, parse and publish it */
} library_verdict;

/* What is known of one present file when it is looked at. */
typedef struct {
    files_identity current;         /* the file now */
    const files_identity *served;   /* the served entry's source; NULL: none */
    const files_identity *refused;  /* the version that failed to parse; NULL: none */
    bool writing;                   /* inotify: modified and not closed since */
    bool written;                   /* inotify: closed after writing or moved in */
    const files_identity *pending;  /* seen at the previous look; NULL: none */
    double pending_since_s;         /* monotonic time of that look */
} library_observation;

/* The rule above: UNCHANGED when current is the served or refused
 * identity; else WAIT while writing; else LOAD when written, when current
 * is pending and has been for LIBRARY_SETTLE_S, or when its mtime is
 * LIBRARY_AGE_S old; else WAIT. */
library_verdict library_judge(const library_observation *seen, library_time now);

/* ---- the directory ------------------------------------------------------ */

typedef struct library library;

/* A library for cfg->clips_dir publishing into clips (both outlive it);
 * stats may be NULL (else its clips_loaded gauge follows the store).
 * NULL when out of memory. */
library *library_new(store *clips, const config *cfg, metrics *stats);
void library_free(library *lib);

/* The lock every writer of clips_dir in this process holds while it
 * writes or removes a file and publishes or removes its entry. */
pthread_mutex_t *library_writer_lock(library *lib);

/* Look at every "*.bvh" of the directory, and remove the clips whose file
 * is gone. `initial`: the start of the daemon: every file loads at the
 * first look, and each load is logged with a summary line (loaded: joints,
 * frames, ms; or refused: "file:line: message"). Temporaries of
 * files_write_atomic (".ID.bvh.XXXXXX") untouched for 60 s are removed (a
 * writer died before its rename). Returns the number of
 * clips served, or -1 when the directory cannot be read (logged). */
int library_scan(library *lib, library_time now, bool initial);

/* What inotify said about a name of the directory (other names than
 * "*.bvh" are ignored). The name is looked at by the next
 * library_look_due. */
typedef enum {
    LIBRARY_EVENT_WRITING, /* IN_MODIFY: opened for writing and written */
    LIBRARY_EVENT_WRITTEN, /* IN_CLOSE_WRITE, IN_MOVED_TO: complete */
    LIBRARY_EVENT_CHANGED, /* IN_CREATE, IN_DELETE, IN_MOVED_FROM: look */
} library_event_kind;
void library_event(library *lib, const char *name, library_event_kind kind);

/* Forget every "writing" mark (inotify lost events: IN_Q_OVERFLOW). */
void library_forget_writers(library *lib);

/* Look at every name an event marked and every waiting file whose second
 * look is due. */
void library_look_due(library *lib, library_time now);

/* Monotonic time (s) of the earliest second look due, or a negative
 * number when nothing waits for one. */
double library_next_due(const library *lib);

#endif

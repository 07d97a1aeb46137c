/* config.h - the daemon's settings: one table of keys, read from a JSON
 * file (jansson), overridden by command-line flags.
 *
 * Every key, its type, default, range and meaning live in config.c's
 * table; `bvhd serve --help-config` prints it and docs/CONFIG.md mirrors
 * it. An unknown key or a value of the wrong type or out of range is a
 * startup error that names the key. Relative paths are taken relative to
 * the current working directory (an installed binary's fallbacks: below).
 */
#ifndef BVHD_SERVER_CONFIG_H
#define BVHD_SERVER_CONFIG_H

#include <stdbool.h>
#include <stddef.h>

#include "core/error.h"

enum { CONFIG_MAX_ORIGINS = 16, CONFIG_MAX_VMC_TARGETS = 16 };

typedef struct {
    char bind[64];                 /* listen address for HTTP and WebSocket */
    int port;                      /* HTTP port; 0 picks a free one */
    int ws_port;                   /* WebSocket port; 0 picks a free one */
    char clips_dir[1024];          /* *.bvh loaded at start, watched, uploads written here */
    int rescan_seconds;            /* clips_dir rescan period; 0 = never */
    bool watch_inotify;            /* watch clips_dir with inotify */
    char web_dir[1024];            /* static viewer files */
    int threads;                   /* HTTP worker threads; 0 = number of cores */
    char admin_token[256];         /* bearer token for PUT/DELETE; "" disables them */
    long max_ik_body_bytes;        /* POST /ik body limit */
    long max_upload_bytes;         /* PUT /clips/{id} body limit */
    int max_frames_per_request;    /* GET /clips/{id}/frames range limit */
    int max_joints;                /* parser limit */
    int max_depth;                 /* parser limit */
    int json_precision;            /* significant digits of served floats */
    int frame_cache_mb;            /* MiB of encoded frame texts kept (LRU); 0 = none */
    int stream_cache_mb;           /* MiB of encoded stream frames kept (grids, LRU) */
    int connection_timeout_s;      /* idle HTTP connections are closed after this */
    bool access_log;               /* one line per request on stderr */
    int cors_origin_count;
    char cors_origins[CONFIG_MAX_ORIGINS][256]; /* allowed Origin values; none = CORS off */
    int ws_max_clients;            /* WebSocket: simultaneous clients */
    int ws_threads;                /* WebSocket: service threads; 0 = one per online core */
    bool ws_io_uring;              /* WebSocket: batches of frames through io_uring when it can */
    long ws_max_message_bytes;     /* WebSocket: largest client message */
    int ws_idle_timeout_s;         /* WebSocket: close after this long without traffic */
    int ws_max_messages_per_s;     /* WebSocket: client message rate limit */
    int ws_max_handshakes;         /* WebSocket: connections in their handshake at once; 0 = 2 x ws_max_clients */
    int ws_handshake_timeout_s;    /* WebSocket: a handshake not complete by then is closed */
    int ws_max_header_bytes;       /* WebSocket: largest handshake header block */
    int ws_max_per_address;        /* WebSocket: connections per IPv4 address / IPv6 /64; 0 = no cap */
    int vmc_target_count;
    char vmc_targets[CONFIG_MAX_VMC_TARGETS][256]; /* "HOST:PORT" a stream may mirror to as VMC; none = off */
    char public_stream_url[512];   /* where clients reach the stream: "" = ws://PAGE_HOST:ws_port/stream,
                                    * "/path" = the page's origin (wss: under https:), or a ws(s):// URL */
} config;

/* Fill every field with its default. */
void config_defaults(config *cfg);

/* Read a JSON config file over the current values. Returns 0 or a negative
 * bvhd_code. err holds the 1-based line and column of the offending key
 * (unknown key, with the closest known key when one is close) or value
 * (wrong type, out of range), or jansson's for malformed JSON; line 0 when
 * the file could not be read (BVHD_E_IO, the message is strerror's). */
int config_load_file(config *cfg, const char *path, bvhd_error *err);

/* Set one key from text (a flag's value), with the same checks as the
 * file. Returns 0 or BVHD_E_ARGUMENT naming the key. */
int config_set(config *cfg, const char *key, const char *value, bvhd_error *err);

/* Print the key table (name, type, default, meaning) to a stream, and the
 * installed paths when this build has them. */
void config_print_keys(void *file);

/* ---- where `bvhd serve` looks when not told -------------------------------
 * In a checkout the defaults are relative to the working directory:
 * config/bvhd.json, web, clips. A binary built by `make install` also knows
 * where it was installed (BVHD_INSTALLED_CONFIG, _WEB, _CLIPS, compiled
 * into this file) and falls back to those when the working directory has
 * none. A plain build knows no installed paths and changes nothing. */

/* The config file to read when none is given: "config/bvhd.json" when it is
 * readable, else the installed config file when this build has one and it
 * is readable, else NULL (built-in defaults). A static string. */
const char *config_default_file(void);

/* Point web_dir and clips_dir at the installed directories when they hold
 * their built-in defaults ("web", "clips"), that relative directory does not
 * exist and the installed one does. Call after config_defaults, before a
 * file or flags override them. */
void config_default_dirs(config *cfg);

#endif

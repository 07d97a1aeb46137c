/* cli.h - shared pieces of the bvhd subcommands.
 *
 * Exit statuses: 0 success, 2 bad input or usage (the message on stderr is
 * "file:line: message" for input files), 1 an internal failure.
 */
#ifndef BVHD_CLI_CLI_H
#define BVHD_CLI_CLI_H

#include <jansson.h>
#include <stddef.h>

#include "core/bvh.h"
#include "core/humanoid.h"

enum { CLI_EXIT_OK = 0, CLI_EXIT_FAILURE = 1, CLI_EXIT_USAGE = 2 };

/* Read a whole file into a new NUL-terminated buffer. Returns 0 or prints
 * "path: reason" to stderr and returns -1. */
int cli_read_file(const char *path, char **data_out, size_t *length_out);

/* Read and parse a BVH file. On failure prints "path:line: message" and
 * returns -1. */
int cli_load_clip(const char *path, bvh_clip **clip_out);

/* The clip's name: the file name without directories and ".bvh". New
 * string, caller frees. */
char *cli_clip_name(const char *path);

/* Print a JSON value to stdout followed by a newline, and decref it.
 * Returns CLI_EXIT_OK, or CLI_EXIT_FAILURE when value is NULL or output
 * fails. */
int cli_print_json(json_t *value);

/* Parse a whole decimal integer or finite number; 0 or -1. */
int cli_parse_int(const char *text, int *value);
int cli_parse_double(const char *text, double *value);

/* Print "bvhd SUB: message" plus a hint to stderr; returns CLI_EXIT_USAGE. */
int cli_usage_error(const char *subcommand, const char *format, ...)
    __attribute__((format(printf, 2, 3)));

/* Write `data` to `path` atomically: temporary file, fsync, rename. */
int cli_write_file(const char *path, const char *data, size_t length);

/* Read a humanoid map file (a JSON object of canonical bone -> joint name,
 * as `bvhd humanoid --map` and `bvhd retarget --map-source` take it) into
 * a new array of overrides (caller frees) whose strings point into *root
 * (caller decrefs, also on failure). Returns the count, or -1 after
 * printing "path: reason" to stderr. */
int cli_read_map(const char *path, json_t **root, humanoid_override **overrides_out);

/* The subcommands: argc/argv start at the subcommand's name. */
int cmd_info(int argc, char **argv);
int cmd_humanoid(int argc, char **argv);
int cmd_retarget(int argc, char **argv);
int cmd_fk(int argc, char **argv);
int cmd_convert(int argc, char **argv);
int cmd_export(int argc, char **argv);
int cmd_keyframes(int argc, char **argv);
int cmd_ik(int argc, char **argv);
int cmd_ik_compare(int argc, char **argv);
/* The daemon (bvhd-server's main). */
int cmd_serve(int argc, char **argv);
/* bvhd serve: exec bvhd-server, beside this program, with these options;
 * returns (CLI_EXIT_FAILURE) only when that fails. */
int cmd_serve_launch(int argc, char **argv);
int cmd_vmc(int argc, char **argv);

#endif

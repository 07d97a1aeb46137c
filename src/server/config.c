/* config.c - the key table and the JSON reader.
 *
 * Every error from a config file carries the line and column (1-based,
 * column in characters as jansson counts them) of what it is about: JSON
 * syntax errors take jansson's; an unknown key, a wrong type or a value out
 * of range point at the key or the value. jansson 2.14 keeps no position
 * for a decoded value, so for those a small scanner (below) walks the
 * text, which jansson has already accepted as valid JSON, to the key.
 */
#include "server/config.h"

#include <errno.h>
#include <jansson.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>
#include <unistd.h>

#include "core/names.h"
#include "server/files.h"
#include "server/vmc.h"

/* KEY_STREAM_URL is a string that must be empty, a path or a ws(s) URL
 * (stream_url_valid). */
typedef enum { KEY_STRING, KEY_INT, KEY_LONG, KEY_BOOL, KEY_ORIGINS, KEY_STREAM_URL, KEY_VMC_TARGETS } key_type;

typedef struct {
    const char *name;
    key_type type;
    size_t offset;
    size_t size;          /* strings: buffer size */
    const char *default_text;
    long min, max;        /* numbers */
    const char *doc;
} config_key;

#define FIELD(f) offsetof(config, f), sizeof(((config *)0)->f)

static const config_key keys[] = {
    {"bind", KEY_STRING, FIELD(bind), "127.0.0.1", 0, 0,
     "address the HTTP and WebSocket servers listen on"},
    {"port", KEY_INT, FIELD(port), "8080", 0, 65535, "HTTP port (0 picks a free port)"},
    {"ws_port", KEY_INT, FIELD(ws_port), "8081", 0, 65535,
     "WebSocket port, path /stream (0 picks a free port)"},
    {"clips_dir", KEY_STRING, FIELD(clips_dir), "clips", 0, 0,
     "directory of *.bvh clips loaded at start and kept in step with the store (files "
     "added, replaced or removed are served without a restart); uploads are written here"},
    {"rescan_seconds", KEY_INT, FIELD(rescan_seconds), "10", 0, 86400,
     "rescan clips_dir this often (0 = never); catches what inotify cannot see, such as "
     "other hosts' writes on a network file system. SIGHUP rescans at once"},
    {"watch_inotify", KEY_BOOL, FIELD(watch_inotify), "true", 0, 0,
     "watch clips_dir with inotify: a file closed after writing or moved in is served at "
     "once; false leaves rescans and SIGHUP"},
    {"web_dir", KEY_STRING, FIELD(web_dir), "web", 0, 0, "directory of the static viewer"},
    {"threads", KEY_INT, FIELD(threads), "0", 0, 256,
     "HTTP worker threads (0 = one per core)"},
    {"admin_token", KEY_STRING, FIELD(admin_token), "", 0, 0,
     "bearer token for PUT/DELETE /clips/{id}; empty disables them (forbidden). "
     "The environment variable BVHD_ADMIN_TOKEN overrides it"},
    {"max_ik_body_bytes", KEY_LONG, FIELD(max_ik_body_bytes), "65536", 256, 1L << 30,
     "largest POST /ik body (too_large beyond)"},
    {"max_upload_bytes", KEY_LONG, FIELD(max_upload_bytes), "67108864", 1024, 1L << 40,
     "largest PUT /clips/{id} body (too_large beyond)"},
    {"max_frames_per_request", KEY_INT, FIELD(max_frames_per_request), "1000", 1, 10000000,
     "most frames one GET /clips/{id}/frames may return (limit beyond)"},
    {"max_joints", KEY_INT, FIELD(max_joints), "1024", 1, 1000000,
     "parser limit on joints per clip, End Sites included"},
    {"max_depth", KEY_INT, FIELD(max_depth), "1024", 1, 1000000,
     "parser limit on hierarchy nesting"},
    {"json_precision", KEY_INT, FIELD(json_precision), "7", 3, 17,
     "significant digits of floats in served JSON"},
    {"frame_cache_mb", KEY_INT, FIELD(frame_cache_mb), "64", 0, 1048576,
     "MiB of memory for encoded FRAME JSON kept for GET /clips/{id}/frames and streams (the "
     "texts live in 64 KiB blocks, each counted whole), one LRU across all clips (0 = keep "
     "none); hits, misses and evictions are in /metrics"},
    {"stream_cache_mb", KEY_INT, FIELD(stream_cache_mb), "64", 0, 1048576,
     "MiB of encoded stream messages kept in the frame grids shared by subscriptions without "
     "IK, one LRU across all grids (0 = only the frames being sent)"},
    {"connection_timeout_s", KEY_INT, FIELD(connection_timeout_s), "30", 1, 3600,
     "idle HTTP connections are closed after this many seconds"},
    {"access_log", KEY_BOOL, FIELD(access_log), "true", 0, 0,
     "one line per request on stderr: method, path, status, bytes, microseconds"},
    {"cors_origins", KEY_ORIGINS, FIELD(cors_origins), "[]", 0, CONFIG_MAX_ORIGINS,
     "origins allowed by CORS (exact match, or \"*\"); empty = CORS off"},
    {"ws_max_clients", KEY_INT, FIELD(ws_max_clients), "1024", 1, 100000,
     "WebSocket: most simultaneous clients"},
    {"ws_threads", KEY_INT, FIELD(ws_threads), "0", 0, 64,
     "WebSocket: service threads sending the streams, each with its own connections, timer "
     "and stream_cache_mb / ws_threads of the frame cache (0 = one per online core; 1 = one "
     "thread for every connection)"},
    {"ws_io_uring", KEY_BOOL, FIELD(ws_io_uring), "true", 0, 0,
     "WebSocket: send each thread's batch of frames in one io_uring system call instead of "
     "one send() per frame; false, or a kernel or seccomp profile without io_uring, sends "
     "them one by one through libwebsockets"},
    {"ws_max_message_bytes", KEY_LONG, FIELD(ws_max_message_bytes), "65536", 64, 1L << 24,
     "WebSocket: largest client message (closed with 1008 beyond)"},
    {"ws_idle_timeout_s", KEY_INT, FIELD(ws_idle_timeout_s), "120", 1, 86400,
     "WebSocket: close a connection silent this long (pings keep it alive)"},
    {"ws_max_messages_per_s", KEY_INT, FIELD(ws_max_messages_per_s), "200", 1, 100000,
     "WebSocket: client messages per second before the connection is closed with 1008"},
    {"ws_max_handshakes", KEY_INT, FIELD(ws_max_handshakes), "0", 0, 100000,
     "WebSocket: connections still in their HTTP handshake at once (libwebsockets' header "
     "pool); one more is answered 503 and closed (0 = twice ws_max_clients)"},
    {"ws_handshake_timeout_s", KEY_INT, FIELD(ws_handshake_timeout_s), "5", 1, 3600,
     "WebSocket: a connection that has not completed its handshake this long is closed "
     "(idle and slow connections give their slot back)"},
    {"ws_max_header_bytes", KEY_INT, FIELD(ws_max_header_bytes), "4096", 512, 65535,
     "WebSocket: largest handshake request (request line and headers); a larger one is "
     "refused"},
    {"ws_max_per_address", KEY_INT, FIELD(ws_max_per_address), "256", 0, 100000,
     "WebSocket: most connections (open or in handshake) from one IPv4 address or IPv6 /64; "
     "one more is answered 503 and closed (0 = no cap; behind a proxy every client has the "
     "proxy's address: raise it to ws_max_clients or set 0)"},
    {"public_stream_url", KEY_STREAM_URL, FIELD(public_stream_url), "", 0, 0,
     "where clients reach the stream, reported by /stream-info and /clips as \"url\": empty = "
     "ws://PAGE_HOST:ws_port/stream; a path such as \"/stream\" = the page's own origin (wss: "
     "under https:, for a TLS proxy in front); a ws:// or wss:// URL = as given"},
    {"vmc_targets", KEY_VMC_TARGETS, FIELD(vmc_targets), "[]", 0, CONFIG_MAX_VMC_TARGETS,
     "VMC receivers (\"HOST:PORT\", IPv6 as \"[ADDRESS]:PORT\") a stream client may mirror its "
     "subscription to with {\"type\":\"vmc\",\"to\"} (exact match; docs/VMC.md); empty = "
     "VMC off"},
};

#define KEY_COUNT (sizeof keys / sizeof keys[0])

static const config_key *find_key(const char *name)
{
    for (size_t i = 0; i < KEY_COUNT; i++)
        if (strcmp(keys[i].name, name) == 0)
            return &keys[i];
    return NULL;
}

static const char *key_name_at(const void *context, int index)
{
    (void)context;
    return keys[index].name;
}

/* "unknown config key 'prot'; did you mean 'port'?" (no suggestion when no
 * key is close). */
static int unknown_key(const char *name, int line, int column, bvhd_error *err)
{
    int closest = names_closest(name, key_name_at, NULL, (int)KEY_COUNT);
    if (closest < 0)
        return bvhd_error_set(err, BVHD_E_ARGUMENT, line, column, "unknown config key '%s'", name);
    return bvhd_error_set(err, BVHD_E_ARGUMENT, line, column,
                          "unknown config key '%s'; did you mean '%s'?", name, keys[closest].name);
}

/* ---- where a key or value is in the text --------------------------------
 * The text is valid JSON (jansson parsed it), so the scanner only has to
 * skip strings (with their escapes) and count nesting. */

typedef struct {
    const char *text;
    size_t length;
} json_text;

static bool is_json_space(char c)
{
    return c == ' ' || c == '\t' || c == '\n' || c == '\r';
}

static size_t skip_json_space(const json_text *j, size_t i)
{
    while (i < j->length && is_json_space(j->text[i]))
        i++;
    return i;
}

/* Offset just past the string whose opening quote is at i. */
static size_t skip_string(const json_text *j, size_t i)
{
    for (i++; i < j->length && j->text[i] != '"'; i++)
        if (j->text[i] == '\\')
            i++;
    return i < j->length ? i + 1 : j->length;
}

static int hex_value(char c)
{
    return c >= '0' && c <= '9' ? c - '0' : c >= 'a' && c <= 'f' ? c - 'a' + 10
         : c >= 'A' && c <= 'F' ? c - 'A' + 10 : -1;
}

static unsigned read_hex4(const json_text *j, size_t i)
{
    unsigned v = 0;
    for (size_t k = 0; k < 4; k++) {
        int h = i + k < j->length ? hex_value(j->text[i + k]) : -1;
        v = v * 16 + (unsigned)(h < 0 ? 0 : h);
    }
    return v;
}

/* Whether the string whose opening quote is at i decodes to `name`. */
static bool string_equals(const json_text *j, size_t i, const char *name)
{
    size_t at = 0, name_length = strlen(name);
    for (i++; i < j->length && j->text[i] != '"';) {
        char bytes[4];
        size_t count = 1;
        char c = j->text[i++];
        if (c != '\\') {
            bytes[0] = c;
        } else if (i < j->length && j->text[i] != 'u') {
            char e = j->text[i++];
            bytes[0] = e == 'b' ? '\b' : e == 'f' ? '\f' : e == 'n' ? '\n' : e == 'r' ? '\r'
                     : e == 't' ? '\t' : e;
        } else {
            unsigned code = read_hex4(j, i + 1);
            i += 5;
            if (code >= 0xD800 && code < 0xDC00 && i + 1 < j->length && j->text[i] == '\\') {
                code = 0x10000 + ((code - 0xD800) << 10) + (read_hex4(j, i + 2) - 0xDC00);
                i += 6;
            }
            if (code < 0x80) {
                bytes[0] = (char)code;
            } else if (code < 0x800) {
                bytes[0] = (char)(0xC0 | code >> 6), bytes[1] = (char)(0x80 | (code & 0x3F));
                count = 2;
            } else if (code < 0x10000) {
                bytes[0] = (char)(0xE0 | code >> 12), bytes[1] = (char)(0x80 | ((code >> 6) & 0x3F));
                bytes[2] = (char)(0x80 | (code & 0x3F));
                count = 3;
            } else {
                bytes[0] = (char)(0xF0 | code >> 18), bytes[1] = (char)(0x80 | ((code >> 12) & 0x3F));
                bytes[2] = (char)(0x80 | ((code >> 6) & 0x3F)), bytes[3] = (char)(0x80 | (code & 0x3F));
                count = 4;
            }
        }
        if (at + count > name_length || memcmp(name + at, bytes, count) != 0)
            return false;
        at += count;
    }
    return at == name_length;
}

/* Offsets of the key `name` of the top-level object (its opening quote)
 * and of the first byte of its value; false when it is not there. */
static bool find_key_in_text(const json_text *j, const char *name, size_t *key_at, size_t *value_at)
{
    int depth = 0;
    for (size_t i = 0; i < j->length;) {
        char c = j->text[i];
        if (c == '"') {
            size_t after = skip_string(j, i);
            size_t colon = skip_json_space(j, after);
            if (depth == 1 && colon < j->length && j->text[colon] == ':' &&
                string_equals(j, i, name)) {
                *key_at = i;
                *value_at = skip_json_space(j, colon + 1);
                return true;
            }
            i = after;
            continue;
        }
        if (c == '{' || c == '[')
            depth++;
        else if (c == '}' || c == ']')
            depth--;
        i++;
    }
    return false;
}

/* Offset of item `index` of the array that starts at `at`, or `at`. */
static size_t find_item_in_text(const json_text *j, size_t at, size_t index)
{
    if (at >= j->length || j->text[at] != '[')
        return at;
    int depth = 0;
    size_t item = 0;
    for (size_t i = at; i < j->length;) {
        char c = j->text[i];
        if (c == '"') {
            i = skip_string(j, i);
            continue;
        }
        if (c == '[' || c == '{')
            depth++;
        else if (c == ']' || c == '}')
            depth--;
        if (depth == 0)
            break;
        if (depth == 1 && (c == '[' || c == ',') && item++ == index)
            return skip_json_space(j, i + 1);
        i++;
    }
    return at;
}

/* 1-based line and column of a byte offset: lines end at LF, columns count
 * characters (UTF-8 continuation bytes are not counted), as jansson does. */
static void line_and_column(const json_text *j, size_t offset, int *line, int *column)
{
    *line = 1;
    *column = 1;
    for (size_t i = 0; i < offset && i < j->length; i++) {
        unsigned char c = (unsigned char)j->text[i];
        if (c == '\n') {
            (*line)++;
            *column = 1;
        } else if ((c & 0xC0) != 0x80) {
            (*column)++;
        }
    }
}

/* Move an error's position to a byte offset of the text. */
static void place_error(const json_text *j, size_t offset, bvhd_error *err)
{
    if (err == NULL)
        return;
    line_and_column(j, offset, &err->line, &err->column);
}

static int set_number(config *cfg, const config_key *key, long long v, bvhd_error *err)
{
    if (v < key->min || v > key->max)
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0, "config key '%s': %lld is outside %ld .. %ld",
                              key->name, v, key->min, key->max);
    char *field = (char *)cfg + key->offset;
    if (key->type == KEY_INT)
        *(int *)field = (int)v;
    else
        *(long *)field = (long)v;
    return 0;
}

/* Whether text is a public stream URL: empty, a path ("/..." but not
 * "//...", which a browser reads as another host), or "ws://HOST..." /
 * "wss://HOST..." (scheme in any case); no spaces or control characters. */
static bool stream_url_valid(const char *text)
{
    for (const unsigned char *c = (const unsigned char *)text; *c; c++)
        if (*c <= ' ' || *c == 0x7F)
            return false;
    if (text[0] == '\0')
        return true;
    if (text[0] == '/')
        return text[1] != '/';
    size_t scheme = strncasecmp(text, "ws://", 5) == 0    ? 5
                  : strncasecmp(text, "wss://", 6) == 0 ? 6
                                                         : 0;
    return scheme > 0 && text[scheme] != '\0' && text[scheme] != '/';
}

static int set_string(config *cfg, const config_key *key, const char *text, bvhd_error *err)
{
    if (strlen(text) >= key->size)
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0, "config key '%s': value longer than %zu bytes",
                              key->name, key->size - 1);
    if (key->type == KEY_STREAM_URL && !stream_url_valid(text))
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0,
                              "config key '%s' must be empty, a path starting with '/' or a ws:// or "
                              "wss:// URL", key->name);
    strcpy((char *)cfg + key->offset, text);
    return 0;
}

/* Apply one JSON value to a key. */
static int apply_json(config *cfg, const config_key *key, json_t *value, bvhd_error *err)
{
    switch (key->type) {
    case KEY_STRING:
    case KEY_STREAM_URL:
        if (!json_is_string(value))
            return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0, "config key '%s' must be a string",
                                  key->name);
        return set_string(cfg, key, json_string_value(value), err);
    case KEY_INT:
    case KEY_LONG:
        if (!json_is_integer(value))
            return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0, "config key '%s' must be an integer",
                                  key->name);
        return set_number(cfg, key, json_integer_value(value), err);
    case KEY_BOOL:
        if (!json_is_boolean(value))
            return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0, "config key '%s' must be true or false",
                                  key->name);
        *(bool *)((char *)cfg + key->offset) = json_is_true(value);
        return 0;
    case KEY_ORIGINS: {
        if (!json_is_array(value) || json_array_size(value) > CONFIG_MAX_ORIGINS)
            return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0,
                                  "config key '%s' must be an array of at most %d strings",
                                  key->name, CONFIG_MAX_ORIGINS);
        size_t i;
        json_t *item;
        json_array_foreach(value, i, item) {
            if (!json_is_string(item) || strlen(json_string_value(item)) >= 256)
                return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0,
                                      "config key '%s'[%zu] must be a string of under 256 bytes",
                                      key->name, i);
        }
        cfg->cors_origin_count = (int)json_array_size(value);
        json_array_foreach(value, i, item) strcpy(cfg->cors_origins[i], json_string_value(item));
        return 0;
    }
    case KEY_VMC_TARGETS: {
        if (!json_is_array(value) || json_array_size(value) > CONFIG_MAX_VMC_TARGETS)
            return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0,
                                  "config key '%s' must be an array of at most %d \"HOST:PORT\" "
                                  "strings", key->name, CONFIG_MAX_VMC_TARGETS);
        size_t i;
        json_t *item;
        json_array_foreach(value, i, item) {
            char host[VMC_HOST_MAX + 1];
            int port;
            if (!json_is_string(item) || strlen(json_string_value(item)) >= 256 ||
                vmc_target_parse(json_string_value(item), host, &port))
                return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0,
                                      "config key '%s'[%zu] must be \"HOST:PORT\" (a port "
                                      "1-65535; IPv6 as \"[ADDRESS]:PORT\")", key->name, i);
        }
        cfg->vmc_target_count = (int)json_array_size(value);
        json_array_foreach(value, i, item) strcpy(cfg->vmc_targets[i], json_string_value(item));
        return 0;
    }
    }
    return BVHD_E_INTERNAL;
}

void config_defaults(config *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    for (size_t i = 0; i < KEY_COUNT; i++) {
        json_error_t error;
        json_t *value = json_loads(keys[i].default_text, JSON_DECODE_ANY, &error);
        if (value == NULL) { /* a string default is not JSON: take it as text */
            set_string(cfg, &keys[i], keys[i].default_text, NULL);
            continue;
        }
        bool text_key = keys[i].type == KEY_STRING || keys[i].type == KEY_STREAM_URL;
        if (text_key && !json_is_string(value))
            set_string(cfg, &keys[i], keys[i].default_text, NULL);
        else
            apply_json(cfg, &keys[i], value, NULL);
        json_decref(value);
    }
}

int config_load_file(config *cfg, const char *path, bvhd_error *err)
{
    char *text;
    size_t length;
    if (files_read_all(path, &text, &length))
        return bvhd_error_set(err, BVHD_E_IO, 0, 0, "%s", strerror(errno));
    json_text j = {text, length};
    json_error_t error;
    json_t *root = json_loadb(text, length, JSON_REJECT_DUPLICATES, &error);
    if (root == NULL) {
        free(text);
        return bvhd_error_set(err, BVHD_E_ARGUMENT, error.line > 0 ? error.line : 1,
                              error.column > 0 ? error.column : 1, "%s", error.text);
    }
    int rc = 0;
    if (!json_is_object(root)) {
        rc = bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0, "the config must be a JSON object");
        place_error(&j, skip_json_space(&j, 0), err);
    }
    const char *name;
    json_t *value;
    if (rc == 0) {
        json_object_foreach(root, name, value) {
            if (name[0] == '_')
                continue; /* "_comment" and similar keys are documentation */
            size_t key_at = 0, value_at = 0;
            bool found = find_key_in_text(&j, name, &key_at, &value_at);
            int line = 1, column = 1;
            const config_key *key = find_key(name);
            if (key == NULL) {
                if (found)
                    line_and_column(&j, key_at, &line, &column);
                rc = unknown_key(name, line, column, err);
                break;
            }
            bvhd_error local = {0};
            rc = apply_json(cfg, key, value, &local);
            if (rc) {
                /* point at the value, or at the item of an array it is about */
                size_t at = value_at;
                size_t item;
                const char *bracket = strstr(local.message, "'[");
                if (bracket && sscanf(bracket + 2, "%zu]", &item) == 1)
                    at = find_item_in_text(&j, value_at, item);
                if (found)
                    place_error(&j, at, &local);
                else
                    local.line = 1, local.column = 1;
                if (err && err->code == 0)
                    *err = local;
                break;
            }
        }
    }
    json_decref(root);
    free(text);
    return rc;
}

int config_set(config *cfg, const char *name, const char *text, bvhd_error *err)
{
    const config_key *key = find_key(name);
    if (key == NULL)
        return unknown_key(name, 0, 0, err);
    if (key->type == KEY_STRING || key->type == KEY_STREAM_URL)
        return set_string(cfg, key, text, err);
    if (key->type == KEY_INT || key->type == KEY_LONG) {
        char *end;
        errno = 0;
        long long v = strtoll(text, &end, 10);
        if (end == text || *end || errno)
            return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0, "'%s' for %s is not a whole number",
                                  text, name);
        return set_number(cfg, key, v, err);
    }
    return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0, "config key '%s' cannot be set from a flag",
                          name);
}

void config_print_keys(void *file)
{
    FILE *out = file;
    for (size_t i = 0; i < KEY_COUNT; i++) {
        static const char *const type_names[] = {"string", "integer", "integer", "boolean",
                                                 "array of strings", "string",
                                                 "array of strings"};
        fprintf(out, "  %-24s %-16s default %s\n      %s\n", keys[i].name,
                type_names[keys[i].type], keys[i].type == KEY_STRING || keys[i].type == KEY_STREAM_URL
                                              ? (keys[i].default_text[0] ? keys[i].default_text : "\"\"")
                                              : keys[i].default_text,
                keys[i].doc);
    }
#ifdef BVHD_INSTALLED_CONFIG
    fprintf(out, "installed paths (used when the working directory has no config/bvhd.json, "
                 "web or clips):\n  config %s\n  web    %s\n  clips  %s\n",
            BVHD_INSTALLED_CONFIG, BVHD_INSTALLED_WEB, BVHD_INSTALLED_CLIPS);
#endif
}

/* ---- defaults of an installed binary ----------------------------------------
 * make install compiles this file with -DBVHD_INSTALLED_CONFIG="...",
 * -DBVHD_INSTALLED_WEB="..." and -DBVHD_INSTALLED_CLIPS="..." (absolute paths
 * without DESTDIR); any other build defines none of them. */

#ifdef BVHD_INSTALLED_CONFIG
static bool is_directory(const char *path)
{
    struct stat st;
    return stat(path, &st) == 0 && S_ISDIR(st.st_mode);
}
#endif

const char *config_default_file(void)
{
    static const char local_config[] = "config/bvhd.json";
    if (access(local_config, R_OK) == 0)
        return local_config;
#ifdef BVHD_INSTALLED_CONFIG
    if (access(BVHD_INSTALLED_CONFIG, R_OK) == 0)
        return BVHD_INSTALLED_CONFIG;
#endif
    return NULL;
}

void config_default_dirs(config *cfg)
{
#ifdef BVHD_INSTALLED_CONFIG
    static const struct {
        size_t offset, size;
        const char *relative, *installed;
    } dirs[] = {
        {FIELD(web_dir), "web", BVHD_INSTALLED_WEB},
        {FIELD(clips_dir), "clips", BVHD_INSTALLED_CLIPS},
    };
    for (size_t i = 0; i < sizeof dirs / sizeof dirs[0]; i++) {
        char *field = (char *)cfg + dirs[i].offset;
        if (strcmp(field, dirs[i].relative) == 0 && !is_directory(dirs[i].relative) &&
            is_directory(dirs[i].installed) && strlen(dirs[i].installed) < dirs[i].size)
            strcpy(field, dirs[i].installed);
    }
#else
    (void)cfg;
#endif
}

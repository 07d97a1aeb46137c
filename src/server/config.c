/* config.c - the key table and the JSON reader. */
#include "server/config.h"

#include <errno.h>
#include <jansson.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef enum { KEY_STRING, KEY_INT, KEY_LONG, KEY_BOOL, KEY_ORIGINS } key_type;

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
     "directory of *.bvh clips loaded at start; uploads are written here"},
    {"web_dir", KEY_STRING, FIELD(web_dir), "web", 0, 0, "directory of the static viewer"},
    {"threads", KEY_INT, FIELD(threads), "0", 0, 256,
     "HTTP worker threads (0 = one per core)"},
    {"admin_token", KEY_STRING, FIELD(admin_token), "", 0, 0,
     "bearer token for PUT/DELETE /clips/{id}; empty disables them (403). "
     "The environment variable BVHD_ADMIN_TOKEN overrides it"},
    {"max_ik_body_bytes", KEY_LONG, FIELD(max_ik_body_bytes), "65536", 256, 1L << 30,
     "largest POST /ik body (413 beyond)"},
    {"max_upload_bytes", KEY_LONG, FIELD(max_upload_bytes), "67108864", 1024, 1L << 40,
     "largest PUT /clips/{id} body (413 beyond)"},
    {"max_frames_per_request", KEY_INT, FIELD(max_frames_per_request), "1000", 1, 10000000,
     "most frames one GET /clips/{id}/frames may return (400 beyond)"},
    {"max_joints", KEY_INT, FIELD(max_joints), "1024", 1, 1000000,
     "parser limit on joints per clip, End Sites included"},
    {"max_depth", KEY_INT, FIELD(max_depth), "1024", 1, 1000000,
     "parser limit on hierarchy nesting"},
    {"json_precision", KEY_INT, FIELD(json_precision), "7", 3, 17,
     "significant digits of floats in served JSON"},
    {"connection_timeout_s", KEY_INT, FIELD(connection_timeout_s), "30", 1, 3600,
     "idle HTTP connections are closed after this many seconds"},
    {"access_log", KEY_BOOL, FIELD(access_log), "true", 0, 0,
     "one line per request on stderr: method, path, status, bytes, microseconds"},
    {"cors_origins", KEY_ORIGINS, FIELD(cors_origins), "[]", 0, CONFIG_MAX_ORIGINS,
     "origins allowed by CORS (exact match, or \"*\"); empty = CORS off"},
    {"ws_max_clients", KEY_INT, FIELD(ws_max_clients), "1024", 1, 100000,
     "WebSocket: most simultaneous clients"},
    {"ws_max_message_bytes", KEY_LONG, FIELD(ws_max_message_bytes), "65536", 64, 1L << 24,
     "WebSocket: largest client message (closed with 1008 beyond)"},
    {"ws_idle_timeout_s", KEY_INT, FIELD(ws_idle_timeout_s), "120", 1, 86400,
     "WebSocket: close a connection silent this long (pings keep it alive)"},
    {"ws_max_messages_per_s", KEY_INT, FIELD(ws_max_messages_per_s), "200", 1, 100000,
     "WebSocket: client messages per second before the connection is closed with 1008"},
};

#define KEY_COUNT (sizeof keys / sizeof keys[0])

static const config_key *find_key(const char *name)
{
    for (size_t i = 0; i < KEY_COUNT; i++)
        if (strcmp(keys[i].name, name) == 0)
            return &keys[i];
    return NULL;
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

static int set_string(config *cfg, const config_key *key, const char *text, bvhd_error *err)
{
    if (strlen(text) >= key->size)
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0, "config key '%s': value longer than %zu bytes",
                              key->name, key->size - 1);
    strcpy((char *)cfg + key->offset, text);
    return 0;
}

/* Apply one JSON value to a key. */
static int apply_json(config *cfg, const config_key *key, json_t *value, bvhd_error *err)
{
    switch (key->type) {
    case KEY_STRING:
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
        if (keys[i].type == KEY_STRING && !json_is_string(value))
            set_string(cfg, &keys[i], keys[i].default_text, NULL);
        else
            apply_json(cfg, &keys[i], value, NULL);
        json_decref(value);
    }
}

int config_load_file(config *cfg, const char *path, bvhd_error *err)
{
    json_error_t error;
    json_t *root = json_load_file(path, JSON_REJECT_DUPLICATES, &error);
    if (root == NULL)
        return bvhd_error_set(err, BVHD_E_ARGUMENT, error.line > 0 ? error.line : 0,
                              error.column > 0 ? error.column : 0, "%s", error.text);
    if (!json_is_object(root)) {
        json_decref(root);
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 1, 0, "the config must be a JSON object");
    }
    const char *name;
    json_t *value;
    int rc = 0;
    json_object_foreach(root, name, value) {
        if (name[0] == '_')
            continue; /* "_comment" and similar keys are documentation */
        const config_key *key = find_key(name);
        if (key == NULL) {
            rc = bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0, "unknown config key '%s'", name);
            break;
        }
        rc = apply_json(cfg, key, value, err);
        if (rc)
            break;
    }
    json_decref(root);
    return rc;
}

int config_set(config *cfg, const char *name, const char *text, bvhd_error *err)
{
    const config_key *key = find_key(name);
    if (key == NULL)
        return bvhd_error_set(err, BVHD_E_ARGUMENT, 0, 0, "unknown config key '%s'", name);
    if (key->type == KEY_STRING)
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
                                                 "array of strings"};
        fprintf(out, "  %-24s %-16s default %s\n      %s\n", keys[i].name,
                type_names[keys[i].type], keys[i].type == KEY_STRING
                                              ? (keys[i].default_text[0] ? keys[i].default_text : "\"\"")
                                              : keys[i].default_text,
                keys[i].doc);
    }
}

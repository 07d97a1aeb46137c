/* cli.c - file reading, clip loading and output shared by subcommands. */
#include "cli/cli.h"

#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "api/encode.h"
#include "core/number.h"
#include "server/atomic_file.h"

int cli_read_file(const char *path, char **data_out, size_t *length_out)
{
    *data_out = NULL;
    FILE *file = fopen(path, "rb");
    if (file == NULL) {
        fprintf(stderr, "%s: %s\n", path, strerror(errno));
        return -1;
    }
    size_t capacity = 1 << 16, length = 0;
    char *data = malloc(capacity);
    while (data) {
        size_t got = fread(data + length, 1, capacity - length - 1, file);
        length += got;
        if (length + 1 < capacity)
            break;
        char *grown = capacity < SIZE_MAX / 2 ? realloc(data, capacity * 2) : NULL;
        if (grown == NULL) {
            free(data);
            data = NULL;
            break;
        }
        data = grown;
        capacity *= 2;
    }
    int failed = data == NULL || ferror(file);
    fclose(file);
    if (failed) {
        fprintf(stderr, "%s: %s\n", path, data ? "read error" : "out of memory");
        free(data);
        return -1;
    }
    data[length] = '\0';
    *data_out = data;
    *length_out = length;
    return 0;
}

int cli_load_clip(const char *path, bvh_clip **clip_out)
{
    char *text;
    size_t length;
    if (cli_read_file(path, &text, &length))
        return -1;
    bvhd_error err = {0};
    int rc = bvh_parse(text, length, NULL, clip_out, &err);
    free(text);
    if (rc) {
        fprintf(stderr, "%s:%d: %s\n", path, err.line, err.message);
        return -1;
    }
    return 0;
}

char *cli_clip_name(const char *path)
{
    const char *base = strrchr(path, '/');
    base = base ? base + 1 : path;
    size_t length = strlen(base);
    if (length > 4 && strcmp(base + length - 4, ".bvh") == 0)
        length -= 4;
    char *name = malloc(length + 1);
    if (name) {
        memcpy(name, base, length);
        name[length] = '\0';
    }
    return name;
}

int cli_print_json(json_t *value)
{
    if (value == NULL) {
        fprintf(stderr, "bvhd: out of memory while encoding JSON\n");
        return CLI_EXIT_FAILURE;
    }
    int rc = json_dumpf(value, stdout, API_JSON_FLAGS);
    json_decref(value);
    if (rc || fputc('\n', stdout) == EOF || fflush(stdout)) {
        fprintf(stderr, "bvhd: writing output failed\n");
        return CLI_EXIT_FAILURE;
    }
    return CLI_EXIT_OK;
}

int cli_parse_int(const char *text, int *value)
{
    char *end;
    errno = 0;
    long v = strtol(text, &end, 10);
    if (end == text || *end != '\0' || errno || v < INT_MIN || v > INT_MAX)
        return -1;
    *value = (int)v;
    return 0;
}

int cli_parse_double(const char *text, double *value)
{
    size_t length = strlen(text);
    const char *end = number_parse(text, text + length, value);
    if (end != text + length || length == 0 || !isfinite(*value))
        return -1;
    return 0;
}

int cli_usage_error(const char *subcommand, const char *format, ...)
{
    fprintf(stderr, "bvhd %s: ", subcommand);
    va_list args;
    va_start(args, format);
    vfprintf(stderr, format, args);
    va_end(args);
    fprintf(stderr, "\n(see 'bvhd %s --help')\n", subcommand);
    return CLI_EXIT_USAGE;
}

int cli_write_file(const char *path, const char *data, size_t length)
{
    if (atomic_file_write(path, data, length)) {
        fprintf(stderr, "%s: %s\n", path, strerror(errno));
        return -1;
    }
    return 0;
}

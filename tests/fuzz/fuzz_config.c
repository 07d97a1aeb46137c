/* fuzz_config.c - libFuzzer target: the config loader (server/config.c).
 *
 * An input is a config file: written to one temporary file per process
 * and read by config_load_file over the defaults, as `bvhd serve --config`
 * does. An input starting with "--\n" is instead lines of KEY=VALUE given
 * to config_set, as command-line flags are. The loader must either accept
 * the file with every field inside its table's range, or refuse it with a
 * message and a line inside the file. Seeds: tests/fuzz/corpus/config/;
 * tests/api/test_fuzz_replay.c replays them and tests/data/fuzz/config/. */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "server/config.h"

static char fuzz_config_path[64];

/* The process's temporary file, made on first use and removed at exit. */
static void fuzz_config_remove(void)
{
    unlink(fuzz_config_path);
}

static const char *fuzz_config_file(const uint8_t *data, size_t size)
{
    if (fuzz_config_path[0] == '\0') {
        snprintf(fuzz_config_path, sizeof fuzz_config_path, "/tmp/bvhd-fuzz-config-XXXXXX");
        int fd = mkstemp(fuzz_config_path);
        if (fd < 0)
            abort();
        close(fd);
        atexit(fuzz_config_remove);
    }
    FILE *file = fopen(fuzz_config_path, "wb");
    if (file == NULL || (size && fwrite(data, 1, size, file) != size) || fclose(file))
        abort();
    return fuzz_config_path;
}

static void fuzz_config_check(const config *cfg)
{
    if (cfg->port < 0 || cfg->port > 65535 || cfg->ws_port < 0 || cfg->ws_port > 65535 ||
        cfg->cors_origin_count < 0 || cfg->cors_origin_count > CONFIG_MAX_ORIGINS ||
        cfg->vmc_target_count < 0 || cfg->vmc_target_count > CONFIG_MAX_VMC_TARGETS ||
        cfg->json_precision < 3 || cfg->json_precision > 17 || cfg->threads < 0)
        abort();
    const char *texts[] = {cfg->bind, cfg->clips_dir, cfg->web_dir, cfg->admin_token,
                           cfg->public_stream_url};
    size_t sizes[] = {sizeof cfg->bind, sizeof cfg->clips_dir, sizeof cfg->web_dir,
                      sizeof cfg->admin_token, sizeof cfg->public_stream_url};
    for (size_t i = 0; i < sizeof texts / sizeof texts[0]; i++)
        if (memchr(texts[i], '\0', sizes[i]) == NULL)
            abort();
}

static void fuzz_config_flags(const uint8_t *data, size_t size, config *cfg)
{
    char *text = malloc(size + 1);
    if (text == NULL)
        return;
    memcpy(text, data, size);
    text[size] = '\0';
    for (char *line = text, *next; line; line = next) {
        next = strchr(line, '\n');
        if (next)
            *next++ = '\0';
        char *eq = strchr(line, '=');
        if (eq == NULL)
            continue;
        *eq = '\0';
        bvhd_error err = {0};
        if (config_set(cfg, line, eq + 1, &err) && (err.code == 0 || err.message[0] == '\0'))
            abort();
    }
    free(text);
}

int fuzz_config_one(const uint8_t *data, size_t size);
int fuzz_config_one(const uint8_t *data, size_t size)
{
    config *cfg = malloc(sizeof *cfg);
    if (cfg == NULL)
        return 0;
    config_defaults(cfg);
    if (size >= 3 && memcmp(data, "--\n", 3) == 0) {
        fuzz_config_flags(data + 3, size - 3, cfg);
    } else {
        bvhd_error err = {0};
        int rc = config_load_file(cfg, fuzz_config_file(data, size), &err);
        if (rc) {
            int lines = 1;
            for (size_t i = 0; i < size; i++)
                lines += data[i] == '\n';
            if (err.code == 0 || err.message[0] == '\0' || err.line < 0 || err.line > lines ||
                err.column < 0)
                abort();
        }
    }
    fuzz_config_check(cfg);
    free(cfg);
    return 0;
}

#ifndef BVHD_FUZZ_REPLAY
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    return fuzz_config_one(data, size);
}
#endif

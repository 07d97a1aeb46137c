/* cmd_serve.c - bvhd serve: the daemon. */
#include <getopt.h>
#include <limits.h>
#include <malloc.h>
#include <pthread.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "cli/cli.h"
#include "server/config.h"
#include "server/http.h"
#include "server/library.h"
#include "server/metrics.h"
#include "server/store.h"
#include "server/stream.h"
#include "server/watch.h"

static const char serve_help[] =
    "usage: bvhd serve [--config FILE] [--clips DIR] [--bind ADDR] [--port N]\n"
    "                  [--ws-port N] [--web DIR] [--threads N]\n"
    "\n"
    "Serve the clips of a directory over HTTP (JSON API and the browser viewer).\n"
    "With no --config, config/bvhd.json is read when it exists (an installed\n"
    "bvhd falls back to its installed paths, see --help-config). Flags override\n"
    "the file. The admin token for uploads comes from the config's admin_token\n"
    "or the environment variable BVHD_ADMIN_TOKEN (never from a flag).\n"
    "SIGINT or SIGTERM stops the server after in-flight requests finish.\n"
    "Files added, replaced or removed in the clips directory are served without\n"
    "a restart (inotify, a rescan every rescan_seconds); SIGHUP rescans at once.\n"
    "\n"
    "  --config FILE   JSON config file (see 'bvhd serve --help-config')\n"
    "  --clips DIR     clips directory (config key clips_dir)\n"
    "  --bind ADDR     listen address (bind)\n"
    "  --port N        HTTP port, 0 for any free port (port)\n"
    "  --ws-port N     WebSocket port (ws_port)\n"
    "  --web DIR       static viewer directory (web_dir)\n"
    "  --threads N     HTTP worker threads, 0 = one per core (threads)\n"
    "  --help-config   list every config key with its default\n";

/* The daemon's allocator policy (glibc; left alone when GLIBC_TUNABLES says
 * otherwise). Measured with the 23 shared clips (docs/BENCHMARKS.md): a
 * fixed mmap threshold. glibc raises its threshold to the largest mmapped
 * block freed, so after the first clip's file text (2.7 MB) every later text
 * and motion array came from the heap, and the freed texts stayed resident
 * as holes between clips (1.9 MB of 20.8 loaded). Fixed, every block of
 * 128 KiB and more is its own mapping, given back on free.
 * The arenas are glibc's (one per thread, up to 8 per core). One arena
 * (M_ARENA_MAX 1) once kept the HTTP workers' freed frame texts from staying
 * in arenas of their own; since the frame cache trims after evicting
 * (frame_cache.c), one arena or many measure the same resident memory, and
 * one arena made every thread's malloc that misses its tcache wait on one
 * lock: POST /ik served 51-52 k req/s with one arena and 66-70 k with two
 * or more (wrk -t2 -c16, four alternated rounds). */
static void serve_malloc_policy(void)
{
#ifdef M_MMAP_THRESHOLD
    const char *tunables = getenv("GLIBC_TUNABLES");
    if (tunables && strstr(tunables, "glibc.malloc."))
        return;
    mallopt(M_MMAP_THRESHOLD, 128 * 1024);
#endif
}

int cmd_serve(int argc, char **argv)
{
    static const struct option options[] = {
        {"config", required_argument, NULL, 'c'}, {"clips", required_argument, NULL, 'C'},
        {"bind", required_argument, NULL, 'b'},   {"port", required_argument, NULL, 'p'},
        {"ws-port", required_argument, NULL, 'w'}, {"web", required_argument, NULL, 'W'},
        {"threads", required_argument, NULL, 't'}, {"help", no_argument, NULL, 'h'},
        {"help-config", no_argument, NULL, 'H'},  {NULL, 0, NULL, 0},
    };
    static const struct {
        int flag;
        const char *key;
    } flag_keys[] = {{'C', "clips_dir"}, {'b', "bind"}, {'p', "port"}, {'w', "ws_port"},
                     {'W', "web_dir"},   {'t', "threads"}};
    const char *config_path = NULL;
    struct {
        const char *key, *value;
    } overrides[16];
    int override_count = 0;
    optind = 1;
    opterr = 0;
    int c;
    while ((c = getopt_long(argc, argv, ":h", options, NULL)) != -1) {
        if (c == 'h') {
            fputs(serve_help, stdout);
            return CLI_EXIT_OK;
        }
        if (c == 'H') {
            printf("config keys (JSON file; flags override):\n");
            config_print_keys(stdout);
            return CLI_EXIT_OK;
        }
        if (c == 'c') {
            config_path = optarg;
            continue;
        }
        if (c == ':')
            return cli_usage_error("serve", "%s needs a value", argv[optind - 1]);
        const char *key = NULL;
        for (size_t i = 0; i < sizeof flag_keys / sizeof flag_keys[0]; i++)
            if (flag_keys[i].flag == c)
                key = flag_keys[i].key;
        if (key == NULL)
            return cli_usage_error("serve", "unknown option '%s'", argv[optind - 1]);
        if (override_count < 16) {
            overrides[override_count].key = key;
            overrides[override_count].value = optarg;
            override_count++;
        }
    }
    if (optind != argc)
        return cli_usage_error("serve", "unexpected argument '%s'", argv[optind]);

    config cfg;
    config_defaults(&cfg);
    config_default_dirs(&cfg); /* an installed binary's web and clips, see config.h */
    bvhd_error err = {0};
    if (config_path == NULL)
        config_path = config_default_file();
    if (config_path && config_load_file(&cfg, config_path, &err)) {
        if (err.line > 0) /* about the text: FILE:LINE:COLUMN */
            fprintf(stderr, "%s:%d:%d: %s\n", config_path, err.line, err.column, err.message);
        else /* the file could not be read */
            fprintf(stderr, "%s: %s\n", config_path, err.message);
        return CLI_EXIT_USAGE;
    }
    for (int i = 0; i < override_count; i++)
        if (config_set(&cfg, overrides[i].key, overrides[i].value, &err)) {
            fprintf(stderr, "bvhd serve: %s\n", err.message);
            return CLI_EXIT_USAGE;
        }
    const char *env_token = getenv("BVHD_ADMIN_TOKEN");
    if (env_token && env_token[0]) {
        if (strlen(env_token) >= sizeof cfg.admin_token) {
            fprintf(stderr, "bvhd serve: BVHD_ADMIN_TOKEN is longer than %zu bytes\n",
                    sizeof cfg.admin_token - 1);
            return CLI_EXIT_USAGE;
        }
        strcpy(cfg.admin_token, env_token);
    }

    /* signals: handled by sigwait in this thread only */
    sigset_t stop_signals;
    sigemptyset(&stop_signals);
    sigaddset(&stop_signals, SIGINT);
    sigaddset(&stop_signals, SIGTERM);
    sigaddset(&stop_signals, SIGHUP);
    pthread_sigmask(SIG_BLOCK, &stop_signals, NULL);
    signal(SIGPIPE, SIG_IGN);
    /* a write past RLIMIT_FSIZE fails with EFBIG (507 for an upload)
     * instead of killing the daemon */
    signal(SIGXFSZ, SIG_IGN);

    serve_malloc_policy(); /* before the first thread or clip */
    metrics stats;
    metrics_init(&stats);
    store *clips = store_new(cfg.json_precision);
    if (clips == NULL) {
        fprintf(stderr, "bvhd: out of memory\n");
        return CLI_EXIT_FAILURE;
    }
    store_set_frame_cache_bytes(clips, (size_t)cfg.frame_cache_mb << 20);
    library *lib = library_new(clips, &cfg, &stats);
    if (lib == NULL || library_scan(lib, library_now(), true) < 0) {
        if (lib == NULL)
            fprintf(stderr, "bvhd: out of memory\n");
        library_free(lib);
        store_free(clips);
        return lib == NULL ? CLI_EXIT_FAILURE : CLI_EXIT_USAGE;
    }
    char web_real[PATH_MAX];
    const char *web_root = realpath(cfg.web_dir, web_real);
    if (web_root == NULL)
        fprintf(stderr, "bvhd: no web directory at %s: the viewer is not served\n", cfg.web_dir);

    stream *live;
    if (stream_start(&cfg, clips, &stats, &live, &err)) {
        fprintf(stderr, "bvhd: %s\n", err.message);
        library_free(lib);
        store_free(clips);
        return err.code == BVHD_E_ARGUMENT ? CLI_EXIT_USAGE : CLI_EXIT_FAILURE;
    }
    http_context context = {
        .cfg = &cfg, .clips = clips, .stats = &stats, .web_root_real = web_root,
        .ws_port = stream_port(live), .extra_metrics = stream_client_metrics,
        .extra_metrics_cls = live, .upload_lock = library_writer_lock(lib),
    };
    http_server *server;
    if (http_start(&context, &server, &err)) {
        fprintf(stderr, "bvhd: %s\n", err.message);
        stream_stop(live);
        library_free(lib);
        store_free(clips);
        return err.code == BVHD_E_ARGUMENT ? CLI_EXIT_USAGE : CLI_EXIT_FAILURE;
    }
    /* from here on only the watcher thread calls lib's functions */
    watch *watcher;
    if (watch_start(lib, &cfg, &watcher, &err)) {
        fprintf(stderr, "bvhd: %s\n", err.message);
        http_stop(server);
        stream_stop(live);
        library_free(lib);
        store_free(clips);
        return CLI_EXIT_FAILURE;
    }
    fprintf(stderr, "bvhd: streaming on ws://%s:%d/stream (subprotocol bvhd.v1)\n", cfg.bind,
            stream_port(live));
    fprintf(stderr, "bvhd: listening on http://%s:%d/ (%s%s)\n", cfg.bind, http_port(server),
            cfg.admin_token[0] ? "uploads enabled" : "uploads disabled: no admin token",
            config_path ? "" : ", built-in defaults");

    int signal_number = 0;
    for (;;) {
        sigwait(&stop_signals, &signal_number);
        if (signal_number != SIGHUP)
            break;
        fprintf(stderr, "bvhd: SIGHUP received, rescanning %s\n", cfg.clips_dir);
        watch_rescan(watcher);
    }
    fprintf(stderr, "bvhd: %s received, finishing in-flight requests\n",
            signal_number == SIGINT ? "SIGINT" : "SIGTERM");
    watch_stop(watcher);
    http_stop(server);
    stream_stop(live);
    library_free(lib);
    store_free(clips);
    fprintf(stderr, "bvhd: stopped\n");
    return CLI_EXIT_OK;
}

/* cmd_convert.c - bvhd convert IN OUT */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli/cli.h"

static const char convert_help[] =
    "usage: bvhd convert IN OUT\n"
    "\n"
    "Parse the BVH clip IN and write it to OUT as BVH (tab indentation, LF\n"
    "line endings, shortest round-trip numbers). Joint names, channel orders\n"
    "and channel values are kept; End Sites stay End Sites. OUT is written\n"
    "atomically. Prints {\"written\": OUT, \"frames\": N, \"joints\": N, \"bytes\": N}.\n";

int cmd_convert(int argc, char **argv)
{
    if (argc == 2 && (strcmp(argv[1], "--help") == 0 || strcmp(argv[1], "-h") == 0)) {
        fputs(convert_help, stdout);
        return CLI_EXIT_OK;
    }
    if (argc != 3)
        return cli_usage_error("convert", "expected IN and OUT");
    bvh_clip *clip;
    if (cli_load_clip(argv[1], &clip))
        return CLI_EXIT_USAGE;
    char *text;
    size_t length;
    bvhd_error err = {0};
    int rc = CLI_EXIT_OK;
    if (bvh_write(clip, &text, &length, &err)) {
        fprintf(stderr, "%s: %s\n", argv[2], err.message);
        rc = CLI_EXIT_FAILURE;
    } else {
        if (cli_write_file(argv[2], text, length))
            rc = CLI_EXIT_USAGE;
        else
            rc = cli_print_json(json_pack("{s:s, s:i, s:i, s:I}", "written", argv[2], "frames",
                                          clip->frame_count, "joints", clip->joint_count,
                                          "bytes", (json_int_t)length));
        free(text);
    }
    bvh_clip_free(clip);
    return rc;
}

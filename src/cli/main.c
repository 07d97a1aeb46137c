/* main.c - the bvhd command: dispatch to one subcommand. */
#include <stdio.h>
#include <string.h>

#include "api/version.h"
#include "cli/cli.h"

static const struct {
    const char *name;
    int (*run)(int argc, char **argv);
    const char *summary;
} subcommands[] = {
    {"info", cmd_info, "print a clip's skeleton and timing as JSON"},
    {"humanoid", cmd_humanoid, "print which joint is which humanoid bone (VRM 1.0 names) as JSON"},
    {"retarget", cmd_retarget, "put one humanoid clip's motion on another humanoid's skeleton"},
    {"fk", cmd_fk, "print joint positions and orientations (forward kinematics)"},
    {"convert", cmd_convert, "re-export a clip as BVH"},
    {"export", cmd_export, "write a clip as glTF 2.0 (.glb or .gltf): skeleton, skin, animation"},
    {"ik", cmd_ik, "move a joint to a target: solve one IK chain"},
    {"ik-compare", cmd_ik_compare, "compare IK solvers, chains, targets and iterations in a table"},
    {"serve", cmd_serve_launch, "run the HTTP server (JSON API and the browser viewer)"},
    {"keyframes", cmd_keyframes, "interpolate a JSON keyframe spec into a BVH clip"},
    {"vmc", cmd_vmc, "play a humanoid clip to a VMC receiver (OSC/UDP, VSeeFace, Warudo)"},
};

static void print_help(FILE *out)
{
    fprintf(out,
            "usage: bvhd SUBCOMMAND [OPTIONS] ...\n"
            "\n"
            "bvhd loads BVH motion-capture clips and computes their poses. Every\n"
            "subcommand writes JSON to stdout; errors go to stderr as\n"
            "'file:line: message' with exit status 2.\n"
            "\n"
            "subcommands:\n");
    for (size_t i = 0; i < sizeof subcommands / sizeof subcommands[0]; i++)
        fprintf(out, "  %-10s %s\n", subcommands[i].name, subcommands[i].summary);
    fprintf(out,
            "\n"
            "options:\n"
            "  --help     print this help\n"
            "  --version  print 'bvhd VERSION' and exit\n"
            "\n'bvhd SUBCOMMAND --help' describes each subcommand's flags.\n");
}

int main(int argc, char **argv)
{
    if (argc < 2) {
        print_help(stderr);
        return CLI_EXIT_USAGE;
    }
    if (strcmp(argv[1], "--help") == 0 || strcmp(argv[1], "-h") == 0 ||
        strcmp(argv[1], "help") == 0) {
        print_help(stdout);
        return CLI_EXIT_OK;
    }
    if (strcmp(argv[1], "--version") == 0) {
        printf("bvhd %s\n", BVHD_VERSION);
        return fflush(stdout) == 0 ? CLI_EXIT_OK : CLI_EXIT_FAILURE;
    }
    for (size_t i = 0; i < sizeof subcommands / sizeof subcommands[0]; i++)
        if (strcmp(argv[1], subcommands[i].name) == 0)
            return subcommands[i].run(argc - 1, argv + 1);
    fprintf(stderr, "bvhd: unknown subcommand '%s' (see 'bvhd --help')\n", argv[1]);
    return CLI_EXIT_USAGE;
}

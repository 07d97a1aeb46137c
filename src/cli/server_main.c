/* server_main.c - bvhd-server: the daemon's own program. `bvhd serve` execs
 * it (src/cli/serve_launch.c), so that bvhd's other subcommands do not load
 * what only the daemon needs; run alone it takes the same options. */
#include "cli/cli.h"

int main(int argc, char **argv)
{
    return cmd_serve(argc, argv);
}

/* cmd_keyframes.c - placeholder replaced by the keyframes implementation. */
#include "cli/cli.h"
int cmd_keyframes(int argc, char **argv) { (void)argc; (void)argv; return CLI_EXIT_FAILURE; }

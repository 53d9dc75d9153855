#include "cli.h"

int cli_remote(const char *server, const char *cmd, int argc, char **argv)
{
    (void)argc;
    (void)argv;
    fprintf(stderr, "cagebind: remote mode (%s %s) is not available in this build\n", server, cmd);
    return 1;
}

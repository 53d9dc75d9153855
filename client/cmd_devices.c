#include "cli.h"

int cmd_devices(int argc, char **argv)
{
    (void)argc;
    (void)argv;
    fprintf(stderr, "cagebind: the OpenCL engine is not available in this build\n");
    return 1;
}

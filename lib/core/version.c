#include "cagebind.h"

const char *cb_version(void)
{
    return CB_VERSION;
}

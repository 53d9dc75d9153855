#include "cagebind.h"
#include <stdio.h>
int main(void) { printf("cagebind %s\n", CB_VERSION); return 0; }

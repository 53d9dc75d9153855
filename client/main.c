/* cagebind — command-line client.
 *
 *   cagebind check CAGE [--mesh MESH] [--json]
 *   cagebind bind MESH CAGE --method mvc|green [-o W.npy] [--dtype f32|f64]
 *   cagebind deform MESH WEIGHTS DEFORMED_CAGE -o OUT.{obj,off,ply,npy}
 *   cagebind measure A B [--json]
 *
 * Exit status: 0 success, 2 bad input or usage, 1 internal failure. */
#include "cli.h"

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static const char usage_text[] =
    "usage: cagebind [--server URL] COMMAND [ARGS]\n"
    "\n"
    "commands:\n"
    "  check CAGE [--mesh MESH] [--json]\n"
    "      validate a cage (closed, manifold, oriented, self-intersections, ...);\n"
    "      with --mesh, count model vertices inside / outside / on the cage\n"
    "  bind MESH CAGE [--method mvc|green] [-o WEIGHTS.npy] [--dtype f32|f64]\n"
    "       [--engine cpu|opencl] [--precision fp32|fp64] [--device SEL] [--json]\n"
    "      compute weights of every model vertex; writes WEIGHTS.npy and a\n"
    "      WEIGHTS.json sidecar (method, hashes, cage, quality report)\n"
    "  deform MESH WEIGHTS DEFORMED_CAGE -o OUT.{obj,off,ply,npy} [--displacement]\n"
    "       [--engine cpu|opencl] [--precision fp32|fp64] [--device SEL]\n"
    "      apply a deformed cage (a mesh file with the cage's vertex count, or a\n"
    "      .npy of shape (C,3) or (F,C,3)) to the bound mesh\n"
    "  measure A B [--json]\n"
    "      area, volume, curvature and dihedral statistics of two meshes with\n"
    "      the same connectivity, and their ratios (thesis chapter 5)\n"
    "  devices [--json]\n"
    "      list OpenCL platforms and devices\n"
    "  version\n"
    "\n"
    "formats: OBJ, OFF, PLY (ascii/binary), STL (ascii/binary) in; OBJ, OFF, PLY out;\n"
    "weights are NumPy .npy (float32 or float64, shape (points, columns)).\n"
    "exit status: 0 success, 2 bad input or usage, 1 internal failure.\n";

void cli_usage(FILE *f) { fputs(usage_text, f); }

int cli_exit_code(cb_result r)
{
    switch (r) {
    case CB_OK: return 0;
    case CB_ERR_NOMEM:
    case CB_ERR_OPENCL:
    case CB_ERR_INTERNAL: return 1;
    default: return 2;
    }
}

int cli_report_error(const cb_error *err, cb_result r)
{
    char buf[1024];
    if (err && err->code == r && (err->message[0] || err->file[0]))
        cb_error_format(err, buf, sizeof buf);
    else
        snprintf(buf, sizeof buf, "%s", cb_strerror(r));
    fprintf(stderr, "cagebind: %s\n", buf);
    return cli_exit_code(r);
}

int cli_usage_error(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "cagebind: ");
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fprintf(stderr, "\nrun 'cagebind --help' for usage\n");
    return 2;
}

int cli_parse(int argc, char **argv, const cli_opt *opts, cli_args *a)
{
    memset(a, 0, sizeof *a);
    for (int i = 0; i < argc; i++) {
        const char *s = argv[i];
        if (s[0] != '-' || s[1] == '\0') {
            if (a->npos >= CLI_MAX_POS) return cli_usage_error("too many arguments: %s", s);
            a->pos[a->npos++] = s;
            continue;
        }
        if (strcmp(s, "--") == 0) {
            for (i++; i < argc; i++) {
                if (a->npos >= CLI_MAX_POS) return cli_usage_error("too many arguments: %s", argv[i]);
                a->pos[a->npos++] = argv[i];
            }
            break;
        }
        const char *eq = strchr(s, '=');
        size_t nlen = eq ? (size_t)(eq - s) : strlen(s);
        const cli_opt *o = NULL;
        for (const cli_opt *p = opts; p->name; p++)
            if ((strlen(p->name) == nlen && strncmp(p->name, s, nlen) == 0) ||
                (p->alias && strlen(p->alias) == nlen && strncmp(p->alias, s, nlen) == 0))
                o = p;
        if (!o) return cli_usage_error("unknown option %s", s);
        if (o->takes_value) {
            const char *v = eq ? eq + 1 : (i + 1 < argc ? argv[++i] : NULL);
            if (!v) return cli_usage_error("option %s needs a value", o->name);
            *o->value = v;
        } else {
            if (eq) return cli_usage_error("option %s takes no value", o->name);
            *o->flag = 1;
        }
    }
    return 0;
}

int main(int argc, char **argv)
{
    const char *server = getenv("CAGEBIND_SERVER");
    int i = 1;
    while (i < argc && argv[i][0] == '-') {
        if (strcmp(argv[i], "--help") == 0 || strcmp(argv[i], "-h") == 0) {
            cli_usage(stdout);
            return 0;
        }
        if (strcmp(argv[i], "--version") == 0) {
            printf("cagebind %s\n", CB_VERSION);
            return 0;
        }
        if (strcmp(argv[i], "--server") == 0 && i + 1 < argc) {
            server = argv[i + 1];
            i += 2;
            continue;
        }
        if (strncmp(argv[i], "--server=", 9) == 0) {
            server = argv[i] + 9;
            i++;
            continue;
        }
        return cli_usage_error("unknown option %s", argv[i]);
    }
    if (i >= argc) {
        cli_usage(stderr);
        return 2;
    }
    const char *cmd = argv[i];
    int sub_argc = argc - i - 1;
    char **sub_argv = argv + i + 1;
    if (strcmp(cmd, "help") == 0) {
        cli_usage(stdout);
        return 0;
    }
    if (strcmp(cmd, "version") == 0) {
        printf("cagebind %s\n", CB_VERSION);
        return 0;
    }
    if (server && server[0]) return cli_remote(server, cmd, sub_argc, sub_argv);
    if (strcmp(cmd, "check") == 0) return cmd_check(sub_argc, sub_argv);
    if (strcmp(cmd, "bind") == 0) return cmd_bind(sub_argc, sub_argv);
    if (strcmp(cmd, "deform") == 0) return cmd_deform(sub_argc, sub_argv);
    if (strcmp(cmd, "measure") == 0) return cmd_measure(sub_argc, sub_argv);
    if (strcmp(cmd, "devices") == 0) return cmd_devices(sub_argc, sub_argv);
    return cli_usage_error("unknown command '%s'", cmd);
}

/* cagebind — command-line client.
 *
 *   cagebind check CAGE [--mesh MESH] [--json]
 *   cagebind bind MESH CAGE [--method METHOD] [-o W.npy] [--dtype f32|f64] ...
 *   cagebind deform MESH WEIGHTS DEFORMED_CAGE -o OUT.{obj,off,ply,gltf,glb,npy}
 *   cagebind measure A B [--json]
 *   cagebind report MESH --cage CAGE --deformed DEFORMED --weights W ... -o R.html
 *
 * Exit status: 0 success, 2 bad input or usage, 1 internal failure. */
#include "cli.h"

#include <errno.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

/* One entry per command: its usage block (bind's comes from the method
 * registry). */
typedef struct cli_command {
    const char *name;
    const char *usage; /* NULL: print_usage */
    void (*print_usage)(FILE *f);
    int remote_only; /* needs --server URL or CAGEBIND_SERVER */
} cli_command;

static const cli_command commands[] = {
    {"check",
     "  check CAGE [--mesh MESH] [--json]\n"
     "      validate a cage (closed, manifold, oriented, self-intersections, ...);\n"
     "      with --mesh, count model vertices inside / outside / on the cage\n",
     NULL, 0},
    {"bind", NULL, cmd_bind_usage, 0},
    {"deform",
     "  deform MESH WEIGHTS DEFORMED_CAGE -o OUT.{obj,off,ply,gltf,glb,npy}\n"
     "       [--displacement] [--sidecar W.json] [--drop-normals] [--gltf-mesh NAME]\n"
     "       [--engine cpu|opencl] [--precision fp32|fp64] [--device SEL] [-q|--quiet]\n"
     "      apply a deformed cage (a mesh file with the cage's vertex count, or a\n"
     "      .npy of shape (C,3) or (F,C,3)) to the bound mesh; WEIGHTS is a .npy\n"
     "      or a --sparse .npz, described by its sidecar (W.json next to W.npy,\n"
     "      W.npz.json next to W.npz, or --sidecar); the output keeps MESH's faces,\n"
     "      texture coordinates, groups, materials and PLY properties; its normals\n"
     "      are recomputed for the deformed positions (--drop-normals: none); a\n"
     "      glTF MESH written as .gltf / .glb is its own file with the positions,\n"
     "      their min / max and the NORMAL attribute replaced; --gltf-mesh picks\n"
     "      the glTF mesh of that name, as bind did\n"
     "  deform --binding ID DEFORMED_CAGE -o OUT   (with --server)\n"
     "      the same with a binding stored on the server\n",
     NULL, 0},
    {"measure",
     "  measure A B [--json]\n"
     "      area, volume, curvature and dihedral statistics of two meshes with\n"
     "      the same connectivity, and their ratios (Custodio 2010, ch. 5)\n",
     NULL, 0},
    {"report",
     "  report MESH --cage CAGE --deformed DEFORMED_CAGE --weights W.{npy,npz}\n"
     "       [--weights|-w W2.{npy,npz} ...] -o REPORT.html [-q|--quiet]\n"
     "      one self-contained HTML page comparing up to 8 weight files (each with\n"
     "      its sidecar) on one deformation: rest-pose quality and negativity,\n"
     "      the deformed model from three views, the measures of 'measure' with\n"
     "      histograms on shared ranges, and the distances between the results\n",
     NULL, 0},
    {"warp",
     "  warp IMAGE CAGE DEFORMED_CAGE -o OUT.{png,jpg} [--method mvc|green|harmonic]\n"
     "       [--grid PX] [--backward] [--keep-outside] [--y-up] [--max-pixels N]\n"
     "       [--engine cpu|opencl] [--precision fp32|fp64] [--device SEL]\n"
     "       [--json] [-q|--quiet]\n"
     "      deform a PNG (8/16 bit) or JPEG by a 2D cage (text, JSON or SVG, in\n"
     "      pixels: origin top-left, y down; --y-up for a y-up drawing) and its\n"
     "      deformed copy: coordinates on a grid of PX-pixel cells (default 4),\n"
     "      cells drawn bilinearly; outside the cage transparent, or kept with\n"
     "      --keep-outside; --backward inverts the exact map per pixel (Newton);\n"
     "      --engine opencl computes mvc and green on a device (default cpu)\n"
     "      prints the warped grid's area ratios and angle deviations\n",
     NULL, 0},
    {"devices",
     "  devices [--json]\n"
     "      list OpenCL platforms and devices (with --server: the server's)\n",
     NULL, 0},
    {"jobs",
     "  jobs   (with --server)\n"
     "      list the server's jobs with their state and progress\n",
     NULL, 1},
    {"cancel",
     "  cancel JOB   (with --server)\n"
     "      cancel a queued or running job\n",
     NULL, 1},
    {"version", "  version\n      print the version\n", NULL, 0},
    {"help", "  help [COMMAND]\n      this text, or one command's usage\n", NULL, 0},
};
#define NCOMMANDS (sizeof commands / sizeof commands[0])

static const char usage_tail[] =
    "\n"
    "remote mode: --server URL, or the environment variable CAGEBIND_SERVER=URL,\n"
    "runs bind, deform, check, devices, jobs and cancel on a cagebindd server;\n"
    "--token TOKEN (or CAGEBIND_TOKEN=TOKEN) is sent as Authorization: Bearer.\n"
    "An https:// server's certificate is checked against the system's CAs, or\n"
    "with --cacert FILE (or CAGEBIND_CACERT=FILE) against the PEM bundle FILE.\n"
    "formats: OBJ, OFF, PLY (ascii/binary), STL (ascii/binary), glTF 2.0 (.glb, or\n"
    ".gltf with embedded buffers) in; OBJ, OFF, PLY, glTF out (a glTF mesh comes\n"
    "back as its file with only the positions and normals changed);\n"
    "weights are NumPy .npy (float32 or float64, shape (points, columns)), or with\n"
    "--sparse a SciPy CSR .npz; either has a JSON sidecar.\n"
    "exit status: 0 success, 2 bad input or usage, 1 internal failure.\n";

static const cli_command *find_command(const char *name)
{
    for (size_t i = 0; i < NCOMMANDS; i++)
        if (strcmp(commands[i].name, name) == 0) return &commands[i];
    return NULL;
}

static void command_usage(const cli_command *c, FILE *f)
{
    if (c->usage)
        fputs(c->usage, f);
    else
        c->print_usage(f);
}

void cli_usage(FILE *f)
{
    fputs("usage: cagebind [--server URL] [--token TOKEN] [--cacert FILE] COMMAND [ARGS]\n"
          "       cagebind COMMAND --help\n\ncommands:\n",
          f);
    for (size_t i = 0; i < NCOMMANDS; i++) command_usage(&commands[i], f);
    fputs(usage_tail, f);
}

/* "cagebind COMMAND --help": that command's usage on stdout. */
static int help_for(const cli_command *c)
{
    printf("usage: cagebind [--server URL] %s ...\n\n", c->name);
    command_usage(c, stdout);
    fputs(usage_tail, stdout);
    return 0;
}

static int wants_help(int argc, char **argv)
{
    for (int i = 0; i < argc && strcmp(argv[i], "--") != 0; i++)
        if (strcmp(argv[i], "--help") == 0 || strcmp(argv[i], "-h") == 0) return 1;
    return 0;
}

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
                if (a->npos >= CLI_MAX_POS)
                    return cli_usage_error("too many arguments: %s", argv[i]);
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
        /* The token travels to remote.c as CAGEBIND_TOKEN, the variable a
         * caller may set instead; a flag given wins over it. */
        if ((strcmp(argv[i], "--token") == 0 && i + 1 < argc) ||
            strncmp(argv[i], "--token=", 8) == 0) {
            const char *tok = argv[i][7] == '=' ? argv[i] + 8 : argv[i + 1];
            if (setenv("CAGEBIND_TOKEN", tok, 1)) return cli_usage_error("--token: no memory");
            i += argv[i][7] == '=' ? 1 : 2;
            continue;
        }
        /* The CA bundle an https:// server's certificate is checked
         * against; remote.c reads it from the environment, like the token. */
        if ((strcmp(argv[i], "--cacert") == 0 && i + 1 < argc) ||
            strncmp(argv[i], "--cacert=", 9) == 0) {
            const char *f = argv[i][8] == '=' ? argv[i] + 9 : argv[i + 1];
            i += argv[i][8] == '=' ? 1 : 2;
            if (access(f, R_OK) != 0)
                return cli_usage_error("--cacert %s: %s", f, strerror(errno));
            setenv("CAGEBIND_CACERT", f, 1);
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
    const cli_command *c = find_command(cmd);
    if (c && wants_help(sub_argc, sub_argv)) return help_for(c);
    if (strcmp(cmd, "help") == 0) {
        const cli_command *t = sub_argc > 0 ? find_command(sub_argv[0]) : NULL;
        if (sub_argc > 0 && !t) return cli_usage_error("unknown command '%s'", sub_argv[0]);
        if (t) return help_for(t);
        cli_usage(stdout);
        return 0;
    }
    if (strcmp(cmd, "version") == 0) {
        printf("cagebind %s\n", CB_VERSION);
        return 0;
    }
    if (server && server[0]) return cli_remote(server, cmd, sub_argc, sub_argv);
    if (c && c->remote_only)
        return cli_usage_error("'%s' needs a server: give --server URL or set CAGEBIND_SERVER",
                               cmd);
    if (strcmp(cmd, "check") == 0) return cmd_check(sub_argc, sub_argv);
    if (strcmp(cmd, "bind") == 0) return cmd_bind(sub_argc, sub_argv);
    if (strcmp(cmd, "deform") == 0) return cmd_deform(sub_argc, sub_argv);
    if (strcmp(cmd, "measure") == 0) return cmd_measure(sub_argc, sub_argv);
    if (strcmp(cmd, "report") == 0) return cmd_report(sub_argc, sub_argv);
    if (strcmp(cmd, "devices") == 0) return cmd_devices(sub_argc, sub_argv);
    if (strcmp(cmd, "warp") == 0) return cmd_warp(sub_argc, sub_argv);
    return cli_usage_error("unknown command '%s'", cmd);
}

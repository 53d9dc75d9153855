/* Command-line client internals: option parsing and the subcommands. */
#ifndef CB_CLI_H
#define CB_CLI_H

#include "cagebind.h"

#include <stdio.h>

#define CLI_MAX_POS 8

typedef struct cli_opt {
    const char *name;  /* "--method" */
    const char *alias; /* "-o" or NULL */
    int takes_value;
    const char **value; /* set when takes_value */
    int *flag;          /* set to 1 otherwise */
} cli_opt;

typedef struct cli_args {
    const char *pos[CLI_MAX_POS];
    int npos;
} cli_args;

/* The flags of every method's parameters (from the method registry), once
 * each, with the values given. */
#define CLI_MAX_FLAGS 32
typedef struct cli_method_flags {
    size_t n;
    const char *flag[CLI_MAX_FLAGS];
    const char *value[CLI_MAX_FLAGS];
} cli_method_flags;
void cli_method_flags_init(cli_method_flags *mf);
/* Writes mf->n options (values into mf) to opts. */
void cli_method_flags_opts(cli_method_flags *mf, cli_opt *opts);
/* The given flags as method m's parameters; a flag m does not use, or a bad
 * value, is a usage error (returns its exit code). */
int cli_method_params(cb_method m, const cli_method_flags *mf, cb_method_params *p);

/* Parses options anywhere among positionals; returns 0 or an exit code. */
int cli_parse(int argc, char **argv, const cli_opt *opts, cli_args *a);
void cli_usage(FILE *f);
int cli_usage_error(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
/* Prints "cagebind: file:line: message" and returns the exit code. */
int cli_report_error(const cb_error *err, cb_result r);
int cli_exit_code(cb_result r);

/* Progress on stderr when it is a terminal (user: const char *label). */
int cli_progress(void *user, const char *stage, size_t done, size_t total);
void cli_progress_end(void);
/* From now on SIGINT and SIGTERM make cli_progress cancel (the command
 * cleans up and exits); a second one stops the process. cli_interrupted:
 * the signal received, or 0. */
void cli_cancel_on_signals(void);
int cli_interrupted(void);

/* Prints a JSON text (malloc'ed) and frees it; returns 1 on NULL. */
int cli_print_json(char *text);

/* Read options for a model (positions and triangles only) and for a cage
 * (its faces as read too); neither keeps the file's attributes. */
const cb_read_options *cli_read_model(void);
const cb_read_options *cli_read_cage(void);

int cmd_check(int argc, char **argv);
int cmd_bind(int argc, char **argv);
/* bind's usage block, its methods and their parameters from the registry. */
void cmd_bind_usage(FILE *f);
int cmd_deform(int argc, char **argv);
int cmd_measure(int argc, char **argv);
/* The figures `cagebind measure` prints for a mesh (thesis ch. 5,
 * docs/REFERENCES.md), shared with `cagebind report`. */
typedef struct cli_measure_stats {
    double gauss_abs_mean;    /* mean |angle defect| over the vertices */
    double dihedral_cos_mean; /* over the interior edges */
} cli_measure_stats;
void cli_measure_stats_of(const cb_measures *m, cli_measure_stats *st);
/* B against A: ratios, and with the same triangles (same) the mean and max
 * per-element changes (zero otherwise). */
typedef struct cli_measure_change {
    int same;
    double area_ratio, volume_ratio; /* NaN where A's is zero */
    double gauss_mean, gauss_max;
    double dihedral_cos_mean, dihedral_cos_max;
} cli_measure_change;
void cli_measure_compare(const cb_mesh *a, const cb_measures *ma, const cb_mesh *b,
                         const cb_measures *mb, cli_measure_change *c);
/* cagebind report: one self-contained HTML page comparing weight files. */
int cmd_report(int argc, char **argv);
int cmd_devices(int argc, char **argv);
/* cagebind warp: an image deformed by a 2D cage pair. */
int cmd_warp(int argc, char **argv);
/* Remote mode: the same commands against a cagebindd server. */
int cli_remote(const char *server, const char *cmd, int argc, char **argv);

#endif

/* The method registry: every method's parameters in one table, and what
 * reads, writes and applies them (command-line flags, the daemon's JSON,
 * the canonical form hashed into binding ids, the sidecar, the option
 * structs). Adding a parameter is one row here plus its tests. */
#include "core/internal.h"
#include "methods_internal.h"

#include <assert.h>
#include <jansson.h>
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

_Static_assert(sizeof(cb_harmonic_solver) == sizeof(int) &&
                   sizeof(cb_harmonic_boundary) == sizeof(int) &&
                   sizeof(cb_imvc_distance) == sizeof(int) &&
                   sizeof(cb_imvc_correction) == sizeof(int),
               "choice parameters are written through an int");

#define BIND(field) CB_TARGET_BIND, offsetof(cb_bind_options, field)
#define HARM(field) CB_TARGET_HARMONIC, offsetof(cb_harmonic_options, field)
#define IMVC(field) CB_TARGET_IMVC, offsetof(cb_imvc_options, field)
#define NOWHERE CB_TARGET_NONE, 0

/* The table is laid out by hand, a parameter a row group. */
/* clang-format off */
/* tol_rel: open at both ends as the daemon has always checked it; the
 * library's zero means its default. */
#define TOL_REL                                                                       \
    {{"tol_rel", "--tol-rel", CB_PARAM_NUMBER, 1e-10, 0, 1, 1, 1, {NULL},                \
      "a number in (0, 1)", "geometric tolerance relative to the cage's diagonal",    \
      CB_PARAM_CANON_IF_GIVEN},                                                       \
     BIND(tol_rel), CB_FIELD_DOUBLE}
/* --sparse: the command line's CSR output, for affine weights. */
#define SPARSE                                                                        \
    {{"sparse", "--sparse", CB_PARAM_NUMBER, 0, 0, 1, 0, 0, {NULL}, "a number in [0, 1]", \
      "write a CSR .npz keeping the entries with |w| >= THRESHOLD",                   \
      CB_PARAM_CLI_ONLY},                                                             \
     NOWHERE, CB_FIELD_DOUBLE}

static const param_row mvc_params[] = {TOL_REL, SPARSE};
static const param_row green_params[] = {TOL_REL};
static const param_row qmvc_params[] = {TOL_REL, SPARSE};

/* Ranges: Joshi et al. 2007 grids; see cb_harmonic_options. */
static const param_row harmonic_params[] = {
    {{"resolution", "--resolution", CB_PARAM_INT, 64, 16, 256, 0, 0, {NULL},
      "an integer in 16..256", "grid cells along the cage's longest side", 0},
     HARM(resolution), CB_FIELD_INT},
    {{"tolerance", "--tolerance", CB_PARAM_NUMBER, 1e-6, 1e-12, 0.1, 0, 0, {NULL},
      "a number in [1e-12, 0.1]", "relative residual at which the solve stops", 0},
     HARM(tolerance), CB_FIELD_DOUBLE},
    {{"solver", "--solver", CB_PARAM_CHOICE, 0, 0, 0, 0, 0, {"multigrid", "cg", "jacobi", NULL},
      "one of multigrid, cg, jacobi", "multigrid V-cycles, conjugate gradients or Jacobi sweeps",
      0},
     HARM(solver), CB_FIELD_INT},
    /* subcell by default: second order, and linearly precise */
    {{"boundary", "--boundary", CB_PARAM_CHOICE, 2, 0, 0, 0, 0,
      {"hat", "linear", "subcell", NULL}, "one of hat, linear, subcell",
      "subcell (default): grid edges end where they cross the cage; hat, linear: whole "
      "boundary cells", 0},
     HARM(boundary), CB_FIELD_INT},
    /* exact by default: the default binding reproduces the rest pose */
    {{"correction", "--correction", CB_PARAM_CHOICE, 1, 0, 0, 0, 0, {"none", "exact", NULL},
      "one of none, exact", "exact (default): smallest change restoring linear precision", 0},
     HARM(exact_correction), CB_FIELD_INT},
    SPARSE,
};

/* Rustamov, Lipman, Funkhouser 2009; see cb_imvc_options. */
static const param_row imvc_params[] = {
    {{"distance", "--distance", CB_PARAM_CHOICE, 0, 0, 0, 0, 0, {"edges", "surface", NULL},
      "one of edges, surface", "cage distances along its edges or through its faces", 0},
     IMVC(distance), CB_FIELD_INT},
    {{"correction", "--correction", CB_PARAM_CHOICE, 0, 0, 0, 0, 0,
      {"exact", "thesis", "none", NULL}, "one of exact, thesis, none",
      "exact: least change restoring partition of unity and linear precision", 0},
     IMVC(correction), CB_FIELD_INT},
    {{"surface_subdiv", "--surface-subdiv", CB_PARAM_INT, 4, 1, 64, 0, 0, {NULL},
      "an integer in 1..64", "distance surface: Steiner segments per cage edge",
      CB_PARAM_CANON_IF_GIVEN},
     IMVC(surface_subdiv), CB_FIELD_INT},
    SPARSE,
};

/* clang-format on */

#define METHOD(m, name, summary, rows, bind, stream)                         \
    {                                                                        \
        {m, name, summary, sizeof rows / sizeof rows[0]}, rows, bind, stream \
    }

static const method_entry methods[] = {
    METHOD(CB_METHOD_MVC, "mvc", "mean value coordinates (Ju et al. 2005)", mvc_params,
           cbi_method_bind_affine, cbi_method_stream_affine),
    METHOD(CB_METHOD_GREEN, "green", "Green coordinates (Lipman et al. 2008)", green_params,
           cbi_method_bind_affine, cbi_method_stream_affine),
    METHOD(CB_METHOD_HARMONIC, "harmonic", "harmonic coordinates on a grid (Joshi et al. 2007)",
           harmonic_params, cbi_method_bind_harmonic, NULL),
    METHOD(CB_METHOD_IMVC, "imvc", "interior-distance MVC (Rustamov et al. 2009)", imvc_params,
           cbi_method_bind_imvc, NULL),
    METHOD(CB_METHOD_QMVC, "qmvc", "quad mean value coordinates (Thiery et al. 2018)",
           qmvc_params, cbi_method_bind_qmvc, NULL),
};
#define NMETHODS (sizeof methods / sizeof methods[0])

size_t cb_method_count(void)
{
    return NMETHODS;
}

const method_entry *cbi_method_entry_of(cb_method m)
{
    for (size_t i = 0; i < NMETHODS; i++)
        if (methods[i].spec.method == m) return &methods[i];
    return NULL;
}

const cb_method_spec *cb_method_spec_at(size_t i)
{
    return i < NMETHODS ? &methods[i].spec : NULL;
}

const cb_method_spec *cb_method_spec_of(cb_method m)
{
    const method_entry *e = cbi_method_entry_of(m);
    return e ? &e->spec : NULL;
}

const cb_param_spec *cb_method_param(const cb_method_spec *s, size_t i)
{
    const method_entry *e = s ? cbi_method_entry_of(s->method) : NULL;
    return e && i < e->spec.nparams ? &e->rows[i].spec : NULL;
}

static int find_row(const method_entry *e, const char *name)
{
    for (size_t i = 0; name && i < e->spec.nparams; i++)
        if (strcmp(e->rows[i].spec.name, name) == 0 ||
            (e->rows[i].spec.flag && strcmp(e->rows[i].spec.flag, name) == 0))
            return (int)i;
    return -1;
}

int cb_method_param_find(const cb_method_spec *s, const char *name)
{
    const method_entry *e = s ? cbi_method_entry_of(s->method) : NULL;
    return e ? find_row(e, name) : -1;
}

cb_result cb_method_params_init(cb_method_params *p, cb_method m, cb_error *err)
{
    const method_entry *e = cbi_method_entry_of(m);
    if (!p) return cbi_err(err, CB_ERR_INVALID, "params: NULL argument");
    memset(p, 0, sizeof *p);
    if (!e) return cbi_err(err, CB_ERR_INVALID, "unknown method %d", (int)m);
    assert(e->spec.nparams <= CB_MAX_PARAMS);
    p->method = m;
    for (size_t i = 0; i < e->spec.nparams; i++) p->value[i] = e->rows[i].spec.def;
    return CB_OK;
}

static int in_range(const cb_param_spec *s, double v)
{
    if (!isfinite(v)) return 0;
    int lo = s->lo_open ? v > s->lo : v >= s->lo;
    int hi = s->hi_open ? v < s->hi : v <= s->hi;
    return lo && hi;
}

static int choice_index(const cb_param_spec *s, const char *v)
{
    for (int c = 0; v && s->choices[c]; c++)
        if (strcmp(v, s->choices[c]) == 0) return c;
    return -1;
}

/* "harmonic or imvc": the methods that have a parameter with this flag. */
static void methods_with(const char *flag, char *buf, size_t cap)
{
    size_t n = 0, k = 0;
    for (size_t i = 0; i < NMETHODS; i++) n += find_row(&methods[i], flag) >= 0;
    buf[0] = 0;
    for (size_t i = 0; i < NMETHODS; i++) {
        if (find_row(&methods[i], flag) < 0) continue;
        k++;
        size_t l = strlen(buf);
        snprintf(buf + l, cap - l, "%s%s",
                 k == 1   ? ""
                 : k == n ? " or "
                          : ", ",
                 methods[i].spec.name);
    }
}

cb_result cb_method_param_set(cb_method_params *p, const char *flag, const char *text,
                              cb_error *err)
{
    const method_entry *e = p ? cbi_method_entry_of(p->method) : NULL;
    if (!e || !flag || !text) return cbi_err(err, CB_ERR_INVALID, "params: NULL argument");
    int i = find_row(e, flag);
    if (i < 0) {
        char with[128];
        methods_with(flag, with, sizeof with);
        if (with[0])
            return cbi_err(err, CB_ERR_UNSUPPORTED, "%s needs --method %s", flag, with);
        return cbi_err(err, CB_ERR_UNSUPPORTED, "%s is not a parameter of %s", flag,
                       e->spec.name);
    }
    const cb_param_spec *s = &e->rows[i].spec;
    double v;
    if (s->type == CB_PARAM_CHOICE) {
        int c = choice_index(s, text);
        if (c < 0) goto bad;
        v = c;
    } else {
        char *end = NULL;
        v = strtod(text, &end);
        if (!end || end == text || *end || !in_range(s, v) ||
            (s->type == CB_PARAM_INT && v != floor(v)))
            goto bad;
    }
    p->value[i] = v;
    p->given |= 1u << i;
    return CB_OK;
bad:
    return cbi_err(err, CB_ERR_INVALID, "%s must be %s, not '%s'", s->flag ? s->flag : s->name,
                   s->range, text);
}

int cb_method_param_get(const cb_method_params *p, const char *name, double *value)
{
    const method_entry *e = p ? cbi_method_entry_of(p->method) : NULL;
    int i = e ? find_row(e, name) : -1;
    if (i < 0) return -1;
    if (value) *value = p->value[i];
    return (p->given >> i) & 1u;
}

/* A JSON value for parameter i, or NULL when it does not fit. */
static int json_value(const cb_param_spec *s, json_t *val, double *out)
{
    if (s->type == CB_PARAM_INT) {
        if (!json_is_integer(val)) return 0;
        *out = (double)json_integer_value(val);
        return in_range(s, *out);
    }
    if (s->type == CB_PARAM_NUMBER) {
        if (!json_is_number(val)) return 0;
        *out = json_number_value(val);
        return in_range(s, *out);
    }
    int c = choice_index(s, json_string_value(val));
    *out = c;
    return c >= 0;
}

cb_result cb_method_params_from_json(cb_method_params *p, cb_method m, const char *json,
                                     unsigned flags, cb_error *err)
{
    cb_result r = cb_method_params_init(p, m, err);
    if (r) return r;
    if (!json || !json[0]) return CB_OK;
    const method_entry *e = cbi_method_entry_of(m);
    json_error_t je;
    json_t *o = cbi_json_loadb(json, strlen(json), &je);
    if (!o && cbi_json_oom(&je)) return cbi_err(err, CB_ERR_NOMEM, "params: out of memory");
    if (!json_is_object(o)) {
        json_decref(o);
        if (flags & CB_PARAMS_LENIENT) return CB_OK;
        return cbi_err(err, CB_ERR_PARSE, "params must be a JSON object");
    }
    const char *key;
    json_t *val;
    json_object_foreach(o, key, val)
    {
        int i = find_row(e, key);
        if (i >= 0 &&
            (e->rows[i].spec.flags & CB_PARAM_CLI_ONLY || strcmp(key, e->rows[i].spec.name)))
            i = -1; /* flags and command-line options are no JSON keys */
        if (i < 0) {
            if (flags & CB_PARAMS_LENIENT) continue;
            char known[256] = "";
            for (size_t k = 0, n = 0; k < e->spec.nparams; k++) {
                if (e->rows[k].spec.flags & CB_PARAM_CLI_ONLY) continue;
                size_t l = strlen(known);
                snprintf(known + l, sizeof known - l, "%s%s", n++ ? ", " : "",
                         e->rows[k].spec.name);
            }
            r = cbi_err(err, CB_ERR_UNSUPPORTED,
                        "unknown parameter '%s' (params.%s) for method %s (known: %s)", key,
                        key, e->spec.name, known);
            break;
        }
        double v;
        if (!json_value(&e->rows[i].spec, val, &v)) {
            if (flags & CB_PARAMS_LENIENT) continue;
            r = cbi_err(err, CB_ERR_INVALID, "params.%s must be %s", key,
                        e->rows[i].spec.range);
            break;
        }
        p->value[i] = v;
        p->given |= 1u << i;
    }
    json_decref(o);
    if (r) {
        cb_method m0 = p->method;
        memset(p, 0, sizeof *p);
        p->method = m0;
    }
    return r;
}

char *cb_method_params_json(const cb_method_params *p, cb_params_form form)
{
    const method_entry *e = p ? cbi_method_entry_of(p->method) : NULL;
    if (!e) return NULL;
    json_t *o = json_object();
    int bad = !o;
    for (size_t i = 0; !bad && i < e->spec.nparams; i++) {
        const cb_param_spec *s = &e->rows[i].spec;
        int given = (p->given >> i) & 1u;
        if (s->flags & CB_PARAM_CLI_ONLY) continue;
        if (!given && (form == CB_PARAMS_GIVEN || s->flags & CB_PARAM_CANON_IF_GIVEN)) continue;
        double v = p->value[i];
        /* One spelling per value: integers as integers, numbers as reals
         * (an integer given for a number is a real), choices by name. */
        json_t *j = s->type == CB_PARAM_INT      ? json_integer((json_int_t)v)
                    : s->type == CB_PARAM_NUMBER ? json_real(v)
                                                 : json_string(s->choices[(int)v]);
        bad |= !j || json_object_set_new(o, s->name, j);
    }
    char *text = NULL;
    if (!bad)
        text = cbi_json_dumps(o, JSON_COMPACT |
                                     (form == CB_PARAMS_CANONICAL ? JSON_SORT_KEYS : 0));
    json_decref(o);
    return text;
}

void cb_binding_id(const char *mesh, const char *cage, const char *method,
                   const char *precision, const char *canonical_params, char out[72])
{
    static const char fmt[] = "cagebind-binding-v2\nmesh=%s\ncage=%s\nmethod=%s\n"
                              "precision=%s\nparams=%s\nweights=%d\n";
    int n = snprintf(NULL, 0, fmt, mesh, cage, method, precision, canonical_params,
                     CB_WEIGHTS_VERSION);
    char *buf = n >= 0 ? malloc((size_t)n + 1) : NULL;
    out[0] = 0;
    if (!buf) return;
    snprintf(buf, (size_t)n + 1, fmt, mesh, cage, method, precision, canonical_params,
             CB_WEIGHTS_VERSION);
    cb_sha256_hex(buf, (size_t)n, out);
    free(buf);
}

void cb_binding_id_v1(const char *mesh_file, const char *cage_file, const char *method,
                      const char *precision, const char *canonical_params, char out[72])
{
    /* The release was part of these ids; 0.1.0 was the last to hand them
     * out. */
    static const char fmt[] = "cagebind-binding-v1\nmesh=%s\ncage=%s\nmethod=%s\n"
                              "precision=%s\nparams=%s\nengine=0.1.0\n";
    int n = snprintf(NULL, 0, fmt, mesh_file, cage_file, method, precision, canonical_params);
    char *buf = n >= 0 ? malloc((size_t)n + 1) : NULL;
    out[0] = 0;
    if (!buf) return;
    snprintf(buf, (size_t)n + 1, fmt, mesh_file, cage_file, method, precision,
             canonical_params);
    cb_sha256_hex(buf, (size_t)n, out);
    free(buf);
}

void cb_method_params_apply(const cb_method_params *p, cb_bind_options *bind,
                            cb_harmonic_options *harmonic, cb_imvc_options *imvc)
{
    const method_entry *e = p ? cbi_method_entry_of(p->method) : NULL;
    for (size_t i = 0; e && i < e->spec.nparams; i++) {
        const param_row *row = &e->rows[i];
        if (!((p->given >> i) & 1u) && row->spec.flags & CB_PARAM_CANON_IF_GIVEN) continue;
        char *base = row->target == CB_TARGET_BIND       ? (char *)bind
                     : row->target == CB_TARGET_HARMONIC ? (char *)harmonic
                     : row->target == CB_TARGET_IMVC     ? (char *)imvc
                                                         : NULL;
        if (!base) continue;
        if (row->field == CB_FIELD_INT) {
            int v = (int)p->value[i];
            memcpy(base + row->offset, &v, sizeof v);
        } else {
            double v = p->value[i];
            memcpy(base + row->offset, &v, sizeof v);
        }
    }
}

/* The JSON sidecar next to a weights .npy: what the columns mean, which mesh
 * and cage they belong to (content hashes), the cage itself, and the
 * binding's quality. Written atomically; read as untrusted input. */
#include "core/internal.h"

#include <errno.h>
#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

#define SIDECAR_FORMAT "cagebind-weights"
#define SIDECAR_VERSION 2

void cb_sidecar_path(const char *weights_path, char *out, size_t cap)
{
    if (!cap) return;
    size_t n = strlen(weights_path);
    if (n >= 4 && strcmp(weights_path + n - 4, ".npy") == 0)
        snprintf(out, cap, "%.*s.json", (int)(n - 4), weights_path);
    else
        snprintf(out, cap, "%s.json", weights_path);
}

static json_t *cage_vertices(const cb_mesh *m)
{
    json_t *a = json_array();
    for (size_t i = 0; a && i < m->nverts; i++) {
        const double *v = m->verts + 3 * i;
        json_t *t = json_pack("[fff]", v[0], v[1], v[2]);
        if (!t || json_array_append_new(a, t)) {
            json_decref(a);
            return NULL;
        }
    }
    return a;
}

static json_t *cage_triangles(const cb_mesh *m)
{
    json_t *a = json_array();
    for (size_t i = 0; a && i < m->ntris; i++) {
        const uint32_t *t = m->tris + 3 * i;
        json_t *e = json_pack("[III]", (json_int_t)t[0], (json_int_t)t[1], (json_int_t)t[2]);
        if (!e || json_array_append_new(a, e)) {
            json_decref(a);
            return NULL;
        }
    }
    return a;
}

/* The faces as read, corners in file order (after any orientation fix of
 * the triangles they keep the file's order). */
static json_t *cage_faces(const cb_mesh *m)
{
    json_t *a = json_array();
    for (size_t f = 0; a && f < cb_mesh_face_count(m); f++) {
        const uint32_t *c;
        size_t n = cb_mesh_face(m, f, &c, NULL);
        json_t *e = json_array();
        for (size_t k = 0; e && k < n; k++)
            if (json_array_append_new(e, json_integer((json_int_t)c[k]))) {
                json_decref(e);
                e = NULL;
            }
        if (!e || json_array_append_new(a, e)) {
            json_decref(a);
            return NULL;
        }
    }
    return a;
}

/* Parses an engine-made JSON object text; NULL text gives NULL, and *oom
 * (may be NULL) says whether jansson ran out of memory. */
static json_t *parse_object(const char *text, int *oom)
{
    if (oom) *oom = 0;
    if (!text) return NULL;
    json_error_t je;
    json_t *o = cbi_json_loadb(text, strlen(text), &je);
    if (!o && oom) *oom = cbi_json_oom(&je);
    if (o && !json_is_object(o)) {
        json_decref(o);
        return NULL;
    }
    return o;
}

static json_t *hash_value(const char *h)
{
    return h[0] ? json_string(h) : json_null();
}

static cb_result write_atomic(const char *path, const char *text, cb_error *err)
{
    cb_result rc = CB_OK;
    size_t plen = strlen(path), tlen = strlen(text);
    char *tmp = cbi_alloc_array(plen + 5, 1);
    if (!tmp) return cbi_fail(err, CB_ERR_NOMEM, path, 0, -1, "sidecar: out of memory");
    memcpy(tmp, path, plen);
    memcpy(tmp + plen, ".tmp", 5);
    FILE *f = fopen(tmp, "wb");
    if (!f) {
        rc = cbi_fail(err, CB_ERR_IO, path, 0, -1, "sidecar: cannot create %s: %s", tmp,
                      strerror(errno));
        goto cleanup;
    }
    int bad = fwrite(text, 1, tlen, f) != tlen || fputc('\n', f) == EOF || fflush(f) != 0;
    int saved = errno;
    if (fclose(f) != 0 && !bad) {
        bad = 1;
        saved = errno;
    }
    if (bad) {
        rc = cbi_fail(err, CB_ERR_IO, path, 0, -1, "sidecar: write failed: %s",
                      strerror(saved));
        remove(tmp);
        goto cleanup;
    }
    if (rename(tmp, path) != 0) {
        rc = cbi_fail(err, CB_ERR_IO, path, 0, -1, "sidecar: cannot rename %s: %s", tmp,
                      strerror(errno));
        remove(tmp);
    }
cleanup:
    free(tmp);
    return rc;
}

/* Per cage triangle (corners a, b, c as in cage.triangles): the rest area
 * and the Gram matrix of u = b - a, v = c - a, what Green's stretch factor
 * (Lipman et al. 2008, eq. 9; docs/formats.md) needs from the rest pose. */
static json_t *green_rest(const cb_mesh *m)
{
    json_t *area = json_array(), *gram = json_array();
    json_t *g = json_object();
    int bad = !area || !gram || !g;
    for (size_t t = 0; !bad && t < m->ntris; t++) {
        const uint32_t *f = m->tris + 3 * t;
        double u[3], v[3], n[3];
        for (int k = 0; k < 3; k++) {
            u[k] = m->verts[3 * (size_t)f[1] + k] - m->verts[3 * (size_t)f[0] + k];
            v[k] = m->verts[3 * (size_t)f[2] + k] - m->verts[3 * (size_t)f[0] + k];
        }
        n[0] = u[1] * v[2] - u[2] * v[1];
        n[1] = u[2] * v[0] - u[0] * v[2];
        n[2] = u[0] * v[1] - u[1] * v[0];
        double uu = u[0] * u[0] + u[1] * u[1] + u[2] * u[2];
        double uv = u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
        double vv = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
        double a = 0.5 * sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
        json_t *e = json_pack("[fff]", uu, uv, vv);
        bad |= !e || json_array_append_new(gram, e) ||
               json_array_append_new(area, json_real(a));
    }
    if (!bad)
        bad = json_object_set_new(g, "stretch", json_string("lipman2008-eq9")) ||
              json_object_set(g, "rest_area", area) || json_object_set(g, "rest_gram", gram);
    json_decref(area);
    json_decref(gram);
    if (bad) {
        json_decref(g);
        return NULL;
    }
    return g;
}

/* Sets key to the parsed object text when text is given; 1 on failure. */
static int set_text_object(json_t *root, const char *key, const char *text)
{
    if (!text) return 0;
    json_t *o = parse_object(text, NULL);
    return !o || json_object_set_new(root, key, o);
}

static cb_result sidecar_build(const cb_binding_meta *meta, const char *path, json_t **out,
                               cb_error *err)
{
    *out = NULL;
    if (!meta || !meta->cage)
        return cbi_fail(err, CB_ERR_INVALID, path, 0, -1, "sidecar: NULL argument");
    const char *method = cb_method_name(meta->method);
    if (!method)
        return cbi_fail(err, CB_ERR_INVALID, path, 0, -1, "sidecar: unknown method %d",
                        (int)meta->method);
    if (meta->nphi != meta->cage->nverts ||
        meta->npsi != (meta->method == CB_METHOD_GREEN ? meta->cage->ntris : 0))
        return cbi_fail(err, CB_ERR_MISMATCH, path, 0, -1,
                        "sidecar: %zu phi / %zu psi columns do not match a cage of "
                        "%zu vertices and %zu triangles",
                        meta->nphi, meta->npsi, meta->cage->nverts, meta->cage->ntris);
    json_t *params = NULL;
    if (meta->params_json) {
        int oom;
        params = parse_object(meta->params_json, &oom);
        if (!params && oom)
            return cbi_fail(err, CB_ERR_NOMEM, path, 0, -1,
                            "sidecar: out of memory reading params");
        if (!params)
            return cbi_fail(err, CB_ERR_INVALID, path, 0, -1,
                            "sidecar: params is not a JSON object");
    } else {
        params = json_object();
    }
    json_t *root = json_object();
    json_t *columns = json_object();
    json_t *mesh = json_object();
    json_t *cage = json_object();
    int bad = !root || !params || !columns || !mesh || !cage;
    char layout[128];
    if (meta->method == CB_METHOD_GREEN)
        snprintf(layout, sizeof layout, "phi columns 0..%zu then psi columns %zu..%zu",
                 meta->nphi ? meta->nphi - 1 : 0, meta->nphi,
                 meta->nphi + meta->npsi ? meta->nphi + meta->npsi - 1 : 0);
    else
        snprintf(layout, sizeof layout, "one column per cage vertex, 0..%zu",
                 meta->nphi ? meta->nphi - 1 : 0);
    if (!bad) {
        bad |= json_object_set_new(columns, "phi", json_integer((json_int_t)meta->nphi));
        bad |= json_object_set_new(columns, "psi", json_integer((json_int_t)meta->npsi));
        bad |= json_object_set_new(columns, "layout", json_string(layout));
        bad |= json_object_set_new(mesh, "sha256", hash_value(meta->mesh_hash));
        bad |= json_object_set_new(cage, "sha256", hash_value(meta->cage_hash));
        bad |= json_object_set_new(cage, "vertices", cage_vertices(meta->cage));
        bad |= json_object_set_new(cage, "triangles", cage_triangles(meta->cage));
        bad |= json_object_set_new(cage, "faces", cage_faces(meta->cage));
        bad |= json_object_set_new(cage, "triangulation", json_string(CB_TRIANGULATION_RULE));
        bad |= json_object_set_new(root, "format", json_string(SIDECAR_FORMAT));
        bad |= json_object_set_new(root, "format_version", json_integer(SIDECAR_VERSION));
        bad |= json_object_set_new(root, "version",
                                   json_string(meta->version ? meta->version : CB_VERSION));
        bad |= json_object_set_new(root, "weights_version", json_integer(CB_WEIGHTS_VERSION));
        if (meta->binding)
            bad |= json_object_set_new(root, "binding", json_string(meta->binding));
        bad |= json_object_set_new(root, "method", json_string(method));
        if (meta->precision)
            bad |= json_object_set_new(root, "precision", json_string(meta->precision));
        bad |= json_object_set_new(root, "engine",
                                   meta->engine ? json_string(meta->engine) : json_null());
        bad |= json_object_set(root, "params", params);
        bad |= json_object_set_new(
            root, "dtype", json_string(meta->dtype == CB_DTYPE_F32 ? "float32" : "float64"));
        bad |= json_object_set_new(root, "points", json_integer((json_int_t)meta->npoints));
        bad |= json_object_set(root, "columns", columns);
        bad |= json_object_set(root, "mesh", mesh);
        bad |= json_object_set(root, "cage", cage);
        if (meta->method == CB_METHOD_GREEN) {
            json_t *g = green_rest(meta->cage);
            bad |= !g || json_object_set_new(root, "green", g);
        }
    }
    if (!bad && meta->quality) {
        char *q = cb_quality_json(meta->quality);
        bad |= set_text_object(root, "quality", q) || !q;
        free(q);
    } else if (!bad) {
        bad |= set_text_object(root, "quality", meta->quality_json);
    }
    if (!bad) bad |= set_text_object(root, "report", meta->report_json);
    if (!bad && meta->cage_report) {
        char *r = cb_cage_report_json(meta->cage_report);
        bad |= set_text_object(root, "cage_report", r) || !r;
        free(r);
    }
    if (!bad && meta->sparse) {
        json_t *so = json_pack("{s:f, s:I}", "threshold", meta->sparse->threshold, "nnz",
                               (json_int_t)meta->sparse->nnz);
        bad |= !so || json_object_set_new(root, "sparse", so);
    }
    json_decref(params);
    json_decref(columns);
    json_decref(mesh);
    json_decref(cage);
    if (bad) {
        json_decref(root);
        return cbi_fail(err, CB_ERR_NOMEM, path, 0, -1, "sidecar: out of memory building JSON");
    }
    *out = root;
    return CB_OK;
}

static cb_result dump_root(json_t *root, const char *path, char **out, cb_error *err)
{
    *out = cbi_json_dumps(root, JSON_INDENT(2) | JSON_REAL_PRECISION(17));
    return *out ? CB_OK
                : cbi_fail(err, CB_ERR_NOMEM, path, 0, -1,
                           "sidecar: out of memory building JSON");
}

cb_result cb_sidecar_json(const cb_binding_meta *meta, char **out, cb_error *err)
{
    if (!out) return cbi_err(err, CB_ERR_INVALID, "sidecar: NULL argument");
    *out = NULL;
    json_t *root;
    cb_result rc = sidecar_build(meta, NULL, &root, err);
    if (rc == CB_OK) rc = dump_root(root, NULL, out, err);
    json_decref(root);
    return rc;
}

cb_result cb_sidecar_write(const char *path, const cb_binding_meta *meta, cb_error *err)
{
    if (!path) return cbi_err(err, CB_ERR_INVALID, "sidecar: NULL path");
    json_t *root;
    char *text = NULL;
    cb_result rc = sidecar_build(meta, path, &root, err);
    if (rc == CB_OK) rc = dump_root(root, path, &text, err);
    if (rc == CB_OK) rc = write_atomic(path, text, err);
    free(text);
    json_decref(root);
    return rc;
}

/* ------------------------------------------------------------------------ */
/* Reading                                                                   */

static cb_result bad_field(cb_error *err, const char *path, const char *field, const char *what)
{
    return cbi_fail(err, CB_ERR_PARSE, path, 0, -1, "sidecar: field '%s' %s", field, what);
}

static cb_result get_count(json_t *o, const char *key, const char *field, const char *path,
                           size_t *out, cb_error *err)
{
    json_t *v = json_object_get(o, key);
    if (!v) return bad_field(err, path, field, "is missing");
    if (!json_is_integer(v)) return bad_field(err, path, field, "must be an integer");
    json_int_t x = json_integer_value(v);
    if (x < 0) return bad_field(err, path, field, "must not be negative");
    if ((unsigned long long)x > (size_t)-1) return bad_field(err, path, field, "is too large");
    *out = (size_t)x;
    return CB_OK;
}

static int valid_hash(const char *s)
{
    if (strncmp(s, "sha256:", 7) != 0 || strlen(s) != 71) return 0;
    for (int i = 7; i < 71; i++)
        if (!((s[i] >= '0' && s[i] <= '9') || (s[i] >= 'a' && s[i] <= 'f'))) return 0;
    return 1;
}

static cb_result get_hash(json_t *o, const char *field, const char *path, char out[72],
                          cb_error *err)
{
    if (!json_is_object(o)) return bad_field(err, path, field, "is missing");
    json_t *v = json_object_get(o, "sha256");
    out[0] = '\0';
    if (!v) return bad_field(err, path, field, "is missing");
    if (json_is_null(v)) return CB_OK;
    if (!json_is_string(v) || !valid_hash(json_string_value(v)))
        return bad_field(err, path, field, "must be \"sha256:\" and 64 hex digits");
    memcpy(out, json_string_value(v), 72);
    return CB_OK;
}

static cb_result read_cage(json_t *cage, const char *path, cb_mesh *m, cb_error *err)
{
    json_t *vs = json_object_get(cage, "vertices");
    json_t *ts = json_object_get(cage, "triangles");
    if (!json_is_array(vs)) return bad_field(err, path, "cage.vertices", "must be an array");
    if (!json_is_array(ts)) return bad_field(err, path, "cage.triangles", "must be an array");
    size_t nv = json_array_size(vs), nt = json_array_size(ts);
    if (nv > UINT32_MAX) return bad_field(err, path, "cage.vertices", "has too many entries");
    if (cb_mesh_alloc(m, nv, nt) != CB_OK)
        return cbi_fail(err, CB_ERR_NOMEM, path, 0, -1, "sidecar: out of memory");
    for (size_t i = 0; i < nv; i++) {
        json_t *v = json_array_get(vs, i);
        if (!json_is_array(v) || json_array_size(v) != 3) goto bad_vertex;
        for (size_t d = 0; d < 3; d++) {
            json_t *x = json_array_get(v, d);
            if (!json_is_number(x) || !isfinite(json_number_value(x))) goto bad_vertex;
            m->verts[3 * i + d] = json_number_value(x);
        }
        continue;
    bad_vertex:
        cb_mesh_free(m);
        return cbi_fail(err, CB_ERR_PARSE, path, 0, -1,
                        "sidecar: field 'cage.vertices[%zu]' must be 3 finite numbers", i);
    }
    for (size_t i = 0; i < nt; i++) {
        json_t *t = json_array_get(ts, i);
        if (!json_is_array(t) || json_array_size(t) != 3) goto bad_tri;
        for (size_t d = 0; d < 3; d++) {
            json_t *x = json_array_get(t, d);
            if (!json_is_integer(x) || json_integer_value(x) < 0 ||
                (unsigned long long)json_integer_value(x) >= nv)
                goto bad_tri;
            m->tris[3 * i + d] = (uint32_t)json_integer_value(x);
        }
        continue;
    bad_tri:
        cb_mesh_free(m);
        return cbi_fail(err, CB_ERR_PARSE, path, 0, -1,
                        "sidecar: field 'cage.triangles[%zu]' must be 3 vertex indices "
                        "below %zu",
                        i, nv);
    }
    return CB_OK;
}

/* Checks a parsed sidecar and fills what the caller asked for. */
static cb_result read_root(json_t *root, const char *path, cb_method *method, size_t *npoints,
                           size_t *nphi, size_t *npsi, cb_mesh *cage_out, char mesh_hash[72],
                           char cage_hash[72], cb_error *err)
{
    cb_result rc = CB_OK;
    cb_mesh cage;
    memset(&cage, 0, sizeof cage);
    if (!json_is_object(root))
        return cbi_fail(err, CB_ERR_PARSE, path, 0, -1, "sidecar: not a JSON object");
    json_t *v = json_object_get(root, "format");
    if (!json_is_string(v) || strcmp(json_string_value(v), SIDECAR_FORMAT) != 0)
        return bad_field(err, path, "format", "must be \"" SIDECAR_FORMAT "\"");
    /* Format 1 had its number in "version"; from 2 on it is "format_version"
     * and "version" is the release that wrote the file. */
    json_t *fv = json_object_get(root, "format_version");
    const char *vfield = fv ? "format_version" : "version";
    v = fv ? fv : json_object_get(root, "version");
    if (!json_is_integer(v)) return bad_field(err, path, vfield, "must be an integer");
    json_int_t ver = json_integer_value(v);
    if (ver < 1 || ver > SIDECAR_VERSION || (!fv && ver != 1))
        return cbi_fail(err, CB_ERR_FORMAT, path, 0, -1,
                        "sidecar: %s %lld is not supported (need 1 to %d)", vfield,
                        (long long)ver, SIDECAR_VERSION);
    v = json_object_get(root, "method");
    cb_method m = json_is_string(v) ? cb_method_from_name(json_string_value(v))
                                    : CB_METHOD_NONE;
    if (m == CB_METHOD_NONE) return bad_field(err, path, "method", "must name a known method");
    size_t np = 0, nc = 0, nf = 0;
    json_t *columns = json_object_get(root, "columns");
    if (!json_is_object(columns)) return bad_field(err, path, "columns", "must be an object");
    if ((rc = get_count(root, "points", "points", path, &np, err)) != CB_OK ||
        (rc = get_count(columns, "phi", "columns.phi", path, &nc, err)) != CB_OK ||
        (rc = get_count(columns, "psi", "columns.psi", path, &nf, err)) != CB_OK)
        return rc;
    char mh[72], ch[72];
    json_t *cage_obj = json_object_get(root, "cage");
    if ((rc = get_hash(json_object_get(root, "mesh"), "mesh.sha256", path, mh, err)) != CB_OK ||
        (rc = get_hash(cage_obj, "cage.sha256", path, ch, err)) != CB_OK)
        return rc;
    if ((rc = read_cage(cage_obj, path, &cage, err)) != CB_OK) return rc;
    if (nc != cage.nverts) {
        rc = bad_field(err, path, "columns.phi", "differs from the cage's vertex count");
        goto cleanup;
    }
    if (nf != (m == CB_METHOD_GREEN ? cage.ntris : 0)) {
        rc = bad_field(err, path, "columns.psi",
                       m == CB_METHOD_GREEN ? "differs from the cage's triangle count"
                                            : "must be 0 for an affine method");
        goto cleanup;
    }
    if (method) *method = m;
    if (npoints) *npoints = np;
    if (nphi) *nphi = nc;
    if (npsi) *npsi = nf;
    if (mesh_hash) memcpy(mesh_hash, mh, 72);
    if (cage_hash) memcpy(cage_hash, ch, 72);
    if (cage_out) {
        *cage_out = cage;
        memset(&cage, 0, sizeof cage);
    }
cleanup:
    cb_mesh_free(&cage);
    return rc;
}

/* Parses sidecar text (size bytes); *root on success. */
static cb_result parse_root(const char *data, size_t size, const char *path, json_t **root,
                            cb_error *err)
{
    json_error_t jerr;
    *root = cbi_json_loadb(data, size, &jerr);
    if (!*root && cbi_json_oom(&jerr))
        return cbi_fail(err, CB_ERR_NOMEM, path, 0, -1, "sidecar: out of memory reading JSON");
    if (!*root)
        return cbi_fail(err, CB_ERR_PARSE, path, jerr.line > 0 ? jerr.line : 0, jerr.position,
                        "sidecar: %s", jerr.text);
    return CB_OK;
}

cb_result cb_sidecar_read(const char *path, cb_method *method, size_t *npoints, size_t *nphi,
                          size_t *npsi, cb_mesh *cage_out, char mesh_hash[72],
                          char cage_hash[72], cb_error *err)
{
    if (cage_out) memset(cage_out, 0, sizeof *cage_out);
    if (!path) return cbi_err(err, CB_ERR_INVALID, "sidecar: NULL path");
    void *data = NULL;
    size_t size = 0;
    cb_result rc = cbi_read_whole_file(path, &data, &size, err);
    if (rc != CB_OK) return rc;
    json_t *root = NULL;
    rc = parse_root(data, size, path, &root, err);
    free(data);
    if (rc == CB_OK)
        rc = read_root(root, path, method, npoints, nphi, npsi, cage_out, mesh_hash, cage_hash,
                       err);
    json_decref(root);
    return rc;
}

cb_result cb_sidecar_write_json(const char *path, const char *text, cb_error *err)
{
    if (!path || !text) return cbi_err(err, CB_ERR_INVALID, "sidecar: NULL argument");
    json_t *root = NULL;
    char *out = NULL;
    cb_result rc = parse_root(text, strlen(text), path, &root, err);
    if (rc == CB_OK) rc = read_root(root, path, NULL, NULL, NULL, NULL, NULL, NULL, NULL, err);
    if (rc == CB_OK) rc = dump_root(root, path, &out, err);
    if (rc == CB_OK) rc = write_atomic(path, out, err);
    free(out);
    json_decref(root);
    return rc;
}

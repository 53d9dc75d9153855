/* A program of another host built against the installed library (pkg-config
 * cagebind): binds a tetrahedron cage, whose mean value coordinates are the
 * barycentric coordinates, and a box cage, whose weights of every method
 * sum to one and reproduce the points; with --opencl, the same box bind on
 * the first OpenCL device, through the kernels compiled into the library.
 * Prints TAP lines ("ok - ...", "not ok - ..."); exit status 1 on a failure. */
#include <cagebind.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int failures;

static void check(int ok, const char *what)
{
    printf("%s - %s\n", ok ? "ok" : "not ok", what);
    if (!ok) failures++;
}

static void report(cb_result r, const cb_error *err, const char *what)
{
    char buf[1024];
    cb_error_format(err, buf, sizeof buf);
    printf("not ok - %s: %s (%s)\n", what, cb_strerror(r), buf);
    failures++;
}

/* Tetrahedron (0,0,0) (1,0,0) (0,1,0) (0,0,1), outward faces. */
static const double tet_v[] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1};
static const uint32_t tet_t[] = {0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3};
/* Unit box, vertex x + 2y + 4z, outward faces. */
static const double box_v[] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0,
                               0, 0, 1, 1, 0, 1, 0, 1, 1, 1, 1, 1};
static const uint32_t box_t[] = {0, 2, 3, 0, 3, 1, 4, 5, 7, 4, 7, 6, 0, 1, 5, 0, 5, 4,
                                 2, 6, 7, 2, 7, 3, 0, 4, 6, 0, 6, 2, 1, 3, 7, 1, 7, 5};
static const double pts[] = {0.1, 0.2, 0.3, 0.25, 0.25, 0.25, 0.05, 0.6, 0.1, 0.3, 0.01, 0.02};
#define NPTS 4

static cb_result make_cage(cb_mesh *m, const double *v, size_t nv, const uint32_t *t, size_t nt,
                           cb_error *err)
{
    cb_result r = cb_mesh_alloc(m, nv, nt);
    if (r) return r;
    memcpy(m->verts, v, 3 * nv * sizeof *v);
    memcpy(m->tris, t, 3 * nt * sizeof *t);
    cb_cage_report rep;
    return cb_cage_check(m, NULL, &rep, err);
}

static cb_result bind(const cb_mesh *cage, cb_method method, cb_cl_engine *engine,
                      cb_weights *w, cb_error *err)
{
    cb_method_params p;
    cb_result r = cb_method_params_init(&p, method, err);
    if (r) return r;
    cb_run_options run = {.engine = engine, .precision = engine ? CB_PREC_FP32 : CB_PREC_FP64};
    return cb_bind_method(cage, pts, NPTS, &p, &run, w, NULL, err);
}

static void tetrahedron(void)
{
    cb_mesh cage = {0};
    cb_weights w = {0};
    cb_error err = {0};
    cb_result r = make_cage(&cage, tet_v, 4, tet_t, 4, &err);
    if (!r) r = bind(&cage, CB_METHOD_MVC, NULL, &w, &err);
    if (r) {
        report(r, &err, "tetrahedron bind");
    } else {
        double dev = 0;
        for (size_t i = 0; i < NPTS; i++) {
            const double *p = &pts[3 * i], *row = cb_weights_row(&w, i, NULL);
            const double bary[4] = {1 - p[0] - p[1] - p[2], p[0], p[1], p[2]};
            for (int k = 0; k < 4; k++) dev = fmax(dev, fabs(row[k] - bary[k]));
        }
        printf("# tetrahedron: max |w - barycentric| = %.3g\n", dev);
        check(w.ncols == 4 && dev < 1e-12, "mvc weights in a tetrahedron are its barycentric "
                                           "coordinates");
    }
    cb_weights_free(&w);
    cb_mesh_free(&cage);
}

/* Max over points of |sum of the first nphi columns - 1|. */
static double pou(const cb_weights *w)
{
    double dev = 0, buf[64];
    for (size_t i = 0; i < w->npoints; i++) {
        const double *row = cb_weights_row(w, i, buf);
        double s = 0;
        for (size_t k = 0; k < w->nphi; k++) s += row[k];
        dev = fmax(dev, fabs(s - 1));
    }
    return dev;
}

/* Deforms by the box moved by (1, 2, 3): every point moves by as much. */
static double translation_error(const cb_weights *w, const cb_mesh *cage)
{
    double moved[24], out[3 * NPTS], dev = INFINITY;
    for (int i = 0; i < 24; i++) moved[i] = box_v[i] + (i % 3) + 1;
    if (cb_deform(w, cage, moved, 1, NULL, NULL, out, NULL) == CB_OK) {
        dev = 0;
        for (int i = 0; i < 3 * NPTS; i++) dev = fmax(dev, fabs(out[i] - pts[i] - (i % 3) - 1));
    }
    return dev;
}

static void box(cb_method method, cb_cl_engine *engine, double tol)
{
    cb_mesh cage = {0};
    cb_weights w = {0};
    cb_error err = {0};
    char what[128];
    snprintf(what, sizeof what, "%s weights in a box (%s)", cb_method_name(method),
             engine ? "opencl fp32" : "cpu");
    cb_result r = make_cage(&cage, box_v, 8, box_t, 12, &err);
    if (!r) r = bind(&cage, method, engine, &w, &err);
    if (r) {
        report(r, &err, what);
    } else {
        double d = pou(&w), t = translation_error(&w, &cage);
        printf("# %s: max |sum w - 1| = %.3g, translation error %.3g\n", what, d, t);
        check(d < tol && t < tol, what);
    }
    cb_weights_free(&w);
    cb_mesh_free(&cage);
}

static void bad_input(void)
{
    static const char obj[] = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n";
    cb_mesh m = {0};
    cb_error err = {0};
    cb_result r = cb_mesh_read_memory(obj, sizeof obj - 1, CB_FMT_OBJ, "bad.obj", NULL, &m,
                                      &err);
    printf("# %s:%ld: %s\n", err.file, err.line, err.message);
    check(r == CB_ERR_RANGE && err.line == 4 && strcmp(err.file, "bad.obj") == 0,
          "a face index out of range is refused with its file and line");
    cb_mesh_free(&m);
}

int main(int argc, char **argv)
{
    int opencl = argc > 1 && strcmp(argv[1], "--opencl") == 0;
    printf("# cagebind %s (header %s)\n", cb_version(), CB_VERSION);
    check(strcmp(cb_version(), CB_VERSION) == 0, "the library is the release of its header");
    tetrahedron();
    box(CB_METHOD_MVC, NULL, 1e-12);
    box(CB_METHOD_GREEN, NULL, 1e-12);
    bad_input();
    if (opencl) {
        cb_cl_engine *e = NULL;
        cb_error err = {0};
        cb_result r = cb_cl_engine_create(NULL, &e, &err);
        if (r) {
            report(r, &err, "an OpenCL engine");
        } else {
            printf("# device: %s\n", cb_cl_engine_device(e)->name);
            box(CB_METHOD_MVC, e, 1e-5);
        }
        cb_cl_engine_free(e);
    }
    return failures ? 1 : 0;
}

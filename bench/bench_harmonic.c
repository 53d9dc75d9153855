/* Harmonic coordinates bench: an icosphere model (40,962 vertices) inside
 * star cages of 42 and 162 vertices, at grid resolutions 32, 64, 128.
 * Prints the time split, multigrid work to a relative residual of 1e-6,
 * plain Jacobi capped at 2000 sweeps (and the multigrid work to reach the
 * residual Jacobi reached), the raw reconstruction error relative to the
 * model diagonal and the rest-pose surface-area change of the model
 * (p' = W V with the rest cage; docs/REFERENCES.md, T3), with the thesis's
 * hat boundary values ("hat") and the linear-precision boundary values
 * ("lin"). Each configuration runs on the CPU solver (all cores) and on the
 * OpenCL solver (the default device; rows "cl"), side by side; the CPU path
 * skips the 128 "lin" rows to keep the bench short. Set CB_BENCH_QUICK=1 for
 * 32 and 64 only. */
#define _GNU_SOURCE /* open_memstream, mkdtemp */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fixtures.h"

static double mesh_area(const double *v, const uint32_t *t, size_t nt)
{
    double a = 0;
    for (size_t i = 0; i < nt; i++) {
        const double *p = v + 3 * t[3 * i], *q = v + 3 * t[3 * i + 1],
                     *r = v + 3 * t[3 * i + 2];
        double e1[3], e2[3];
        for (int k = 0; k < 3; k++) e1[k] = q[k] - p[k], e2[k] = r[k] - p[k];
        double c[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2],
                       e1[0] * e2[1] - e1[1] * e2[0]};
        a += 0.5 * sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]);
    }
    return a;
}

static int run(const cb_mesh *cage, const cb_mesh *model, int res, cb_harmonic_solver s,
               int max_it, double tol, int lin, cb_cl_engine *eng, cb_harmonic_report *r,
               double *area_change, double *minw)
{
    cb_harmonic_options o = {.resolution = res,
                             .solver = s,
                             .max_iterations = max_it,
                             .tolerance = tol,
                             .boundary = (cb_harmonic_boundary)lin,
                             .cl_engine = eng};
    cb_weights w;
    cb_error e;
    if (cb_bind_harmonic(cage, model->verts, model->nverts, &o, &w, r, &e) != CB_OK) {
        fprintf(stderr, "bind failed: %s\n", e.message);
        return 1;
    }
    if (minw) {
        *minw = 0;
        for (size_t i = 0; i < w.npoints * w.ncols; i++) *minw = fmin(*minw, w.w[i]);
    }
    if (area_change) {
        double *out = malloc(3 * model->nverts * sizeof *out);
        if (!out || cb_deform(&w, cage, cage->verts, 1, NULL, NULL, out, &e) != CB_OK) {
            fprintf(stderr, "deform failed\n");
            free(out);
            cb_weights_free(&w);
            return 1;
        }
        double a0 = mesh_area(model->verts, model->tris, model->ntris);
        double a1 = mesh_area(out, model->tris, model->ntris);
        *area_change = (a1 - a0) / a0;
        free(out);
    }
    cb_weights_free(&w);
    return 0;
}

/* ------------------------------------------------------------------------ */
/* Convergence: the deformed model (displacement form, p + W (V' - V)) at
 * res 32/64/128 with both boundaries and --correction none, against the
 * finest run (sub-cell, REF_RES) and, when blender is on PATH, against
 * Blender's Mesh Deform at its highest precision run (CB_BENCH_BLENDER,
 * default 5,6,7), with each precision's bind time in the same run.
 * CB_BENCH_CASE=k runs case k (0..3) alone, CB_BENCH_TOLERANCE sets the
 * solver's tolerance (default 1e-6). */

#define REF_RES 128

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* A smooth deformation of the cage. */
static void bend(const cb_mesh *cage, double *out)
{
    for (size_t i = 0; i < cage->nverts; i++) {
        const double *v = cage->verts + 3 * i;
        out[3 * i] = v[0] + 0.25 * sin(1.7 * v[1]) + 0.1 * v[2];
        out[3 * i + 1] = v[1] + 0.2 * cos(1.3 * v[2]) * v[0];
        out[3 * i + 2] = v[2] * (1 + 0.25 * v[0]) + 0.1 * sin(2 * v[1]);
    }
}

/* A rounded box of quads: each face of [-1, 1]^3 cut in 3 x 3, its vertices
 * moved halfway to the sphere of radius 1.2 (non-planar quads). As read
 * from OBJ: faces kept; tri: the same cage as triangles only. */
static int quad_box(cb_mesh *quads, cb_mesh *tri)
{
    char *obj = NULL;
    size_t len = 0;
    FILE *f = open_memstream(&obj, &len);
    if (!f) return 1;
    /* vertices on the box surface, on a 4 x 4 x 4 lattice */
    int id[4][4][4];
    int nv = 0;
    for (int z = 0; z < 4; z++)
        for (int y = 0; y < 4; y++)
            for (int x = 0; x < 4; x++) {
                id[z][y][x] = -1;
                if (x && x < 3 && y && y < 3 && z && z < 3) continue;
                double p[3] = {-1 + 2.0 * x / 3, -1 + 2.0 * y / 3, -1 + 2.0 * z / 3};
                double r = sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]), s = 0.5 + 0.6 / r;
                fprintf(f, "v %.17g %.17g %.17g\n", p[0] * s, p[1] * s, p[2] * s);
                id[z][y][x] = ++nv;
            }
    /* quads counter-clockwise from outside: for each axis and side */
    for (int a = 0; a < 3; a++)
        for (int side = 0; side < 2; side++)
            for (int i = 0; i < 3; i++)
                for (int j = 0; j < 3; j++) {
                    int c[4][3];
                    const int u = (a + 1) % 3, v = (a + 2) % 3;
                    const int du[4] = {0, 1, 1, 0}, dv[4] = {0, 0, 1, 1};
                    for (int k = 0; k < 4; k++) {
                        int kk = side ? k : 3 - k;
                        c[k][a] = side ? 3 : 0;
                        c[k][u] = i + du[kk];
                        c[k][v] = j + dv[kk];
                    }
                    fprintf(f, "f %d %d %d %d\n", id[c[0][2]][c[0][1]][c[0][0]],
                            id[c[1][2]][c[1][1]][c[1][0]], id[c[2][2]][c[2][1]][c[2][0]],
                            id[c[3][2]][c[3][1]][c[3][0]]);
                }
    fclose(f);
    cb_error e;
    cb_result r = cb_mesh_read_memory(obj, len, CB_FMT_OBJ, "quad_box.obj", NULL, quads, &e);
    free(obj);
    if (r != CB_OK) {
        fprintf(stderr, "quad box: %s\n", e.message);
        return 1;
    }
    memset(tri, 0, sizeof *tri);
    tri->nverts = quads->nverts, tri->verts = quads->verts;
    tri->ntris = quads->ntris, tri->tris = quads->tris;
    return 0;
}

/* Deformed model by harmonic weights, displacement form. */
static int harmonic_deformed(const cb_mesh *cage, const double *cage_def, const double *pts,
                             size_t n, int res, cb_harmonic_boundary b, double *out,
                             double *secs)
{
    cb_harmonic_options o = {.resolution = res, .boundary = b};
    if (getenv("CB_BENCH_TOLERANCE")) o.tolerance = atof(getenv("CB_BENCH_TOLERANCE"));
    cb_weights w;
    cb_error e;
    cb_harmonic_report r;
    double t0 = now_s();
    if (cb_bind_harmonic(cage, pts, n, &o, &w, &r, &e) != CB_OK) {
        fprintf(stderr, "bind failed: %s\n", e.message);
        return 1;
    }
    *secs = now_s() - t0;
    const size_t C = cage->nverts;
    for (size_t i = 0; i < n; i++)
        for (int a = 0; a < 3; a++) {
            double d = 0;
            for (size_t k = 0; k < C; k++)
                d += w.w[i * C + k] *
                     (cage_def[3 * k + (size_t)a] - cage->verts[3 * k + (size_t)a]);
            out[3 * i + (size_t)a] = pts[3 * i + (size_t)a] + d;
        }
    cb_weights_free(&w);
    return 0;
}

static double mean_dist(const double *a, const double *b, size_t n, double diag)
{
    double s = 0;
    for (size_t i = 0; i < n; i++) {
        double d[3] = {a[3 * i] - b[3 * i], a[3 * i + 1] - b[3 * i + 1],
                       a[3 * i + 2] - b[3 * i + 2]};
        s += sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    }
    return s / (double)n / diag;
}

static const char blender_script[] =
    "import bpy, sys, time\n"
    "a = sys.argv[sys.argv.index('--') + 1:]\n"
    "L = open(a[0]).read().split('\\n')\n"
    "nm, nc, nf = map(int, L[0].split())\n"
    "rd = lambda l: tuple(float(x) for x in l.split())\n"
    "P = [rd(l) for l in L[1:1 + nm]]\n"
    "V = [rd(l) for l in L[1 + nm:1 + nm + nc]]\n"
    "D = [rd(l) for l in L[1 + nm + nc:1 + nm + 2 * nc]]\n"
    "F = [tuple(int(x) for x in l.split()) for l in L[1 + nm + 2 * nc:1 + nm + 2 * nc + nf]]\n"
    "bpy.ops.wm.read_factory_settings(use_empty=True)\n"
    "sc = bpy.context.scene\n"
    "mm = bpy.data.meshes.new('model'); mm.from_pydata(P, [], [])\n"
    "mo = bpy.data.objects.new('model', mm); sc.collection.objects.link(mo)\n"
    "cm = bpy.data.meshes.new('cage'); cm.from_pydata(V, [], F)\n"
    "co = bpy.data.objects.new('cage', cm); sc.collection.objects.link(co)\n"
    "bpy.context.view_layer.objects.active = mo\n"
    "def setc(X):\n"
    "    for i, v in enumerate(co.data.vertices): v.co = X[i]\n"
    "    co.data.update()\n"
    "def pos():\n"
    "    dg = bpy.context.evaluated_depsgraph_get(); dg.update()\n"
    "    return [v.co[:] for v in mo.evaluated_get(dg).data.vertices]\n"
    "out = open(a[1], 'w')\n"
    "for p in map(int, a[2].split(',')):\n"
    "    setc(V)\n"
    "    md = mo.modifiers.new('md', 'MESH_DEFORM'); md.object = co; md.precision = p\n"
    "    t0 = time.time()\n"
    "    with bpy.context.temp_override(object=mo, active_object=mo):\n"
    "        bpy.ops.object.meshdeform_bind(modifier=md.name)\n"
    "    t = time.time() - t0\n"
    "    R = pos(); setc(D); Q = pos()\n"
    "    out.write('%d %.6f\\n' % (p, t))\n"
    "    for r, q, x in zip(R, Q, P):\n"
    "        out.write('%.17g %.17g %.17g\\n' % tuple(x[k] + q[k] - r[k] for k in range(3)))\n"
    "    mo.modifiers.remove(md)\n"
    "out.close()\n";

/* Blender's Mesh Deform at the precisions CB_BENCH_BLENDER lists (default
 * 5,6,7; "none": skip): deformed model (displacement form) into out[k][3n],
 * bind seconds into secs[k], the precisions into prec; returns how many ran
 * (0 when blender is missing or failed). */
static int blender_deformed(const cb_mesh *cage, const double *cage_def, const double *pts,
                            size_t n, double *out[3], double secs[3], int prec[3])
{
    const char *list = getenv("CB_BENCH_BLENDER") ? getenv("CB_BENCH_BLENDER") : "5,6,7";
    int np = sscanf(list, "%d,%d,%d", &prec[0], &prec[1], &prec[2]);
    if (np < 1 || system("command -v blender >/dev/null 2>&1") != 0) return 0;
    for (int k = 0; k < np; k++)
        if (prec[k] < 2 || prec[k] > 10) return 0;
    char dir[] = "/tmp/cb_bench_blenderXXXXXX";
    if (!mkdtemp(dir)) return 0;
    char in[128], res[128], py[128], cmd[512];
    snprintf(in, sizeof in, "%s/in.txt", dir);
    snprintf(res, sizeof res, "%s/out.txt", dir);
    snprintf(py, sizeof py, "%s/md.py", dir);
    FILE *f = fopen(py, "w");
    if (!f) return 0;
    fputs(blender_script, f);
    fclose(f);
    if (!(f = fopen(in, "w"))) return 0;
    size_t nf = cb_mesh_face_count(cage);
    fprintf(f, "%zu %zu %zu\n", n, cage->nverts, nf);
    for (size_t i = 0; i < n; i++)
        fprintf(f, "%.17g %.17g %.17g\n", pts[3 * i], pts[3 * i + 1], pts[3 * i + 2]);
    for (size_t i = 0; i < cage->nverts; i++)
        fprintf(f, "%.17g %.17g %.17g\n", cage->verts[3 * i], cage->verts[3 * i + 1],
                cage->verts[3 * i + 2]);
    for (size_t i = 0; i < cage->nverts; i++)
        fprintf(f, "%.17g %.17g %.17g\n", cage_def[3 * i], cage_def[3 * i + 1],
                cage_def[3 * i + 2]);
    for (size_t fi = 0; fi < nf; fi++) {
        const uint32_t *c;
        size_t k = cb_mesh_face(cage, fi, &c, NULL);
        for (size_t j = 0; j < k; j++) fprintf(f, "%s%u", j ? " " : "", (unsigned)c[j]);
        fputc('\n', f);
    }
    fclose(f);
    char plist[32];
    snprintf(plist, sizeof plist, "%d%s%.0d%s%.0d", prec[0], np > 1 ? "," : "",
             np > 1 ? prec[1] : 0, np > 2 ? "," : "", np > 2 ? prec[2] : 0);
    snprintf(cmd, sizeof cmd,
             "blender -b --factory-startup -noaudio --python %s -- %s %s %s >%s/log 2>&1", py,
             in, res, plist, dir);
    int rc = system(cmd);
    if (rc != 0 || !(f = fopen(res, "r"))) {
        fprintf(stderr, "blender failed (log in %s)\n", dir);
        return 0;
    }
    int done = 0;
    for (int k = 0; k < np; k++) {
        int p;
        if (fscanf(f, "%d %lf", &p, &secs[k]) != 2) break;
        for (size_t i = 0; i < 3 * n; i++)
            if (fscanf(f, "%lf", &out[k][i]) != 1) {
                fclose(f);
                return 0;
            }
        done++;
    }
    fclose(f);
    return done == np ? np : 0;
}

static int convergence(void)
{
    cb_mesh model = {0}, star = {0}, ushape = {0}, quads = {0}, tri = {0};
    if (fx_icosphere(&model, 4, 0.55) != CB_OK || fx_star_cage(&star, 1, 7) != CB_OK ||
        fx_ushape(&ushape) != CB_OK || quad_box(&quads, &tri))
        return 1;
    /* the U's model: points inside it */
    double lo[3], hi[3];
    cb_mesh_bbox(&ushape, lo, hi);
    fx_inside_args ia = {&ushape, 0.05};
    const size_t nu = 3000;
    double *upts = fx_points_in_box(nu, lo, hi, fx_keep_inside, &ia, 3);
    const struct {
        const char *name;
        const cb_mesh *cage;
        const double *pts;
        size_t n;
    } cases[4] = {{"star (42, triangles)", &star, model.verts, model.nverts},
                  {"U (triangles)", &ushape, upts, nu},
                  {"rounded box (56, quads)", &quads, model.verts, model.nverts},
                  {"rounded box (56, triangulated)", &tri, model.verts, model.nverts}};
    printf("\nconvergence, --correction none: mean distance of the deformed model "
           "(displacement "
           "form) / model diagonal, to cagebind sub-cell res %d and to Blender Mesh Deform's "
           "highest precision run\n",
           REF_RES);
    printf("%-31s %-14s %9s %11s %11s\n", "cage", "run", "bind_s", "vs_res128", "vs_blender");
    const char *only = getenv("CB_BENCH_CASE");
    for (int c = 0; c < 4; c++) {
        if (only && atoi(only) != c) continue;
        const size_t n = cases[c].n;
        const cb_mesh *cage = cases[c].cage;
        double diag = cb_points_diagonal(cases[c].pts, n);
        double *def = malloc(3 * cage->nverts * sizeof *def),
               *ref = malloc(3 * n * sizeof *ref), *cur = malloc(3 * n * sizeof *cur), *bl[3];
        for (int k = 0; k < 3; k++) bl[k] = malloc(3 * n * sizeof *bl[k]);
        if (!def || !ref || !cur || !bl[0] || !bl[1] || !bl[2]) return 1;
        bend(cage, def);
        double t, bt[3] = {0, 0, 0};
        int prec[3] = {0, 0, 0};
        if (harmonic_deformed(cage, def, cases[c].pts, n, REF_RES, CB_BOUNDARY_SUBCELL, ref,
                              &t))
            return 1;
        const int nbl = blender_deformed(cage, def, cases[c].pts, n, bl, bt, prec),
                  have_bl = nbl > 0;
        const double *top = have_bl ? bl[nbl - 1] : NULL;
        for (int b = 0; b < 2; b++)
            for (int r = 32; r <= 128; r *= 2) {
                if (harmonic_deformed(cage, def, cases[c].pts, n, r,
                                      b ? CB_BOUNDARY_SUBCELL : CB_BOUNDARY_HAT, cur, &t))
                    return 1;
                char run[32];
                snprintf(run, sizeof run, "%s %d", b ? "subcell" : "hat", r);
                printf("%-31s %-14s %9.3f %11.3g ", cases[c].name, run, t,
                       b && r == REF_RES ? 0.0 : mean_dist(cur, ref, n, diag));
                if (have_bl)
                    printf("%11.3g\n", mean_dist(cur, top, n, diag));
                else
                    printf("%11s\n", "-");
            }
        for (int k = 0; k < nbl; k++) {
            char run[32];
            snprintf(run, sizeof run, "blender %d", prec[k]);
            printf("%-31s %-14s %9.3f %11.3g %11.3g\n", cases[c].name, run, bt[k],
                   mean_dist(bl[k], ref, n, diag), mean_dist(bl[k], top, n, diag));
        }
        if (!have_bl)
            printf("%-31s (no Mesh Deform rows: blender missing or failed, or "
                   "CB_BENCH_BLENDER=none)\n",
                   cases[c].name);
        fflush(stdout);
        free(def), free(ref), free(cur);
        for (int k = 0; k < 3; k++) free(bl[k]);
    }
    free(upts);
    cb_mesh_free(&model), cb_mesh_free(&star), cb_mesh_free(&ushape), cb_mesh_free(&quads);
    return 0;
}

int main(void)
{
    if (getenv("CB_BENCH_CONVERGENCE")) return convergence();
    int quick = getenv("CB_BENCH_QUICK") != NULL;
    cb_mesh model = {0}, cages[2] = {{0}, {0}};
    if (fx_icosphere(&model, 6, 0.55) != CB_OK || fx_star_cage(&cages[0], 1, 7) != CB_OK ||
        fx_star_cage(&cages[1], 2, 7) != CB_OK) {
        fprintf(stderr, "fixtures failed\n");
        return 1;
    }
    cb_cl_engine *eng = NULL;
    cb_error ee;
    if (cb_cl_engine_create(NULL, &eng, &ee) != CB_OK) {
        printf("no OpenCL engine (%s): CPU rows only\n", ee.message);
        eng = NULL;
    } else {
        /* warm-up: the first build of the harmonic program is not timed */
        cb_harmonic_report rw;
        if (run(&cages[0], &model, 16, CB_SOLVER_MULTIGRID, 0, 1e-3, 0, eng, &rw, NULL, NULL))
            return 1;
        printf("OpenCL device: %s\n", cb_cl_engine_device(eng)->name);
    }
    printf("model: icosphere r=0.55, %zu vertices; star cages of %zu and %zu vertices; "
           "dev: cpu = CPU solver (threads), cl = OpenCL solver\n",
           model.nverts, cages[0].nverts, cages[1].nverts);
    printf("%4s %4s %4s %3s %12s %8s %7s %6s %7s %7s %7s %7s %7s %5s %7s %9s %9s %8s %9s\n",
           "C", "res", "bnd", "dev", "grid", "interior", "MiB", "cycles", "sweeps", "t_cls",
           "t_bnd", "t_solve", "t_smp", "out", "total", "recon_rel", "area_chg", "drift",
           "min_w");
    const int resl[3] = {32, 64, 128};
    for (int ci = 0; ci < 2; ci++)
        for (int ri = 0; ri < (quick ? 2 : 3); ri++)
            for (int lin = 0; lin < 2; lin++)
                for (int dev = 0; dev < 2; dev++) {
                    if (dev && !eng) continue;
                    if (!dev && lin && resl[ri] == 128) continue;
                    cb_harmonic_report r;
                    double ac = 0, mw = 0;
                    if (run(&cages[ci], &model, resl[ri], CB_SOLVER_MULTIGRID, 0, 1e-6, lin,
                            dev ? eng : NULL, &r, &ac, &mw))
                        return 1;
                    char g[32];
                    snprintf(g, sizeof g, "%dx%dx%d", r.nx, r.ny, r.nz);
                    printf("%4zu %4d %4s %3s %12s %8zu %7.1f %6d %7.1f %7.3f %7.3f %7.3f %7.3f "
                           "%5zu %7.3f %9.2e %+8.3f%% %8.1e %9.1e\n",
                           cages[ci].nverts, resl[ri], lin ? "lin" : "hat",
                           r.on_device ? "cl" : "cpu", g, r.cells_interior,
                           r.memory_bytes / 1048576.0, r.iterations, r.fine_sweeps,
                           r.t_classify, r.t_boundary, r.t_solve, r.t_sample, r.outside_points,
                           r.t_classify + r.t_boundary + r.t_solve + r.t_sample,
                           r.recon_err_max_rel, 100 * ac, r.drift_max, mw);
                    fflush(stdout);
                }
    printf("\nplain Jacobi (thesis) capped at 2000 sweeps vs multigrid to the same residual\n");
    printf("%4s %4s %3s %8s %10s %9s %12s %10s %9s %8s\n", "C", "res", "dev", "sweeps",
           "residual", "t_solve", "thesis_stop", "at_resid", "mg_sweeps", "ratio");
    const struct {
        int c, res;
    } jc[3] = {{0, 32}, {1, 32}, {0, 64}};
    for (int k = 0; k < 3; k++)
        for (int dev = 0; dev < 2; dev++) {
            if (dev && !eng) continue;
            cb_harmonic_report rj, rm;
            const cb_mesh *cage = &cages[jc[k].c];
            cb_cl_engine *e = dev ? eng : NULL;
            if (run(cage, &model, jc[k].res, CB_SOLVER_JACOBI, 2000, 1e-6, 0, e, &rj, NULL,
                    NULL))
                return 1;
            double target = rj.residual > 1e-6 ? rj.residual : 1e-6;
            if (run(cage, &model, jc[k].res, CB_SOLVER_MULTIGRID, 0, target, 0, e, &rm, NULL,
                    NULL))
                return 1;
            printf("%4zu %4d %3s %8d %10.2e %9.3f %12d %10.2e %9.1f %7.1fx\n", cage->nverts,
                   jc[k].res, rj.on_device ? "cl" : "cpu", rj.iterations, rj.residual,
                   rj.t_solve, rj.thesis_stop_iteration, rj.thesis_stop_residual,
                   rm.fine_sweeps, rj.fine_sweeps / rm.fine_sweeps);
            fflush(stdout);
        }
    cb_cl_engine_free(eng);
    cb_mesh_free(&model);
    cb_mesh_free(&cages[0]);
    cb_mesh_free(&cages[1]);
    return convergence();
}

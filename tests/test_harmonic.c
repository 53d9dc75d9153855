/* Harmonic coordinates: grid classification, the identities (partition of
 * unity, linear precision converging with the resolution), non-negativity
 * and locality on a non-convex cage against MVC, solver agreement, exact
 * correction, exterior points and the argument errors. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fixtures.h"

#if defined(__SANITIZE_ADDRESS__)
#define SANITIZED 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define SANITIZED 1
#endif
#endif
#ifndef SANITIZED
#define SANITIZED 0
#endif

static double *inside_points(const cb_mesh *cage, size_t n, double margin, unsigned seed)
{
    double lo[3], hi[3];
    cb_mesh_bbox(cage, lo, hi);
    fx_inside_args a = {cage, margin};
    double *p = fx_points_in_box(n, lo, hi, fx_keep_inside, &a, seed);
    assert_non_null(p);
    return p;
}

/* max |sum w - 1| and max |sum w v - p| over the points. */
static void identities(const cb_weights *w, const cb_mesh *cage, const double *pts, double *pou,
                       double *lin)
{
    *pou = 0, *lin = 0;
    for (size_t i = 0; i < w->npoints; i++) {
        const double *r = w->w + i * w->ncols;
        double s = 0, q[3] = {0, 0, 0};
        for (size_t k = 0; k < w->ncols; k++) {
            s += r[k];
            for (int a = 0; a < 3; a++) q[a] += r[k] * cage->verts[3 * k + (size_t)a];
        }
        *pou = fmax(*pou, fabs(s - 1));
        double d = 0;
        for (int a = 0; a < 3; a++)
            d += (q[a] - pts[3 * i + (size_t)a]) * (q[a] - pts[3 * i + (size_t)a]);
        *lin = fmax(*lin, sqrt(d));
    }
}

static void cube_cells_are_classified_exactly(void **state)
{
    /* [-1,1]^3 at resolution 16: h = 1/8 and every face lies on a grid plane
     * (all values exact in binary), so the closed-box test marks the two
     * cell layers touching each face: boundary = 18^3 - 14^3. */
    cb_mesh cage = {0};
    assert_int_equal(fx_cube(&cage, -1, 1), CB_OK);
    double p[3] = {0.1, 0.2, 0.3};
    cb_harmonic_options o = {.resolution = 16};
    cb_weights w;
    cb_harmonic_report r;
    cb_error e;
    assert_int_equal(cb_bind_harmonic(&cage, p, 1, &o, &w, &r, &e), CB_OK);
    assert_int_equal(r.nx, 20);
    assert_int_equal(r.ny, 20);
    assert_int_equal(r.nz, 20);
    assert_true(r.cell == 0.125);
    assert_int_equal(r.cells_interior, 14 * 14 * 14);
    assert_int_equal(r.cells_boundary, 18 * 18 * 18 - 14 * 14 * 14);
    assert_int_equal(r.cells_exterior, 20 * 20 * 20 - 18 * 18 * 18);
    cb_weights_free(&w);
    cb_mesh_free(&cage);
}

static void the_memory_bound_before_classification_covers_the_estimate(void **state)
{
    (void)state;
    /* The daemon's admission check: never below what the bind estimates
     * once its grid is classified, and growing with the resolution. */
    cb_mesh cage = {0};
    assert_int_equal(fx_cube(&cage, -1, 1), CB_OK);
    double p[3 * 4] = {0.1, 0.2, 0.3, -0.5, 0, 0, 0, 0.7, 0, 0.2, 0.2, -0.9};
    const cb_harmonic_solver solvers[3] = {CB_SOLVER_MULTIGRID, CB_SOLVER_CG, CB_SOLVER_JACOBI};
    for (int i = 0; i < 3; i++) {
        cb_harmonic_options o = {.resolution = 24, .solver = solvers[i]};
        cb_weights w;
        cb_harmonic_report r;
        cb_error e;
        assert_int_equal(cb_bind_harmonic(&cage, p, 4, &o, &w, &r, &e), CB_OK);
        double bound = cb_harmonic_memory_bound(&cage, 4, &o);
        assert_true(bound >= (double)r.memory_bytes);
        assert_true(bound < 4.0 * (double)r.memory_bytes);
        o.resolution = 48;
        assert_true(cb_harmonic_memory_bound(&cage, 4, &o) > 4 * bound);
        cb_weights_free(&w);
    }
    cb_harmonic_options bad = {.resolution = 8};
    assert_true(cb_harmonic_memory_bound(&cage, 4, &bad) == 0);
    assert_true(cb_harmonic_memory_bound(NULL, 4, NULL) == 0);
    cb_mesh_free(&cage);
}

static void box_cages_of_any_size_bind_at_any_resolution(void **state)
{
    /* Faces of an axis-aligned box that fall on a cell plane only up to
     * rounding can slip between the closed-box tests of both cells they
     * touch; classifying by the flood from the border then leaked into the
     * cage and these binds failed with "no interior grid cell". The interior
     * must be all the cells whose centres are inside, enclosed by boundary
     * cells. */
    (void)state;
    const double halves[] = {0.95, 1.0, 1.05, 1.1, 1.3};
    double p[2][3] = {{0.1, 0.2, 0.3}, {-0.5, 0.4, -0.2}};
    int runs = 0;
    for (size_t k = 0; k < sizeof halves / sizeof *halves; k++)
        for (int res = 16; res <= (SANITIZED ? 20 : 28); res++) {
            cb_mesh cage = {0};
            assert_int_equal(fx_cube(&cage, -halves[k], halves[k]), CB_OK);
            cb_harmonic_options o = {.resolution = res};
            cb_weights w;
            cb_harmonic_report r;
            cb_error e;
            cb_result rc = cb_bind_harmonic(&cage, &p[0][0], 2, &o, &w, &r, &e);
            if (rc != CB_OK) fail_msg("half %g, resolution %d: %s", halves[k], res, e.message);
            assert_true(r.cells_interior > 0);
            assert_int_equal(r.cells_interior + r.cells_boundary + r.cells_exterior,
                             (size_t)r.nx * r.ny * r.nz);
            double pou, lin;
            identities(&w, &cage, &p[0][0], &pou, &lin);
            assert_true(pou < 1e-12);
            assert_true(lin < 2 * r.cell); /* O(h), as for the cube below */
            cb_weights_free(&w);
            cb_mesh_free(&cage);
            runs++;
        }
    assert_true(runs >= 25);
}

static void
cube_weights_have_partition_of_unity_and_linear_precision_that_improves_with_resolution(
    void **state)
{
    cb_mesh cage = {0};
    assert_int_equal(fx_cube(&cage, -1, 1), CB_OK);
    const size_t n = 300;
    double *pts = inside_points(&cage, n, 0.3, 11);
    const int res[3] = {16, 32, 64};
    const int nres = SANITIZED ? 2 : 3;
    double lin[3];
    for (int k = 0; k < nres; k++) {
        cb_harmonic_options o = {.resolution = res[k]};
        cb_weights w;
        cb_harmonic_report r;
        cb_error e;
        assert_int_equal(cb_bind_harmonic(&cage, pts, n, &o, &w, &r, &e), CB_OK);
        assert_true(r.residual <= 1e-6);
        assert_true(r.iterations > 0 && r.iterations < 40);
        assert_int_equal(r.outside_points, 0);
        assert_true(r.drift_max < 1e-3);
        double pou;
        identities(&w, &cage, pts, &pou, &lin[k]);
        assert_true(pou < 1e-12);
        /* O(h) error from boundary values taken at the closest cage point */
        assert_true(lin[k] < 2 * r.cell);
        assert_true(fabs(r.recon_err_max_rel * cb_points_diagonal(pts, n) - lin[k]) < 1e-9);
        for (size_t i = 0; i < n * w.ncols; i++) assert_true(w.w[i] >= -1e-6);
        cb_weights_free(&w);
    }
    for (int k = 1; k < nres; k++) assert_true(lin[k] < 0.75 * lin[k - 1]);
    free(pts);
    cb_mesh_free(&cage);
}

/* The U cage: legs at x in [0,1] and [2,3] (y in [0,2]), bridge y in [2,3]. */
static int u_vertex(const cb_mesh *m, double x, double y, double z)
{
    for (size_t i = 0; i < m->nverts; i++) {
        const double *v = m->verts + 3 * i;
        if (v[0] == x && v[1] == y && v[2] == z) return (int)i;
    }
    return -1;
}

static void u_cage_weights_are_nonnegative_and_local_unlike_mvc(void **state)
{
    cb_mesh cage = {0};
    assert_int_equal(fx_ushape(&cage), CB_OK);
    const size_t n = 200;
    double *pts = inside_points(&cage, n + 1, 0.05, 5);
    /* last point: deep in the right leg, near its foot */
    double *q = pts + 3 * n;
    q[0] = 2.5, q[1] = 0.3, q[2] = 0.5;
    cb_harmonic_options o = {.resolution = SANITIZED ? 24 : 48};
    cb_weights w;
    cb_harmonic_report r;
    cb_error e;
    assert_int_equal(cb_bind_harmonic(&cage, pts, n + 1, &o, &w, &r, &e), CB_OK);
    double mn = 0;
    for (size_t i = 0; i < (n + 1) * w.ncols; i++) mn = fmin(mn, w.w[i]);
    assert_true(mn >= -1e-6); /* maximum principle, up to the solver's tolerance */
    /* the foot of the left leg: (0,0,0) */
    int v = u_vertex(&cage, 0, 0, 0);
    assert_true(v >= 0);
    double harm = w.w[n * w.ncols + (size_t)v];
    double *mvc = calloc(cage.nverts, sizeof *mvc);
    assert_non_null(mvc);
    cb_mvc_point(cage.verts, cage.nverts, cage.tris, cage.ntris, q, 1e-12, mvc, NULL, NULL);
    assert_true(fabs(harm) < 2e-3);
    assert_true(fabs(mvc[v]) > 10 * fabs(harm) + 1e-3);
    free(mvc);
    cb_weights_free(&w);
    free(pts);
    cb_mesh_free(&cage);
}

static void solvers_agree_and_the_thesis_criterion_stops_too_early(void **state)
{
    cb_mesh cage = {0};
    assert_int_equal(fx_star_cage(&cage, 1, 3), CB_OK);
    const size_t n = 100;
    double *pts = inside_points(&cage, n, 0.05, 9);
    cb_weights w[3];
    cb_harmonic_report r[3];
    for (int s = 0; s < 3; s++) {
        cb_harmonic_options o = {.resolution = 32, .solver = (cb_harmonic_solver)s};
        cb_error e;
        assert_int_equal(cb_bind_harmonic(&cage, pts, n, &o, &w[s], &r[s], &e), CB_OK);
        assert_true(r[s].residual <= 1e-6);
    }
    for (int s = 1; s < 3; s++)
        for (size_t i = 0; i < n * w[0].ncols; i++)
            assert_true(fabs(w[s].w[i] - w[0].w[i]) < 1e-4);
    /* Jacobi: the change-based stop fired with a residual far above 1e-6 */
    assert_true(r[CB_SOLVER_JACOBI].thesis_stop_iteration > 0);
    assert_true(r[CB_SOLVER_JACOBI].thesis_stop_iteration < r[CB_SOLVER_JACOBI].iterations);
    assert_true(r[CB_SOLVER_JACOBI].thesis_stop_residual > 1e-5);
    /* multigrid works far less than plain Jacobi */
    assert_true(r[CB_SOLVER_MULTIGRID].fine_sweeps * 5 < r[CB_SOLVER_JACOBI].fine_sweeps);
    for (int s = 0; s < 3; s++) cb_weights_free(&w[s]);
    free(pts);
    cb_mesh_free(&cage);
}

static void linear_boundary_values_give_linear_precision_to_solver_tolerance(void **state)
{
    cb_mesh cage = {0};
    assert_int_equal(fx_star_cage(&cage, 1, 6), CB_OK);
    const size_t n = 200;
    double *pts = inside_points(&cage, n, 0.25, 17); /* stencils clear of exterior cells */
    double lin[2], pou;
    for (int b = 0; b < 2; b++) {
        cb_harmonic_options o = {.resolution = 24, .boundary = (cb_harmonic_boundary)b};
        cb_weights w;
        cb_harmonic_report r;
        cb_error e;
        assert_int_equal(cb_bind_harmonic(&cage, pts, n, &o, &w, &r, &e), CB_OK);
        identities(&w, &cage, pts, &pou, &lin[b]);
        assert_true(pou < 1e-12);
        cb_weights_free(&w);
    }
    /* hat values: O(h) error; corrected: fp32 grid and 1e-6 residual only */
    assert_true(lin[0] > 1e-3);
    print_message("linear precision error: hat %.3g, corrected %.3g\n", lin[0], lin[1]);
    assert_true(lin[1] < 1e-4);
    free(pts);
    cb_mesh_free(&cage);
}

static void exact_correction_restores_both_identities(void **state)
{
    cb_mesh cage = {0};
    assert_int_equal(fx_star_cage(&cage, 1, 4), CB_OK);
    const size_t n = 200;
    double *pts = inside_points(&cage, n, 0.02, 21);
    cb_harmonic_options o = {.resolution = 24, .exact_correction = 1};
    cb_weights w;
    cb_harmonic_report r;
    cb_error e;
    assert_int_equal(cb_bind_harmonic(&cage, pts, n, &o, &w, &r, &e), CB_OK);
    double pou, lin;
    identities(&w, &cage, pts, &pou, &lin);
    assert_true(pou < 1e-10);
    assert_true(lin < 1e-10);
    assert_true(r.recon_err_max_rel > 1e-4); /* the raw error is reported */
    cb_weights_free(&w);
    free(pts);
    cb_mesh_free(&cage);
}

static void the_default_binding_reproduces_the_rest_pose_to_round_off(void **state)
{
    /* The registry's defaults (what the CLI and the daemon bind with) end
     * with the exact correction: the model does not move at rest. */
    (void)state;
    for (int c = 0; c < 2; c++) {
        cb_mesh cage = {0};
        assert_int_equal(c ? fx_ushape(&cage) : fx_star_cage(&cage, 1, 5), CB_OK);
        const size_t n = 300;
        double *pts = inside_points(&cage, n, 0.0, 31 + (unsigned)c);
        cb_method_params p;
        cb_error e;
        assert_int_equal(cb_method_params_init(&p, CB_METHOD_HARMONIC, &e), CB_OK);
        cb_weights w;
        assert_int_equal(cb_bind_method(&cage, pts, n, &p, NULL, &w, NULL, &e), CB_OK);
        cb_quality q64, q32;
        assert_int_equal(cb_quality_compute(&w, &cage, pts, n, &q64, &e), CB_OK);
        assert_int_equal(cb_weights_convert(&w, CB_DTYPE_F32, &e), CB_OK);
        assert_int_equal(cb_quality_compute(&w, &cage, pts, n, &q32, &e), CB_OK);
        print_message("default rest pose: fp64 %.3g, fp32 %.3g (mean, relative), min w %.3g\n",
                      q64.err_mean_rel, q32.err_mean_rel, q32.min_weight);
        assert_true(q64.err_mean_rel <= 1e-12);
        assert_true(q32.err_mean_rel <= 1e-7);
        assert_true(q64.pou_max <= 1e-12);
        assert_true(q32.min_weight >= -1e-3);
        cb_weights_free(&w);
        free(pts);
        cb_mesh_free(&cage);
    }
}

/* Mean |w - ref| over all entries. */
static double mean_distance(const cb_weights *a, const cb_weights *b)
{
    double d = 0;
    for (size_t i = 0; i < a->npoints * a->ncols; i++) d += fabs(a->w[i] - b->w[i]);
    return d / (double)(a->npoints * a->ncols);
}

static void sub_cell_boundary_reproduces_linear_functions_at_any_resolution(void **state)
{
    /* --correction none: the scheme alone. Points right up to the cage, so
     * the cut cells' sampling is exercised too. */
    (void)state;
    cb_mesh cage = {0};
    assert_int_equal(fx_star_cage(&cage, 1, 6), CB_OK);
    const size_t n = 400;
    double *pts = inside_points(&cage, n, 0.0, 17);
    const int res[] = {16, 23, 40};
    for (int r = 0; r < 3; r++) {
        cb_harmonic_options o = {
            .resolution = res[r], .tolerance = 1e-7, .boundary = CB_BOUNDARY_SUBCELL};
        cb_weights w;
        cb_harmonic_report rep;
        cb_error e;
        assert_int_equal(cb_bind_harmonic(&cage, pts, n, &o, &w, &rep, &e), CB_OK);
        double pou, lin;
        identities(&w, &cage, pts, &pou, &lin);
        print_message("res %d: linear precision error %.3g, %d cycles\n", res[r], lin,
                      rep.iterations);
        assert_true(pou < 1e-12);
        assert_true(lin < 3e-5);
        assert_true(rep.residual <= 1e-7);
        /* the stencil stays symmetric: conjugate gradients solve it too */
        o.solver = CB_SOLVER_CG;
        cb_weights wg;
        assert_int_equal(cb_bind_harmonic(&cage, pts, n, &o, &wg, NULL, &e), CB_OK);
        double dmax = 0;
        for (size_t i = 0; i < n * w.ncols; i++) dmax = fmax(dmax, fabs(wg.w[i] - w.w[i]));
        assert_true(dmax < 1e-4);
        cb_weights_free(&wg);
        cb_weights_free(&w);
    }
    free(pts);
    cb_mesh_free(&cage);
}

static void sub_cell_boundary_converges_at_second_order_on_an_icosahedron(void **state)
{
    /* 42-vertex subdivided icosahedron: the distance to a fine run falls at
     * least 3x from res 16 to res 32 (whole cells: about 2x). */
    (void)state;
    cb_mesh cage = {0};
    assert_int_equal(fx_icosphere(&cage, 1, 1.0), CB_OK);
    assert_int_equal(cage.nverts, 42);
    const size_t n = 500;
    double *pts = inside_points(&cage, n, 0.0, 23);
    const int ref_res = SANITIZED ? 64 : 128;
    double d[2][2];
    for (int b = 0; b < 2; b++) {
        cb_harmonic_boundary bd = b ? CB_BOUNDARY_SUBCELL : CB_BOUNDARY_HAT;
        cb_weights w[3];
        const int res[3] = {16, 32, ref_res};
        for (int r = 0; r < 3; r++) {
            cb_harmonic_options o = {.resolution = res[r], .boundary = bd};
            cb_error e;
            assert_int_equal(cb_bind_harmonic(&cage, pts, n, &o, &w[r], NULL, &e), CB_OK);
        }
        d[b][0] = mean_distance(&w[0], &w[2]);
        d[b][1] = mean_distance(&w[1], &w[2]);
        print_message("%s: distance to res %d: res 16 %.3g, res 32 %.3g (%.2fx)\n",
                      b ? "subcell" : "hat", ref_res, d[b][0], d[b][1], d[b][0] / d[b][1]);
        for (int r = 0; r < 3; r++) cb_weights_free(&w[r]);
    }
    assert_true(d[1][0] >= 3 * d[1][1]);
    assert_true(d[1][1] * 3 < d[0][1]); /* and far closer than whole cells */
    free(pts);
    cb_mesh_free(&cage);
}

/* A 3x3x3 block without its top centre and one corner voxel, the grid
 * lines 0..3 mapped to at[0..3]. */
static void notched_block(cb_mesh *m, const double at[4])
{
    char cells[28];
    memset(cells, '#', 27);
    cells[27] = 0;
    cells[1 + 3 * (1 + 3 * 2)] = '.';
    cells[0] = '.';
    assert_int_equal(fx_voxels(m, 3, 3, 3, cells), CB_OK);
    for (size_t i = 0; i < 3 * m->nverts; i++) m->verts[i] = at[(int)m->verts[i]];
}

static void sub_cell_boundary_is_exact_where_the_cage_meets_grid_nodes(void **state)
{
    /* At resolution 16 on [-1, 1] the nodes sit at odd multiples of 1/16:
     * the block's inner faces at +-9/16 lie in node planes and its inner
     * vertices are nodes, so many nodes are exactly on the cage and many
     * grid lines run inside its faces. Same accuracy as the block moved off
     * the nodes, no NaN. */
    (void)state;
    const double on[4] = {-1, -0.5625, 0.5625, 1}, off[4] = {-1, -0.5311, 0.5943, 1};
    double lin[2], dist[2];
    for (int c = 0; c < 2; c++) {
        cb_mesh cage = {0};
        notched_block(&cage, c ? off : on);
        const size_t n = 400;
        double *pts = inside_points(&cage, n, 0.0, 41);
        cb_weights w, ref;
        cb_harmonic_options o = {.resolution = 16, .boundary = CB_BOUNDARY_SUBCELL};
        cb_error e;
        assert_int_equal(cb_bind_harmonic(&cage, pts, n, &o, &w, NULL, &e), CB_OK);
        o.resolution = 48;
        assert_int_equal(cb_bind_harmonic(&cage, pts, n, &o, &ref, NULL, &e), CB_OK);
        for (size_t i = 0; i < n * w.ncols; i++) assert_true(isfinite(w.w[i]));
        double pou;
        identities(&w, &cage, pts, &pou, &lin[c]);
        dist[c] = mean_distance(&w, &ref);
        print_message("%s nodes: linear precision %.3g, distance to res 48 %.3g\n",
                      c ? "off" : "on", lin[c], dist[c]);
        assert_true(pou < 1e-12);
        assert_true(lin[c] < 1e-4);
        cb_weights_free(&w);
        cb_weights_free(&ref);
        free(pts);
        cb_mesh_free(&cage);
    }
    assert_true(dist[0] < 2 * dist[1]);
}

static void quad_faces_take_their_own_mean_value_interpolant_not_a_triangulation(void **state)
{
    /* A cube of 6 quads, mirrored x -> -x: the mirror swaps the diagonals a
     * triangulation picks, not the quads. With the polygons' own values the
     * weights are mirror-symmetric up to the solver; with the triangles
     * they are not. */
    (void)state;
    static const char obj[] = "v -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\n"
                              "v -1 -1 1\nv 1 -1 1\nv 1 1 1\nv -1 1 1\n"
                              "f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 "
                              "8\n";
    cb_mesh quads = {0};
    cb_error e;
    assert_int_equal(
        cb_mesh_read_memory(obj, sizeof obj - 1, CB_FMT_OBJ, "cube.obj", NULL, &quads, &e),
        CB_OK);
    assert_int_equal(quads.nfaces, 6);
    cb_mesh tris = {
        .nverts = quads.nverts, .verts = quads.verts, .ntris = quads.ntris, .tris = quads.tris};
    int mirror[8];
    for (int k = 0; k < 8; k++)
        for (int j = 0; j < 8; j++)
            if (quads.verts[3 * j] == -quads.verts[3 * k] &&
                quads.verts[3 * j + 1] == quads.verts[3 * k + 1] &&
                quads.verts[3 * j + 2] == quads.verts[3 * k + 2])
                mirror[k] = j;
    const size_t n = 100;
    double *pts = inside_points(&quads, 2 * n, 0.0, 51);
    for (size_t i = 0; i < n; i++) { /* second half: the mirror images */
        memcpy(pts + 3 * (n + i), pts + 3 * i, 3 * sizeof *pts);
        pts[3 * (n + i)] = -pts[3 * i];
    }
    double asym[2];
    for (int c = 0; c < 2; c++) {
        cb_harmonic_options o = {
            .resolution = 16, .tolerance = 1e-7, .boundary = CB_BOUNDARY_SUBCELL};
        cb_weights w;
        assert_int_equal(cb_bind_harmonic(c ? &tris : &quads, pts, 2 * n, &o, &w, NULL, &e),
                         CB_OK);
        double pou, lin;
        identities(&w, &quads, pts, &pou, &lin);
        assert_true(lin < 3e-5); /* planar quads: still linearly precise */
        asym[c] = 0;
        for (size_t i = 0; i < n; i++)
            for (int k = 0; k < 8; k++)
                asym[c] = fmax(asym[c], fabs(w.w[i * 8 + (size_t)k] -
                                             w.w[(n + i) * 8 + (size_t)mirror[k]]));
        cb_weights_free(&w);
    }
    print_message("mirror asymmetry: quads %.3g, triangles %.3g\n", asym[0], asym[1]);
    assert_true(asym[0] < 1e-4);
    assert_true(asym[1] > 10 * asym[0]);
    free(pts);
    cb_mesh_free(&quads);
}

static void points_outside_the_cage_get_nearest_hat_values(void **state)
{
    cb_mesh cage = {0};
    assert_int_equal(fx_cube(&cage, 0, 1), CB_OK);
    /* outside, nearest cage point (1, 0.5, 0.25) on face x = 1 */
    double p[6] = {1.5, 0.5, 0.25, 0.5, 0.5, 0.5};
    cb_harmonic_options o = {.resolution = 16};
    cb_weights w;
    cb_harmonic_report r;
    cb_error e;
    assert_int_equal(cb_bind_harmonic(&cage, p, 2, &o, &w, &r, &e), CB_OK);
    assert_int_equal(r.outside_points, 1);
    double q[3] = {0, 0, 0}, s = 0;
    for (size_t k = 0; k < 8; k++) {
        s += w.w[k];
        if (w.w[k] != 0) assert_true(cage.verts[3 * k] == 1); /* face x = 1 only */
        for (int a = 0; a < 3; a++) q[a] += w.w[k] * cage.verts[3 * k + (size_t)a];
    }
    assert_true(fabs(s - 1) < 1e-12);
    assert_true(fabs(q[0] - 1) < 1e-12 && fabs(q[1] - 0.5) < 1e-12 &&
                fabs(q[2] - 0.25) < 1e-12);
    cb_weights_free(&w);
    cb_mesh_free(&cage);
}

static void bad_arguments_are_refused_with_clear_errors(void **state)
{
    cb_mesh cage = {0};
    assert_int_equal(fx_cube(&cage, 0, 1), CB_OK);
    double p[3] = {0.5, 0.5, 0.5};
    cb_weights w;
    cb_harmonic_report r;
    cb_error e;
    cb_harmonic_options o = {.resolution = 8};
    assert_int_equal(cb_bind_harmonic(&cage, p, 1, &o, &w, &r, &e), CB_ERR_INVALID);
    assert_non_null(strstr(e.message, "resolution 8 out of range"));
    assert_null(w.w);
    o.resolution = 300;
    assert_int_equal(cb_bind_harmonic(&cage, p, 1, &o, &w, &r, &e), CB_ERR_INVALID);

    cb_harmonic_options m = {.resolution = 64, .max_memory = 1 << 20};
    assert_int_equal(cb_bind_harmonic(&cage, p, 1, &m, &w, &r, &e), CB_ERR_LIMIT);
    assert_non_null(strstr(e.message, "68x68x68"));
    assert_int_equal(r.nx, 68);
    assert_true(r.memory_bytes > (1u << 20));
    assert_null(w.w);

    /* a cube with one triangle missing is not closed */
    cage.ntris = 11;
    assert_int_equal(cb_bind_harmonic(&cage, p, 1, NULL, &w, &r, &e), CB_ERR_CAGE);
    assert_non_null(strstr(e.message, "not closed"));
    cb_mesh_free(&cage);

    /* a slab thinner than a cell has no interior cell */
    assert_int_equal(fx_cube(&cage, 0, 1), CB_OK);
    for (size_t i = 0; i < cage.nverts; i++)
        if (cage.verts[3 * i + 2] > 0.5) cage.verts[3 * i + 2] = 0.01;
    double q[3] = {0.5, 0.5, 0.005};
    cb_harmonic_options s = {.resolution = 16};
    assert_int_equal(cb_bind_harmonic(&cage, q, 1, &s, &w, &r, &e), CB_ERR_INVALID);
    assert_non_null(strstr(e.message, "no interior grid cell"));
    cb_mesh_free(&cage);
}

/* Red-black Gauss-Seidel updates of one colour are independent and the
 * other steps write disjoint rows, so splitting the CPU solve over threads
 * changes nothing but the order of the residual-norm sums. */
static void cpu_threads_give_the_weights_of_one_thread(void **state)
{
    cb_mesh cage = {0};
    assert_int_equal(fx_star_cage(&cage, 1, 3), CB_OK);
    const size_t n = 100;
    double *pts = inside_points(&cage, n, 0.02, 5);
    cb_weights w[2];
    cb_harmonic_report r[2];
    cb_error e;
    for (int t = 0; t < 2; t++) {
        cb_harmonic_options o = {.resolution = 32, .threads = t ? 3 : 1};
        assert_int_equal(cb_bind_harmonic(&cage, pts, n, &o, &w[t], &r[t], &e), CB_OK);
        assert_int_equal(r[t].threads, t ? 3 : 1);
    }
    assert_int_equal(r[0].iterations, r[1].iterations);
    for (size_t i = 0; i < n * w[0].ncols; i++) assert_true(fabs(w[0].w[i] - w[1].w[i]) < 1e-6);
    for (int t = 0; t < 2; t++) cb_weights_free(&w[t]);
    cb_harmonic_options bad = {.threads = -1};
    cb_weights wb;
    assert_int_equal(cb_bind_harmonic(&cage, pts, n, &bad, &wb, NULL, &e), CB_ERR_INVALID);
    assert_non_null(strstr(e.message, "threads -1"));
    assert_null(wb.w);
    free(pts);
    cb_mesh_free(&cage);
}

/* The device solver runs the same V-cycle (and plain Jacobi) with fp32 grid
 * values; only the order of float sums differs, so the weights agree far
 * below the discretization error. Skipped where no OpenCL device exists. */
static void opencl_solver_agrees_with_the_cpu_solver(void **state)
{
    cb_cl_engine *eng = NULL;
    cb_error e = {0};
    if (cb_cl_engine_create(NULL, &eng, &e) != CB_OK) {
        fprintf(stderr, "no OpenCL engine (%s): skipped\n", e.message);
        skip();
    }
    cb_mesh cage = {0};
    assert_int_equal(fx_star_cage(&cage, 1, 3), CB_OK);
    const size_t n = 200;
    double *pts = inside_points(&cage, n, 0.02, 21);
    /* multigrid with hat values, Jacobi with linear ones, multigrid and
     * Jacobi on the sub-cell boundary's own diagonal */
    for (int s = 0; s < 4; s++) {
        cb_harmonic_solver sv = s & 1 ? CB_SOLVER_JACOBI : CB_SOLVER_MULTIGRID;
        cb_harmonic_options o = {.resolution = 32,
                                 .solver = sv,
                                 .boundary = s < 2 ? (cb_harmonic_boundary)s
                                                   : CB_BOUNDARY_SUBCELL};
        cb_weights wc, wd;
        cb_harmonic_report rc, rd;
        assert_int_equal(cb_bind_harmonic(&cage, pts, n, &o, &wc, &rc, &e), CB_OK);
        o.cl_engine = eng;
        cb_result r = cb_bind_harmonic(&cage, pts, n, &o, &wd, &rd, &e);
        if (r != CB_OK) fprintf(stderr, "device bind: %s\n", e.message);
        assert_int_equal(r, CB_OK);
        assert_int_equal(rc.on_device, 0);
        assert_int_equal(rd.on_device, 1);
        assert_true(rd.residual <= 1e-6);
        assert_int_equal(rd.levels, rc.levels);
        /* same iteration within one step (float rounding near the stop) */
        assert_true(abs(rd.iterations - rc.iterations) <= 1);
        double dmax = 0;
        for (size_t i = 0; i < n * wc.ncols; i++) dmax = fmax(dmax, fabs(wd.w[i] - wc.w[i]));
        printf("%s%s: CPU %d, device %d iterations, max weight difference %.2e\n",
               s & 1 ? "Jacobi" : "multigrid", s < 2 ? "" : " (sub-cell)", rc.iterations,
               rd.iterations, dmax);
        assert_true(dmax < 1e-4);
        cb_weights_free(&wc);
        cb_weights_free(&wd);
    }
    /* CG has no device version: refused, not silently run on the CPU */
    cb_harmonic_options g = {.resolution = 32, .solver = CB_SOLVER_CG, .cl_engine = eng};
    cb_weights wg;
    assert_int_equal(cb_bind_harmonic(&cage, pts, n, &g, &wg, NULL, &e), CB_ERR_UNSUPPORTED);
    assert_non_null(strstr(e.message, "CPU only"));
    assert_null(wg.w);
    free(pts);
    cb_mesh_free(&cage);
    cb_cl_engine_free(eng);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(cube_cells_are_classified_exactly),
        cmocka_unit_test(the_memory_bound_before_classification_covers_the_estimate),
        cmocka_unit_test(box_cages_of_any_size_bind_at_any_resolution),
        cmocka_unit_test(
            cube_weights_have_partition_of_unity_and_linear_precision_that_improves_with_resolution),
        cmocka_unit_test(u_cage_weights_are_nonnegative_and_local_unlike_mvc),
        cmocka_unit_test(solvers_agree_and_the_thesis_criterion_stops_too_early),
        cmocka_unit_test(linear_boundary_values_give_linear_precision_to_solver_tolerance),
        cmocka_unit_test(exact_correction_restores_both_identities),
        cmocka_unit_test(the_default_binding_reproduces_the_rest_pose_to_round_off),
        cmocka_unit_test(sub_cell_boundary_reproduces_linear_functions_at_any_resolution),
        cmocka_unit_test(sub_cell_boundary_converges_at_second_order_on_an_icosahedron),
        cmocka_unit_test(sub_cell_boundary_is_exact_where_the_cage_meets_grid_nodes),
        cmocka_unit_test(quad_faces_take_their_own_mean_value_interpolant_not_a_triangulation),
        cmocka_unit_test(points_outside_the_cage_get_nearest_hat_values),
        cmocka_unit_test(bad_arguments_are_refused_with_clear_errors),
        cmocka_unit_test(cpu_threads_give_the_weights_of_one_thread),
        cmocka_unit_test(opencl_solver_agrees_with_the_cpu_solver),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}

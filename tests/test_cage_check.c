/* Cage validation: exact counts on hand-checkable cages and defects. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#include <jansson.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fixtures.h"
#include "geom/predicates.h"

/* dst = a followed by b (b's indices shifted); dst must not own memory. */
static void concat(cb_mesh *dst, const cb_mesh *a, const cb_mesh *b)
{
    assert_int_equal(cb_mesh_alloc(dst, a->nverts + b->nverts, a->ntris + b->ntris), CB_OK);
    memcpy(dst->verts, a->verts, 3 * a->nverts * sizeof(double));
    memcpy(dst->verts + 3 * a->nverts, b->verts, 3 * b->nverts * sizeof(double));
    memcpy(dst->tris, a->tris, 3 * a->ntris * sizeof(uint32_t));
    for (size_t i = 0; i < 3 * b->ntris; i++)
        dst->tris[3 * a->ntris + i] = b->tris[i] + (uint32_t)a->nverts;
}

static void translate(cb_mesh *m, double dx, double dy, double dz)
{
    for (size_t v = 0; v < m->nverts; v++) {
        m->verts[3 * v] += dx;
        m->verts[3 * v + 1] += dy;
        m->verts[3 * v + 2] += dz;
    }
}

/* A mesh from literal arrays. */
static void make_mesh(cb_mesh *m, const double *v, size_t nv, const uint32_t *t, size_t nt)
{
    assert_int_equal(cb_mesh_alloc(m, nv, nt), CB_OK);
    memcpy(m->verts, v, 3 * nv * sizeof *v);
    memcpy(m->tris, t, 3 * nt * sizeof *t);
}

static cb_result check(cb_mesh *m, cb_cage_report *rep, cb_error *err)
{
    memset(err, 0, sizeof *err);
    return cb_cage_check(m, NULL, rep, err);
}

static void assert_good(cb_mesh *m, double volume, long genus, size_t components)
{
    cb_cage_report rep;
    cb_error err;
    assert_int_equal(check(m, &rep, &err), CB_OK);
    assert_true(rep.ok);
    assert_string_equal(rep.reason, "");
    assert_int_equal(rep.nverts, m->nverts);
    assert_int_equal(rep.ntris, m->ntris);
    assert_int_equal(rep.nedges, 3 * m->ntris / 2);
    assert_true(rep.closed && rep.edge_manifold && rep.vertex_manifold && rep.oriented);
    assert_int_equal(rep.boundary_edges + rep.nonmanifold_edges + rep.misoriented_edges, 0);
    assert_int_equal(rep.nonmanifold_vertices, 0);
    assert_int_equal(rep.degenerate_tris + rep.duplicate_verts + rep.unused_verts, 0);
    assert_int_equal(rep.self_intersections, 0);
    assert_false(rep.inverted || rep.flipped);
    assert_int_equal(rep.components, components);
    assert_int_equal(rep.genus, genus);
    assert_int_equal(rep.euler, (long)(2 * components) - 2 * genus);
    assert_true(rep.volume > 0);
    if (volume > 0) assert_true(fabs(rep.volume - volume) < 1e-12 * volume);
}

static void fixture_cages_are_valid_genus_zero_with_their_volume(void **state)
{
    cb_mesh m;
    assert_int_equal(fx_tetra(&m), CB_OK);
    assert_good(&m, 1.0 / 6.0, 0, 1);
    cb_mesh_free(&m);
    assert_int_equal(fx_cube(&m, -1, 1), CB_OK);
    assert_good(&m, 8.0, 0, 1);
    cb_mesh_free(&m);
    assert_int_equal(fx_lshape(&m), CB_OK);
    assert_good(&m, 5.0, 0, 1);
    cb_mesh_free(&m);
    assert_int_equal(fx_ushape(&m), CB_OK);
    assert_good(&m, 7.0, 0, 1);
    cb_mesh_free(&m);
    assert_int_equal(fx_star_cage(&m, 2, 7), CB_OK);
    assert_good(&m, 0, 0, 1);
    cb_mesh_free(&m);
    assert_int_equal(fx_icosphere(&m, 4, 1.0), CB_OK);
    assert_int_equal(m.ntris, 5120);
    assert_good(&m, 0, 0, 1);
    cb_mesh_free(&m);
}

static void voxel_ring_has_genus_one(void **state)
{
    cb_mesh m;
    assert_int_equal(fx_voxels(&m, 3, 3, 1, "####.####"), CB_OK);
    assert_good(&m, 8.0, 1, 1);
    cb_mesh_free(&m);
}

static void two_disjoint_cubes_are_a_valid_two_component_cage(void **state)
{
    cb_mesh a, b, m;
    assert_int_equal(fx_cube(&a, 0, 1), CB_OK);
    assert_int_equal(fx_cube(&b, 2, 3), CB_OK);
    concat(&m, &a, &b);
    assert_good(&m, 2.0, 0, 2);
    cb_mesh_free(&a), cb_mesh_free(&b), cb_mesh_free(&m);
}

static void cube_missing_a_triangle_has_three_boundary_edges(void **state)
{
    cb_mesh m;
    cb_cage_report rep;
    cb_error err;
    assert_int_equal(fx_cube(&m, -1, 1), CB_OK);
    m.ntris = 11; /* drop the last triangle (its memory stays owned) */
    assert_int_equal(check(&m, &rep, &err), CB_ERR_CAGE);
    assert_false(rep.ok || rep.closed);
    assert_int_equal(rep.boundary_edges, 3);
    assert_int_equal(rep.nedges, 18);
    assert_true(rep.edge_manifold && rep.vertex_manifold && rep.oriented);
    assert_int_equal(rep.genus, -1);
    assert_false(rep.inverted);
    assert_int_equal(err.code, CB_ERR_CAGE);
    assert_non_null(strstr(rep.reason, "cage is not closed: 3 boundary edges (first: "
                                       "vertices "));
    assert_string_equal(err.message, rep.reason);
    cb_mesh_free(&m);
}

static void inverted_cube_is_flipped_and_accepted(void **state)
{
    cb_mesh m, orig;
    cb_cage_report rep;
    cb_error err;
    assert_int_equal(fx_cube(&m, -1, 1), CB_OK);
    for (size_t t = 0; t < m.ntris; t++) {
        uint32_t x = m.tris[3 * t];
        m.tris[3 * t] = m.tris[3 * t + 1], m.tris[3 * t + 1] = x;
    }
    assert_int_equal(cb_mesh_copy(&orig, &m), CB_OK);

    cb_check_options opt = {.no_fix_orientation = 1};
    assert_int_equal(cb_cage_check(&m, &opt, &rep, &err), CB_ERR_CAGE);
    assert_true(rep.inverted);
    assert_false(rep.flipped || rep.ok);
    assert_true(fabs(rep.volume + 8.0) < 1e-12);
    assert_non_null(strstr(rep.reason, "inverted"));
    assert_memory_equal(m.tris, orig.tris, 36 * sizeof(uint32_t));

    assert_int_equal(check(&m, &rep, &err), CB_OK);
    assert_true(rep.ok && rep.inverted && rep.flipped);
    assert_true(fabs(rep.volume - 8.0) < 1e-12);
    /* Flipped in place: a second check sees an outward cage. */
    assert_int_equal(check(&m, &rep, &err), CB_OK);
    assert_false(rep.inverted || rep.flipped);
    assert_true(fabs(rep.volume - 8.0) < 1e-12);
    cb_mesh_free(&m), cb_mesh_free(&orig);
}

static void one_flipped_triangle_gives_three_misoriented_edges(void **state)
{
    cb_mesh m;
    cb_cage_report rep;
    cb_error err;
    assert_int_equal(fx_cube(&m, -1, 1), CB_OK);
    uint32_t x = m.tris[4];
    m.tris[4] = m.tris[5], m.tris[5] = x;
    assert_int_equal(check(&m, &rep, &err), CB_ERR_CAGE);
    assert_true(rep.closed && rep.edge_manifold && rep.vertex_manifold);
    assert_false(rep.oriented || rep.inverted || rep.flipped);
    assert_int_equal(rep.misoriented_edges, 3);
    assert_int_equal(rep.genus, -1);
    assert_non_null(strstr(rep.reason, "cage is not consistently oriented: 3 edges"));
    cb_mesh_free(&m);
}

static void cubes_sharing_one_corner_make_a_nonmanifold_vertex(void **state)
{
    cb_mesh a, b, m;
    cb_cage_report rep;
    cb_error err;
    assert_int_equal(fx_cube(&a, 0, 1), CB_OK);
    assert_int_equal(fx_cube(&b, 1, 2), CB_OK);
    concat(&m, &a, &b);
    /* Weld b's corner (1,1,1) onto a's. */
    uint32_t ca = UINT32_MAX, cbv = UINT32_MAX;
    for (uint32_t v = 0; v < 16; v++) {
        const double *p = m.verts + 3 * v;
        if (p[0] == 1 && p[1] == 1 && p[2] == 1) {
            if (v < 8)
                ca = v;
            else
                cbv = v;
        }
    }
    assert_true(ca < 8 && cbv < 16);
    for (size_t i = 0; i < 3 * m.ntris; i++)
        if (m.tris[i] == cbv) m.tris[i] = ca;
    assert_int_equal(check(&m, &rep, &err), CB_ERR_CAGE);
    assert_int_equal(rep.nonmanifold_vertices, 1);
    assert_true(rep.closed && rep.edge_manifold && rep.oriented);
    assert_false(rep.vertex_manifold);
    assert_int_equal(rep.unused_verts, 1);
    assert_int_equal(rep.components, 2);
    /* Touching only at the shared vertex is not an intersection. */
    assert_int_equal(rep.self_intersections, 0);
    assert_int_equal(rep.genus, -1);
    char want[128];
    snprintf(want, sizeof want,
             "cage is not vertex-manifold: 1 vertices join separate fans of triangles (first: "
             "vertex %u; 0-based)",
             (unsigned)ca);
    assert_string_equal(rep.reason, want);
    cb_mesh_free(&a), cb_mesh_free(&b), cb_mesh_free(&m);
}

static void three_triangles_on_one_edge_make_a_nonmanifold_edge(void **state)
{
    /* The tetrahedron with a fin (0, 1, 4) on its edge 0-1. */
    static const double v[] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0.5, -1, -1};
    static const uint32_t t[] = {0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3, 0, 1, 4};
    cb_mesh m;
    cb_cage_report rep;
    cb_error err;
    make_mesh(&m, v, 5, t, 5);
    assert_int_equal(check(&m, &rep, &err), CB_ERR_CAGE);
    assert_int_equal(rep.nonmanifold_edges, 1);
    assert_int_equal(rep.boundary_edges, 2);
    assert_int_equal(rep.nedges, 8);
    assert_false(rep.edge_manifold || rep.closed);
    assert_int_equal(rep.components, 1);
    assert_string_equal(rep.reason,
                        "cage is not edge-manifold: 1 edges in more than two triangles "
                        "(first: vertices 0-1, in 3 triangles; 0-based)");
    cb_mesh_free(&m);
}

/* Tetrahedron A plus a narrow tetrahedron B whose apex is at `apex` and whose
 * base lies far out along `dir`: B pierces exactly one face of A when its apex
 * is inside A, and touches it when the apex is on that face. */
static size_t tetra_and_spike(const double apex[3], const double dir[3], cb_cage_report *rep)
{
    cb_mesh a, b, m;
    cb_error err;
    assert_int_equal(fx_tetra(&a), CB_OK);
    assert_int_equal(fx_tetra(&b), CB_OK);
    /* b: apex, then a small base triangle at apex + dir, offset sideways. */
    double s[3][3] = {{0.05, 0, 0}, {0, 0.05, 0}, {0, 0, 0.05}};
    for (int k = 0; k < 3; k++) b.verts[k] = apex[k];
    for (int j = 0; j < 3; j++)
        for (int k = 0; k < 3; k++) b.verts[3 * (j + 1) + k] = apex[k] + dir[k] + s[j][k];
    /* Orient b outward whichever way dir points. */
    double vol = 0;
    for (size_t t = 0; t < b.ntris; t++) {
        const double *p = b.verts + 3 * b.tris[3 * t], *q = b.verts + 3 * b.tris[3 * t + 1],
                     *r = b.verts + 3 * b.tris[3 * t + 2];
        vol += p[0] * (q[1] * r[2] - q[2] * r[1]) - p[1] * (q[0] * r[2] - q[2] * r[0]) +
               p[2] * (q[0] * r[1] - q[1] * r[0]);
    }
    if (vol < 0)
        for (size_t t = 0; t < b.ntris; t++) {
            uint32_t x = b.tris[3 * t];
            b.tris[3 * t] = b.tris[3 * t + 1], b.tris[3 * t + 1] = x;
        }
    concat(&m, &a, &b);
    memset(&err, 0, sizeof err);
    cb_result r = cb_cage_check(&m, NULL, rep, &err);
    assert_int_equal(r, rep->self_intersections ? CB_ERR_CAGE : CB_OK);
    cb_mesh_free(&a), cb_mesh_free(&b), cb_mesh_free(&m);
    return rep->self_intersections;
}

static void spike_through_a_face_intersects_exactly_three_pairs(void **state)
{
    cb_cage_report rep;
    const double down[3] = {0, 0, -1};
    assert_int_equal(tetra_and_spike((double[3]){0.2, 0.2, 0.2}, down, &rep), 3);
    assert_false(rep.ok);
    assert_int_equal(rep.components, 2);
    assert_non_null(strstr(rep.reason, "cage self-intersects: 3 intersecting triangle pairs"));
    /* Apex exactly on the face z = 0: touching counts. */
    assert_int_equal(tetra_and_spike((double[3]){0.2, 0.2, 0.0}, down, &rep), 3);
    /* 1e-12 below the face: apart, a valid two-shell cage. */
    assert_int_equal(tetra_and_spike((double[3]){0.2, 0.2, -1e-12}, down, &rep), 0);
    assert_true(rep.ok);
    assert_int_equal(tetra_and_spike((double[3]){0.2, 0.2, 1e-12}, down, &rep), 3);
}

static void vertex_near_a_slanted_face_is_decided_exactly(void **state)
{
    /* The face x + y + z = 1 of the tetrahedron. 1/3 rounds down, so
     * (t, t, t) with t = 1/3 is inside A by ~1e-17: intersecting. */
    cb_cage_report rep;
    const double out[3] = {1, 1, 1};
    double t = 1.0 / 3.0;
    assert_true(3 * (long double)t < 1.0L);
    assert_int_equal(tetra_and_spike((double[3]){t, t, t}, out, &rep), 3);
    double e = 1e-12 / 3.0; /* 1e-12 off the face along each axis */
    assert_int_equal(tetra_and_spike((double[3]){t + e, t + e, t + e}, out, &rep), 0);
    assert_true(rep.ok);
    assert_int_equal(tetra_and_spike((double[3]){t - e, t - e, t - e}, out, &rep), 3);
    /* The smallest step above the face: nextafter(t) puts the sum above 1. */
    double u = nextafter(t, 1.0);
    assert_int_equal(tetra_and_spike((double[3]){u, u, u}, out, &rep), 0);
}

static void interpenetrating_cubes_are_refused(void **state)
{
    cb_mesh a, b, m;
    cb_cage_report rep;
    cb_error err;
    assert_int_equal(fx_cube(&a, 0, 2), CB_OK);
    assert_int_equal(fx_cube(&b, 1, 3), CB_OK);
    concat(&m, &a, &b);
    assert_int_equal(check(&m, &rep, &err), CB_ERR_CAGE);
    assert_true(rep.self_intersections > 0);
    assert_true(rep.closed && rep.edge_manifold && rep.vertex_manifold && rep.oriented);
    assert_int_equal(rep.components, 2);
    assert_non_null(strstr(err.message, "cage self-intersects"));
    cb_mesh_free(&b), cb_mesh_free(&m);

    /* Coplanar overlap only: b shifted along x by half, faces at y, z = 0, 2
     * coincide in part with a's. Every contact is coplanar or along edges. */
    assert_int_equal(fx_cube(&b, 0, 2), CB_OK);
    translate(&b, 1, 0, 0);
    concat(&m, &a, &b);
    assert_int_equal(check(&m, &rep, &err), CB_ERR_CAGE);
    assert_true(rep.self_intersections > 0);
    cb_mesh_free(&a), cb_mesh_free(&b), cb_mesh_free(&m);
}

static void coplanar_triangles_sharing_a_vertex_intersect_only_when_wedges_overlap(void **state)
{
    /* Fragments in z = 0 around vertex 0, open surfaces: only the count matters. */
    static const double v[] = {0, 0, 0, 2, 0, 0, 0, 2, 0, 1, 1, 0, -1, 2, 0, -2, -1, 0};
    static const uint32_t overlap[] = {0, 1, 2, 0, 3, 4}; /* wedges share a sector */
    static const uint32_t apart[] = {0, 1, 2, 0, 4, 5};   /* wedges touch at 0 only */
    static const uint32_t ray[] = {0, 1, 3, 0, 3, 2};     /* share edge 0-3, side by side */
    static const uint32_t folded[] = {0, 1, 2, 0, 3, 1};  /* share edge 0-1, folded flat */
    cb_mesh m;
    cb_cage_report rep;
    cb_error err;
    make_mesh(&m, v, 6, overlap, 2);
    check(&m, &rep, &err);
    assert_int_equal(rep.self_intersections, 1);
    cb_mesh_free(&m);
    make_mesh(&m, v, 6, apart, 2);
    check(&m, &rep, &err);
    assert_int_equal(rep.self_intersections, 0);
    cb_mesh_free(&m);
    make_mesh(&m, v, 6, ray, 2);
    check(&m, &rep, &err);
    assert_int_equal(rep.self_intersections, 0);
    cb_mesh_free(&m);
    make_mesh(&m, v, 6, folded, 2);
    check(&m, &rep, &err);
    assert_int_equal(rep.self_intersections, 1);
    /* A flat fold keeps the orientation consistent: edge 0-1 is used once
     * each way, so only the intersection test can see it. */
    assert_int_equal(rep.misoriented_edges, 0);
    cb_mesh_free(&m);
}

static void triangles_sharing_a_vertex_meet_elsewhere_across_planes(void **state)
{
    /* (0,1,2) in z = 0 and (0,3,4) standing up through it, apart from vertex 0. */
    static const double v[] = {0,  0, 0, 2, 0,  0,  0, 2,  0,  1, 1,
                               -1, 1, 1, 1, -1, -1, 1, -1, -1, -1};
    static const uint32_t through[] = {0, 1, 2, 0, 3, 4};
    static const uint32_t outside[] = {0, 1, 2, 0, 5, 6}; /* stands up on the far side */
    cb_mesh m;
    cb_cage_report rep;
    cb_error err;
    make_mesh(&m, v, 7, through, 2);
    check(&m, &rep, &err);
    assert_int_equal(rep.self_intersections, 1);
    cb_mesh_free(&m);
    make_mesh(&m, v, 7, outside, 2);
    check(&m, &rep, &err);
    assert_int_equal(rep.self_intersections, 0);
    cb_mesh_free(&m);
}

static void degenerate_triangles_are_counted_and_refused(void **state)
{
    /* Tetrahedron with m = (0.5,0,0) splitting edge 0-1 of face (0,1,3), closed
     * by the zero-area triangle (0,1,m). */
    static const double v[] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0.5, 0, 0};
    static const uint32_t t[] = {0, 2, 1, 0, 4, 3, 4, 1, 3, 0, 3, 2, 1, 2, 3, 0, 1, 4};
    cb_mesh m;
    cb_cage_report rep;
    cb_error err;
    make_mesh(&m, v, 5, t, 6);
    assert_int_equal(check(&m, &rep, &err), CB_ERR_CAGE);
    assert_true(rep.closed && rep.oriented && rep.edge_manifold && rep.vertex_manifold);
    assert_int_equal(rep.degenerate_tris, 1);
    assert_true(fabs(rep.volume - 1.0 / 6.0) < 1e-15);
    assert_string_equal(rep.reason, "cage has 1 degenerate triangles (first: triangle 5, "
                                    "vertices 0 1 4; 0-based)");
    cb_mesh_free(&m);

    /* Repeated indices. */
    assert_int_equal(fx_cube(&m, 0, 1), CB_OK);
    m.tris[33] = m.tris[34];
    assert_int_equal(check(&m, &rep, &err), CB_ERR_CAGE);
    assert_true(rep.degenerate_tris >= 1);
    assert_false(rep.ok);
    cb_mesh_free(&m);
}

static void unused_and_duplicate_vertices_are_reported_not_refused(void **state)
{
    static const double v[] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 0, 5, 5, 5};
    static const uint32_t t[] = {0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3};
    cb_mesh m;
    cb_cage_report rep;
    cb_error err;
    make_mesh(&m, v, 6, t, 4);
    assert_int_equal(check(&m, &rep, &err), CB_OK);
    assert_true(rep.ok);
    assert_int_equal(rep.unused_verts, 2);
    assert_int_equal(rep.duplicate_verts, 1);
    assert_int_equal(rep.euler, 2);
    assert_int_equal(rep.genus, 0);
    cb_mesh_free(&m);
}

static void nan_coordinate_and_empty_cage_are_refused(void **state)
{
    cb_mesh m;
    cb_cage_report rep;
    cb_error err;
    assert_int_equal(fx_tetra(&m), CB_OK);
    m.verts[7] = NAN;
    assert_int_equal(check(&m, &rep, &err), CB_ERR_CAGE);
    assert_string_equal(rep.reason, "vertex 2 has a non-finite coordinate (0-based)");
    assert_string_equal(err.message, rep.reason);
    m.verts[7] = INFINITY;
    assert_int_equal(check(&m, &rep, &err), CB_ERR_CAGE);
    m.ntris = 0;
    m.verts[7] = 1;
    assert_int_equal(check(&m, &rep, &err), CB_ERR_CAGE);
    assert_string_equal(rep.reason, "cage has no triangles");
    m.ntris = 4;
    m.tris[5] = 9;
    assert_int_equal(check(&m, &rep, &err), CB_ERR_RANGE);
    assert_string_equal(err.message, "triangle 1 has vertex index 9 out of range (4 vertices)");
    cb_mesh_free(&m);
}

/* A unit cube of quads whose corner (1, 1, 1) is raised by lift. */
static void lifted_cube(double lift, cb_mesh *m)
{
    char text[512];
    snprintf(text, sizeof text,
             "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 %.17g\nv 0 1 1\n"
             "f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 3 4 8 7\nf 1 5 8 4\nf 2 3 7 6\n",
             1 + lift);
    cb_error err;
    assert_int_equal(
        cb_mesh_read_memory(text, strlen(text), CB_FMT_OBJ, "lift.obj", NULL, m, &err), CB_OK);
}

static void quads_report_their_distance_from_planar(void **state)
{
    (void)state;
    cb_check_options opt = {.numbering = CB_FMT_OBJ};
    cb_cage_report rep;
    cb_error err;
    cb_mesh m;
    /* Only the top quad (face 2, 1-based) bends; the sides stay in x = 1 and
     * y = 1. Its normal is the cross of the diagonals, (-l, -l, 2), every
     * corner l / 2 / |n| from the plane, over the diagonal sqrt(2 + l^2). */
    const double lifts[3] = {0, 0.2, 0.4};
    for (int i = 0; i < 3; i++) {
        double l = lifts[i];
        lifted_cube(l, &m);
        assert_int_equal(cb_cage_check(&m, &opt, &rep, &err), CB_OK);
        assert_int_equal(rep.quads, 6);
        double want = l / 2 / sqrt(4 + 2 * l * l) / sqrt(2 + l * l);
        assert_true(fabs(rep.quad_planarity_max - want) < 1e-12);
        if (l > 0) assert_int_equal(rep.quad_planarity_face, 2);
        /* 0.035 for 0.2, 0.065 for 0.4: only the second is strongly bent. */
        assert_int_equal(rep.nonplanar_quads, want > CB_QUAD_NONPLANAR_REL);
        assert_int_equal(rep.nonplanar_quads, l > 0.3);
        char *s = cb_cage_report_json(&rep);
        json_t *o = json_loads(s, 0, NULL);
        assert_true(fabs(json_real_value(json_object_get(o, "quad_planarity_max")) - want) <
                    1e-15);
        assert_int_equal(json_integer_value(json_object_get(o, "nonplanar_quads")), l > 0.3);
        json_decref(o);
        free(s);
        cb_mesh_free(&m);
    }
}

static void report_json_has_every_field(void **state)
{
    cb_mesh m;
    cb_cage_report rep;
    cb_error err;
    assert_int_equal(fx_cube(&m, -1, 1), CB_OK);
    assert_int_equal(check(&m, &rep, &err), CB_OK);
    char *s = cb_cage_report_json(&rep);
    assert_non_null(s);
    json_error_t jerr;
    json_t *o = json_loads(s, 0, &jerr);
    assert_non_null(o);
    assert_int_equal(json_integer_value(json_object_get(o, "vertices")), 8);
    assert_int_equal(json_integer_value(json_object_get(o, "triangles")), 12);
    assert_int_equal(json_integer_value(json_object_get(o, "edges")), 18);
    assert_true(json_is_true(json_object_get(o, "closed")));
    assert_true(json_is_true(json_object_get(o, "ok")));
    assert_true(json_is_false(json_object_get(o, "flipped")));
    assert_true(fabs(json_real_value(json_object_get(o, "volume")) - 8.0) < 1e-12);
    assert_int_equal(json_integer_value(json_object_get(o, "genus")), 0);
    assert_string_equal(json_string_value(json_object_get(o, "reason")), "");
    static const char *keys[] = {"boundary_edges",       "nonmanifold_edges",
                                 "nonmanifold_vertices", "edge_manifold",
                                 "vertex_manifold",      "oriented",
                                 "misoriented_edges",    "inverted",
                                 "degenerate_tris",      "duplicate_verts",
                                 "unused_verts",         "self_intersections",
                                 "components",           "euler"};
    for (size_t i = 0; i < sizeof keys / sizeof keys[0]; i++)
        assert_non_null(json_object_get(o, keys[i]));
    assert_int_equal(json_integer_value(json_object_get(o, "quads")), 0);
    assert_int_equal(json_object_size(o), 24);
    assert_null(json_object_get(o, "inside"));
    json_decref(o);
    free(s);

    rep.has_points = 1, rep.inside = 5, rep.outside = 2, rep.on = 1;
    rep.ok = 0;
    snprintf(rep.reason, sizeof rep.reason, "why \"not\"");
    s = cb_cage_report_json(&rep);
    o = json_loads(s, 0, &jerr);
    assert_non_null(o);
    assert_int_equal(json_integer_value(json_object_get(o, "inside")), 5);
    assert_int_equal(json_integer_value(json_object_get(o, "outside")), 2);
    assert_int_equal(json_integer_value(json_object_get(o, "on")), 1);
    assert_true(json_is_false(json_object_get(o, "ok")));
    assert_string_equal(json_string_value(json_object_get(o, "reason")), "why \"not\"");
    json_decref(o);
    free(s);
    cb_mesh_free(&m);
}

static void orient3d_is_exact_on_nearly_coplanar_points(void **state)
{
    const double a[3] = {0, 0, 0}, b[3] = {1, 0, 0}, c[3] = {0, 1, 0};
    double d[3] = {0.3, 0.3, 0x1p-1070};
    assert_int_equal(cbi_orient3d(a, b, c, d), -1); /* above the ccw plane */
    d[2] = -0x1p-1070;
    assert_int_equal(cbi_orient3d(a, b, c, d), 1);
    d[2] = 0;
    assert_int_equal(cbi_orient3d(a, b, c, d), 0);
    /* Kettner et al., "Classroom examples of robustness problems": with
     * u = 2^-53, 0.5 + u - 24 rounds to -23.5, so a naive determinant is 0;
     * the exact one is 12u > 0 (2D: -12u). */
    const double u = 0x1p-53;
    const double p[3] = {0.5 + u, 0.5, 0}, q[3] = {12, 12, 0}, r[3] = {24, 24, 0},
                 top[3] = {24, 24, 1};
    assert_int_equal(cbi_orient3d(p, q, r, top), 1);
    assert_int_equal(cbi_orient3d(q, p, r, top), -1);
    assert_int_equal(cbi_orient2d(p, q, r), -1);
    assert_int_equal(cbi_orient2d(q, p, r), 1);
    const double p0[2] = {0.5, 0.5};
    assert_int_equal(cbi_orient2d(p0, q, r), 0);
    /* Even permutations keep the sign, odd ones flip it, on near-coplanar
     * random configurations. */
    fx_rng g;
    fx_rng_seed(&g, 42);
    for (int it = 0; it < 2000; it++) {
        double P[4][3];
        for (int j = 0; j < 3; j++)
            for (int k = 0; k < 3; k++) P[j][k] = 2 * fx_uniform(&g) - 1;
        double s = fx_uniform(&g), t = fx_uniform(&g);
        for (int k = 0; k < 3; k++)
            P[3][k] = P[0][k] + s * (P[1][k] - P[0][k]) + t * (P[2][k] - P[0][k]);
        int o0 = cbi_orient3d(P[0], P[1], P[2], P[3]);
        assert_int_equal(cbi_orient3d(P[1], P[2], P[0], P[3]), o0);
        assert_int_equal(cbi_orient3d(P[1], P[0], P[2], P[3]), -o0);
        assert_int_equal(cbi_orient3d(P[3], P[1], P[2], P[0]), -o0);
        assert_int_equal(cbi_orient3d(P[1], P[0], P[3], P[2]), o0);
    }
}

/* An OBJ cage's reason counts vertices and faces from 1, as the file does,
 * and says so; faces are the quads as read, not their triangles. */
static void obj_numbering_counts_vertices_and_faces_from_one(void **state)
{
    /* The unit cube of quads with its last face (vertices 4 1 5 8) missing,
     * and a degenerate face 3 (two corners at one point). */
    const char *open_cube = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\n"
                            "v 0 1 1\nf 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\n";
    cb_mesh m;
    cb_cage_report rep;
    cb_error err;
    assert_int_equal(
        cb_mesh_read_memory(open_cube, strlen(open_cube), CB_FMT_OBJ, "c.obj", NULL, &m, &err),
        CB_OK);
    cb_check_options obj = {.numbering = CB_FMT_OBJ}, ply = {.numbering = CB_FMT_PLY};
    assert_int_equal(cb_cage_check(&m, &obj, &rep, &err), CB_ERR_CAGE);
    char first[2][16];
    const char *p = strstr(rep.reason, "(first: vertices ");
    assert_non_null(p);
    unsigned a1, b1, a0, b0;
    assert_int_equal(sscanf(p, "(first: vertices %u-%u", &a1, &b1), 2);
    assert_non_null(strstr(rep.reason, "; 1-based, as in the OBJ file)"));
    /* The open edges are those of the missing face: vertices 1 4 5 8. */
    snprintf(first[0], sizeof first[0], "%u", a1);
    snprintf(first[1], sizeof first[1], "%u", b1);
    assert_true(strchr("1458", first[0][0]) && strchr("1458", first[1][0]));
    assert_int_equal(cb_cage_check(&m, &ply, &rep, &err), CB_ERR_CAGE);
    p = strstr(rep.reason, "(first: vertices ");
    assert_int_equal(sscanf(p, "(first: vertices %u-%u", &a0, &b0), 2);
    assert_true(a1 == a0 + 1 && b1 == b0 + 1);
    assert_non_null(strstr(rep.reason, "; 0-based, as in the PLY file)"));
    cb_mesh_free(&m);

    const char *flat = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\n"
                       "v 0 1 1\nf 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\n"
                       "f 4 1 5 8\n";
    assert_int_equal(
        cb_mesh_read_memory(flat, strlen(flat), CB_FMT_OBJ, "c.obj", NULL, &m, &err), CB_OK);
    m.verts[3 * 7 + 0] = 0, m.verts[3 * 7 + 1] = 0, m.verts[3 * 7 + 2] = 1; /* 8 onto 5 */
    assert_int_equal(cb_cage_check(&m, &obj, &rep, &err), CB_ERR_CAGE);
    assert_non_null(strstr(rep.reason, "degenerate triangles (first: face "));
    assert_non_null(strstr(rep.reason, "; 1-based, as in the OBJ file)"));
    unsigned f;
    assert_int_equal(sscanf(strstr(rep.reason, "first: face "), "first: face %u", &f), 1);
    assert_true(f == 2 || f == 5 || f == 6); /* the faces through vertices 5 and 8 */
    cb_mesh_free(&m);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(fixture_cages_are_valid_genus_zero_with_their_volume),
        cmocka_unit_test(voxel_ring_has_genus_one),
        cmocka_unit_test(two_disjoint_cubes_are_a_valid_two_component_cage),
        cmocka_unit_test(cube_missing_a_triangle_has_three_boundary_edges),
        cmocka_unit_test(inverted_cube_is_flipped_and_accepted),
        cmocka_unit_test(one_flipped_triangle_gives_three_misoriented_edges),
        cmocka_unit_test(cubes_sharing_one_corner_make_a_nonmanifold_vertex),
        cmocka_unit_test(three_triangles_on_one_edge_make_a_nonmanifold_edge),
        cmocka_unit_test(spike_through_a_face_intersects_exactly_three_pairs),
        cmocka_unit_test(vertex_near_a_slanted_face_is_decided_exactly),
        cmocka_unit_test(interpenetrating_cubes_are_refused),
        cmocka_unit_test(
            coplanar_triangles_sharing_a_vertex_intersect_only_when_wedges_overlap),
        cmocka_unit_test(triangles_sharing_a_vertex_meet_elsewhere_across_planes),
        cmocka_unit_test(degenerate_triangles_are_counted_and_refused),
        cmocka_unit_test(unused_and_duplicate_vertices_are_reported_not_refused),
        cmocka_unit_test(nan_coordinate_and_empty_cage_are_refused),
        cmocka_unit_test(quads_report_their_distance_from_planar),
        cmocka_unit_test(report_json_has_every_field),
        cmocka_unit_test(obj_numbering_counts_vertices_and_faces_from_one),
        cmocka_unit_test(orient3d_is_exact_on_nearly_coplanar_points),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}

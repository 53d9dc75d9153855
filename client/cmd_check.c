#include "cli.h"

#include <stdlib.h>

static void print_report(const char *path, const cb_cage_report *r)
{
    printf("cage %s: %zu vertices, %zu triangles, %zu edges\n", path, r->nverts, r->ntris,
           r->nedges);
    printf("  closed           %s (%zu boundary edges)\n", r->closed ? "yes" : "no",
           r->boundary_edges);
    printf("  edge-manifold    %s (%zu non-manifold edges)\n", r->edge_manifold ? "yes" : "no",
           r->nonmanifold_edges);
    printf("  vertex-manifold  %s (%zu non-manifold vertices)\n",
           r->vertex_manifold ? "yes" : "no", r->nonmanifold_vertices);
    printf("  oriented         %s (%zu misoriented edges)\n", r->oriented ? "yes" : "no",
           r->misoriented_edges);
    printf("  volume           %.9g%s\n", r->volume,
           r->flipped    ? " (input was inverted: flipped)"
           : r->inverted ? " (inverted)"
                         : "");
    printf("  degenerate       %zu triangles\n", r->degenerate_tris);
    printf("  duplicate        %zu vertices\n", r->duplicate_verts);
    printf("  unused           %zu vertices\n", r->unused_verts);
    printf("  self-intersect   %zu triangle pairs\n", r->self_intersections);
    printf("  components       %zu\n", r->components);
    if (r->genus >= 0)
        printf("  genus            %ld (Euler characteristic %ld)\n", r->genus, r->euler);
    else
        printf("  genus            n/a (Euler characteristic %ld)\n", r->euler);
    if (r->quads)
        printf("  quads            %zu (least planar: face %zu, %.3g of its size; %zu above "
               "%g)\n",
               r->quads, r->quad_planarity_face, r->quad_planarity_max, r->nonplanar_quads,
               CB_QUAD_NONPLANAR_REL);
    if (r->has_points)
        printf("  model vertices   %zu inside, %zu outside, %zu on the cage\n", r->inside,
               r->outside, r->on);
    printf("  verdict          %s%s%s\n", r->ok ? "ok" : "refused", r->ok ? "" : ": ",
           r->ok ? "" : r->reason);
}

int cmd_check(int argc, char **argv)
{
    const char *mesh_path = NULL;
    int json = 0;
    cli_opt opts[] = {
        {"--mesh", NULL, 1, &mesh_path, NULL},
        {"--json", NULL, 0, NULL, &json},
        {NULL, NULL, 0, NULL, NULL},
    };
    cli_args a;
    int rc = cli_parse(argc, argv, opts, &a);
    if (rc) return rc;
    if (a.npos != 1) return cli_usage_error("check needs exactly one CAGE file");

    cb_error err = {0};
    cb_mesh cage = {0}, mesh = {0};
    cb_cage_report rep = {0};
    cb_result r = cb_mesh_read_file(a.pos[0], CB_FMT_AUTO, cli_read_cage(), &cage, &err);
    if (r) return cli_report_error(&err, r);
    /* Numbers in the reason as the file counts them (1-based for OBJ). */
    cb_check_options copt = {.numbering = cb_format_from_path(a.pos[0])};
    cb_result verdict = cb_cage_check(&cage, &copt, &rep, &err);
    if (verdict != CB_OK && verdict != CB_ERR_CAGE) {
        cb_mesh_free(&cage);
        return cli_report_error(&err, verdict);
    }
    if (mesh_path && verdict == CB_OK) {
        r = cb_mesh_read_file(mesh_path, CB_FMT_AUTO, cli_read_model(), &mesh, &err);
        if (r) {
            cb_mesh_free(&cage);
            return cli_report_error(&err, r);
        }
        size_t counts[3] = {0, 0, 0};
        r = cb_classify_points(&cage, mesh.verts, mesh.nverts, 1e-9, NULL, counts, &err);
        if (r) {
            cb_mesh_free(&cage);
            cb_mesh_free(&mesh);
            return cli_report_error(&err, r);
        }
        rep.has_points = 1;
        rep.inside = counts[CB_INSIDE];
        rep.outside = counts[CB_OUTSIDE];
        rep.on = counts[CB_ON];
    }
    if (json)
        rc = cli_print_json(cb_cage_report_json(&rep));
    else
        print_report(a.pos[0], &rep);
    if (!rc && rep.nonplanar_quads)
        fprintf(stderr,
                "cagebind: %s: warning: %zu of %zu quads are strongly non-planar (face %zu: "
                "%.3g of its size, above %g); triangle methods depend on the diagonal there, "
                "qmvc does not\n",
                a.pos[0], rep.nonplanar_quads, rep.quads, rep.quad_planarity_face,
                rep.quad_planarity_max, CB_QUAD_NONPLANAR_REL);
    if (!rc && verdict == CB_ERR_CAGE) {
        fprintf(stderr, "cagebind: %s: cage refused: %s\n", a.pos[0], rep.reason);
        rc = 2;
    }
    cb_mesh_free(&cage);
    cb_mesh_free(&mesh);
    return rc;
}

/* A mesh before and after deformation, compared as in thesis ch. 5
 * (docs/REFERENCES.md). */
#include "cli.h"

#include <jansson.h>
#include <math.h>
#include <stdlib.h>

#define NBINS 16
#define GAUSS_LO (-0.5)
#define GAUSS_HI 0.5

typedef struct side {
    const char *path;
    cb_mesh mesh;
    cb_measures m;
    cb_histogram hg, hd;
    cli_measure_stats st;
} side;

static double mean_abs(const double *v, size_t n)
{
    double s = 0;
    for (size_t i = 0; i < n; i++) s += fabs(v[i]);
    return n ? s / (double)n : 0.0;
}

static double mean(const double *v, size_t n)
{
    double s = 0;
    for (size_t i = 0; i < n; i++) s += v[i];
    return n ? s / (double)n : 0.0;
}

void cli_measure_stats_of(const cb_measures *m, cli_measure_stats *st)
{
    st->gauss_abs_mean = mean_abs(m->gauss, m->nverts);
    st->dihedral_cos_mean = mean(m->dihedral_cos, m->nedges);
}

void cli_measure_compare(const cb_mesh *a, const cb_measures *ma, const cb_mesh *b,
                         const cb_measures *mb, cli_measure_change *c)
{
    int same = a->nverts == b->nverts && a->ntris == b->ntris;
    for (size_t i = 0; same && i < 3 * a->ntris; i++) same = a->tris[i] == b->tris[i];
    c->same = same;
    c->area_ratio = ma->area != 0 ? mb->area / ma->area : NAN;
    c->volume_ratio = ma->volume != 0 ? mb->volume / ma->volume : NAN;
    c->gauss_mean = c->gauss_max = c->dihedral_cos_mean = c->dihedral_cos_max = 0;
    if (!same) return;
    for (size_t i = 0; i < ma->nverts; i++) {
        double d = fabs(mb->gauss[i] - ma->gauss[i]);
        c->gauss_mean += d;
        if (d > c->gauss_max) c->gauss_max = d;
    }
    if (ma->nverts) c->gauss_mean /= (double)ma->nverts;
    for (size_t i = 0; i < ma->nedges && i < mb->nedges; i++) {
        double d = fabs(mb->dihedral_cos[i] - ma->dihedral_cos[i]);
        c->dihedral_cos_mean += d;
        if (d > c->dihedral_cos_max) c->dihedral_cos_max = d;
    }
    if (ma->nedges) c->dihedral_cos_mean /= (double)ma->nedges;
}

static json_t *hist_json(const cb_histogram *h)
{
    json_t *c = json_array();
    for (size_t i = 0; i < h->nbins; i++)
        json_array_append_new(c, json_integer((json_int_t)h->counts[i]));
    return json_pack("{s:f,s:f,s:o}", "lo", h->lo, "hi", h->hi, "counts", c);
}

static json_t *side_json(const side *s)
{
    return json_pack("{s:s,s:I,s:I,s:f,s:f,s:f,s:f,s:o,s:o}", "path", s->path, "vertices",
                     (json_int_t)s->mesh.nverts, "triangles", (json_int_t)s->mesh.ntris, "area",
                     s->m.area, "volume", s->m.volume, "gauss_abs_mean", s->st.gauss_abs_mean,
                     "dihedral_cos_mean", s->st.dihedral_cos_mean, "gauss_histogram",
                     hist_json(&s->hg), "dihedral_cos_histogram", hist_json(&s->hd));
}

int cmd_measure(int argc, char **argv)
{
    int json = 0;
    cli_opt opts[] = {{"--json", NULL, 0, NULL, &json}, {NULL, NULL, 0, NULL, NULL}};
    cli_args a;
    int rc = cli_parse(argc, argv, opts, &a);
    if (rc) return rc;
    if (a.npos != 2) return cli_usage_error("measure needs two meshes A and B");
    side s[2] = {{0}, {0}};
    cb_error err = {0};
    cb_result r = CB_OK;
    for (int k = 0; k < 2 && !r; k++) {
        s[k].path = a.pos[k];
        r = cb_mesh_read_file(a.pos[k], CB_FMT_AUTO, cli_read_model(), &s[k].mesh, &err);
        if (!r) r = cb_measure(&s[k].mesh, &s[k].m, &err);
        if (!r)
            r = cb_histogram_make(s[k].m.gauss, s[k].m.nverts, GAUSS_LO, GAUSS_HI, NBINS,
                                  &s[k].hg);
        if (!r)
            r = cb_histogram_make(s[k].m.dihedral_cos, s[k].m.nedges, -1.0, 1.0, NBINS,
                                  &s[k].hd);
        if (!r) cli_measure_stats_of(&s[k].m, &s[k].st);
    }
    if (r) {
        rc = cli_report_error(&err, r);
        goto done;
    }
    cli_measure_change c;
    cli_measure_compare(&s[0].mesh, &s[0].m, &s[1].mesh, &s[1].m, &c);
    int same = c.same;
    double area_ratio = c.area_ratio, vol_ratio = c.volume_ratio;
    double dg_mean = c.gauss_mean, dg_max = c.gauss_max, dd_mean = c.dihedral_cos_mean,
           dd_max = c.dihedral_cos_max;
    if (json) {
        json_t *o = json_pack("{s:o,s:o,s:b,s:f,s:f}", "a", side_json(&s[0]), "b",
                              side_json(&s[1]), "same_connectivity", same, "area_ratio",
                              area_ratio, "volume_ratio", vol_ratio);
        if (o && same) {
            json_object_set_new(o, "gauss_change",
                                json_pack("{s:f,s:f}", "mean", dg_mean, "max", dg_max));
            json_object_set_new(o, "dihedral_cos_change",
                                json_pack("{s:f,s:f}", "mean", dd_mean, "max", dd_max));
        }
        rc = cli_print_json(o ? json_dumps(o, JSON_INDENT(2) | JSON_REAL_PRECISION(12)) : NULL);
        json_decref(o);
        goto done;
    }
    printf("%-26s %18s %18s %12s\n", "", "A", "B", "B/A");
    printf("%-26s %18zu %18zu\n", "vertices", s[0].mesh.nverts, s[1].mesh.nverts);
    printf("%-26s %18zu %18zu\n", "triangles", s[0].mesh.ntris, s[1].mesh.ntris);
    printf("%-26s %18.9g %18.9g %12.6f\n", "surface area", s[0].m.area, s[1].m.area,
           area_ratio);
    printf("%-26s %18.9g %18.9g %12.6f\n", "volume", s[0].m.volume, s[1].m.volume, vol_ratio);
    printf("%-26s %18.6g %18.6g\n", "mean |Gaussian curvature|", s[0].st.gauss_abs_mean,
           s[1].st.gauss_abs_mean);
    printf("%-26s %18.6g %18.6g\n", "mean dihedral cosine", s[0].st.dihedral_cos_mean,
           s[1].st.dihedral_cos_mean);
    if (same) {
        printf("%-26s mean %.6g, max %.6g\n", "Gaussian curvature change", dg_mean, dg_max);
        printf("%-26s mean %.6g, max %.6g\n", "dihedral cosine change", dd_mean, dd_max);
    } else {
        printf("(different connectivity: per-element changes not computed)\n");
    }
    printf("\nGaussian curvature (angle defect, rad)   dihedral cosine\n");
    printf("%-17s %8s %8s   %-13s %8s %8s\n", "bin", "A", "B", "bin", "A", "B");
    for (int b = 0; b < NBINS; b++) {
        double g0 = GAUSS_LO + (GAUSS_HI - GAUSS_LO) * b / NBINS,
               g1 = g0 + (GAUSS_HI - GAUSS_LO) / NBINS;
        double d0 = -1.0 + 2.0 * b / NBINS, d1 = d0 + 2.0 / NBINS;
        printf("[%6.3f,%6.3f) %8zu %8zu   [%5.2f,%5.2f) %8zu %8zu\n", g0, g1, s[0].hg.counts[b],
               s[1].hg.counts[b], d0, d1, s[0].hd.counts[b], s[1].hd.counts[b]);
    }
done:
    for (int k = 0; k < 2; k++) {
        cb_histogram_free(&s[k].hg);
        cb_histogram_free(&s[k].hd);
        cb_measures_free(&s[k].m);
        cb_mesh_free(&s[k].mesh);
    }
    return rc;
}

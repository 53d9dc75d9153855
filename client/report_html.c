/* The report as one HTML page with nothing outside it: inline CSS, inline
 * SVG, no script, and a Content-Security-Policy that forbids any fetch.
 * Every number a table shows is in its cell's data-v attribute too, with
 * 17 significant digits, under the name `cagebind measure --json` or the
 * sidecar's quality gives it (data-k). Colours: docs/REFERENCES.md: Okabe &
 * Ito 2008, for colour-blind readers. */
#include "report.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

static const char *const palette[REPORT_MAX_RUNS] = {
    "#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000", "#F0E442",
};
#define REST_COLOUR "#777777"
#define REST_FILL "#9a9a9a"

/* Triangles drawn per view, at most: three views per run stay a few MB. */
#define VIEW_TRI_CAP 2000
#define VIEW_PX 240
#define NBINS 24

/* ---------------------------------------------------------------------- */
/* Text                                                                     */

static void esc(FILE *f, const char *s)
{
    for (; *s; s++) switch (*s) {
        case '&': fputs("&amp;", f); break;
        case '<': fputs("&lt;", f); break;
        case '>': fputs("&gt;", f); break;
        case '"': fputs("&quot;", f); break;
        case '\'': fputs("&#39;", f); break;
        default: fputc(*s, f);
        }
}

static void label(FILE *f, const report_run *r, size_t k)
{
    fprintf(f, "#%zu %s", k + 1, cb_method_name(r->method));
}

/* A table cell: shown with %.6g, data-v with every digit. */
static void td(FILE *f, const char *key, double v)
{
    if (isnan(v)) {
        fprintf(f, "<td data-k=\"%s\" data-v=\"nan\">n/a</td>", key);
        return;
    }
    fprintf(f, "<td data-k=\"%s\" data-v=\"%.17g\">%.6g</td>", key, v, v);
}

static void td_percent(FILE *f, const char *key, double share)
{
    fprintf(f, "<td data-k=\"%s\" data-v=\"%.17g\">%.4g&#8239;%%</td>", key, share,
            100.0 * share);
}

static void td_count(FILE *f, const char *key, size_t v)
{
    fprintf(f, "<td data-k=\"%s\" data-v=\"%zu\">%zu</td>", key, v, v);
}

/* ---------------------------------------------------------------------- */
/* Axes                                                                     */

static double nice_step(double span, int target)
{
    double raw = span / target;
    double p = pow(10.0, floor(log10(raw)));
    double m = raw / p;
    return (m < 1.5 ? 1.0 : m < 3.0 ? 2.0 : m < 7.0 ? 5.0 : 10.0) * p;
}

static int step_decimals(double step)
{
    return step >= 1.0 ? 0 : (int)ceil(-log10(step) - 1e-9);
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* The range shared by every histogram of one measure: the 0.5th to the
 * 99.5th percentile of all values pooled (NaN left out), widened when it
 * is a point. Returns CB_ERR_NOMEM or CB_OK. */
static cb_result shared_range(const double *const *sets, const size_t *ns, size_t nsets,
                              double *lo, double *hi)
{
    size_t total = 0, n = 0;
    for (size_t s = 0; s < nsets; s++) total += ns[s];
    double *v = malloc(total * sizeof *v + 1);
    if (!v) return CB_ERR_NOMEM;
    for (size_t s = 0; s < nsets; s++)
        for (size_t i = 0; i < ns[s]; i++)
            if (!isnan(sets[s][i])) v[n++] = sets[s][i];
    *lo = 0;
    *hi = 0;
    if (n) {
        qsort(v, n, sizeof *v, cmp_double);
        *lo = v[(size_t)floor(0.005 * (double)(n - 1))];
        *hi = v[(size_t)ceil(0.995 * (double)(n - 1))];
    }
    free(v);
    if (!isfinite(*lo) || !isfinite(*hi)) *lo = *hi = 0;
    if (*hi - *lo <= 1e-9 * fmax(1.0, fabs(*hi))) {
        double d = fmax(0.05 * fabs(*hi), 1e-3);
        *lo -= d;
        *hi += d;
    }
    return CB_OK;
}

typedef struct series {
    const char *colour;
    int dashed;
    int run; /* -1: the rest pose */
    const size_t *counts;
    char label[48];
} series;

#define PLOT_W 820
#define PLOT_H 330
#define PX0 72.0
#define PX1 600.0
#define PY0 16.0
#define PY1 270.0

/* One histogram figure: a step line per series over the shared range, axes
 * with ticks, the legend on the right. */
static void svg_histogram(FILE *f, const char *key, const char *xlabel, const char *ylabel,
                          double lo, double hi, const series *s, size_t ns)
{
    size_t ymax = 1;
    for (size_t k = 0; k < ns; k++)
        for (size_t b = 0; b < NBINS; b++)
            if (s[k].counts[b] > ymax) ymax = s[k].counts[b];
    double ystep = fmax(1.0, round(nice_step((double)ymax, 5)));
    double ytop = ceil((double)ymax / ystep) * ystep;
    double xs = (PX1 - PX0) / (hi - lo), ysc = (PY1 - PY0) / ytop;
    fprintf(f,
            "<svg class=\"plot\" viewBox=\"0 0 %d %d\" width=\"%d\" height=\"%d\" "
            "role=\"img\" data-hist=\"%s\" data-lo=\"%.17g\" data-hi=\"%.17g\" "
            "data-bins=\"%d\"><title>histogram of %s</title>\n",
            PLOT_W, PLOT_H, PLOT_W, PLOT_H, key, lo, hi, NBINS, xlabel);
    /* y grid and ticks */
    for (double t = 0; t <= ytop + 0.5 * ystep; t += ystep) {
        double y = PY1 - t * ysc;
        fprintf(f,
                "<line class=\"grid\" x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\"/>"
                "<text class=\"tick\" x=\"%.1f\" y=\"%.1f\" text-anchor=\"end\">%.0f</text>\n",
                PX0, y, PX1, y, PX0 - 6, y + 4, t);
    }
    /* x ticks */
    double xstep = nice_step(hi - lo, 6);
    int dec = step_decimals(xstep);
    for (double t = ceil(lo / xstep) * xstep; t <= hi + 1e-9 * xstep; t += xstep) {
        double x = PX0 + (t - lo) * xs, tv = fabs(t) < 1e-9 * xstep ? 0.0 : t;
        fprintf(f,
                "<line class=\"axis\" x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\"/>"
                "<text class=\"tick\" x=\"%.1f\" y=\"%.1f\" "
                "text-anchor=\"middle\">%.*f</text>\n",
                x, PY1, x, PY1 + 5, x, PY1 + 18, dec, tv);
    }
    fprintf(f,
            "<line class=\"axis\" x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\"/>"
            "<line class=\"axis\" x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" y2=\"%.1f\"/>\n",
            PX0, PY1, PX1, PY1, PX0, PY0, PX0, PY1);
    fprintf(f, "<text class=\"label\" x=\"%.1f\" y=\"%d\" text-anchor=\"middle\">",
            0.5 * (PX0 + PX1), PLOT_H - 12);
    esc(f, xlabel);
    fprintf(f,
            "</text><text class=\"label\" transform=\"translate(18 %.1f) rotate(-90)\" "
            "text-anchor=\"middle\">",
            0.5 * (PY0 + PY1));
    esc(f, ylabel);
    fputs("</text>\n", f);
    double bw = (PX1 - PX0) / NBINS;
    for (size_t k = 0; k < ns; k++) {
        fprintf(f, "<path class=\"series\" stroke=\"%s\"%s data-run=\"%d\" data-counts=\"",
                s[k].colour, s[k].dashed ? " stroke-dasharray=\"7 4\"" : "", s[k].run);
        for (size_t b = 0; b < NBINS; b++) fprintf(f, "%s%zu", b ? " " : "", s[k].counts[b]);
        fprintf(f, "\" d=\"M%.1f %.1f", PX0, PY1);
        for (size_t b = 0; b < NBINS; b++) {
            double y = PY1 - (double)s[k].counts[b] * ysc;
            fprintf(f, "L%.1f %.1fL%.1f %.1f", PX0 + (double)b * bw, y,
                    PX0 + (double)(b + 1) * bw, y);
        }
        fprintf(f, "L%.1f %.1f\"/>\n", PX1, PY1);
        double ly = PY0 + 8 + 20.0 * (double)k;
        fprintf(f,
                "<line class=\"series\" stroke=\"%s\"%s x1=\"%.1f\" y1=\"%.1f\" x2=\"%.1f\" "
                "y2=\"%.1f\"/><text class=\"legend\" x=\"%.1f\" y=\"%.1f\">",
                s[k].colour, s[k].dashed ? " stroke-dasharray=\"7 4\"" : "", PX1 + 24, ly,
                PX1 + 54, ly, PX1 + 62, ly + 4);
        esc(f, s[k].label);
        fputs("</text>\n", f);
    }
    fputs("</svg>\n", f);
}

/* ---------------------------------------------------------------------- */
/* Views: orthographic, flat-shaded, far triangles first (painter's order) */

typedef struct view {
    int ar, au, at;    /* world axes along screen right, screen up, toward the eye */
    double sr, su, st; /* and their signs */
    const char *name, *desc;
} view;

static const view views[3] = {
    {0, 1, 2, 1, 1, 1, "front", "from +z"},
    {2, 1, 0, -1, 1, 1, "side", "from +x"},
    {0, 2, 1, 1, -1, 1, "top", "from +y"},
};

/* What is drawn of the model: its triangles, or for a big mesh those of a
 * vertex clustering (docs/REFERENCES.md: Rossignac & Borrel 1993) on a g^3 grid over the rest
 * pose; a cluster sits at the mean of its vertices in each pose. */
typedef struct drawing {
    size_t ncl;     /* clusters (vertices drawn) */
    uint32_t *cid;  /* per mesh vertex */
    size_t ntris;   /* triangles drawn */
    uint32_t *tris; /* 3 * ntris cluster indices */
    size_t grid;    /* 0: the mesh as it is */
    double *pos;    /* 3 * ncl scratch */
} drawing;

typedef struct keyed {
    uint64_t key;
    uint32_t v;
} keyed;

static int cmp_keyed(const void *a, const void *b)
{
    const keyed *x = a, *y = b;
    if (x->key != y->key) return x->key < y->key ? -1 : 1;
    return (x->v > y->v) - (x->v < y->v);
}

static int cmp_tri(const void *a, const void *b)
{
    const uint32_t *x = a, *y = b;
    for (int k = 0; k < 3; k++)
        if (x[k] != y[k]) return x[k] < y[k] ? -1 : 1;
    return 0;
}

/* Clusters m on a g^3 grid into d (cid, tris preallocated). */
static void cluster(const cb_mesh *m, size_t g, keyed *keys, drawing *d)
{
    double lo[3], hi[3];
    cb_mesh_bbox(m, lo, hi);
    double ext = fmax(hi[0] - lo[0], fmax(hi[1] - lo[1], hi[2] - lo[2]));
    double cell = ext > 0 ? ext / (double)g : 1.0;
    for (size_t i = 0; i < m->nverts; i++) {
        uint64_t c[3];
        for (int k = 0; k < 3; k++) {
            double q = floor((m->verts[3 * i + k] - lo[k]) / cell);
            c[k] = q < 0 ? 0 : q >= (double)g ? g - 1 : (uint64_t)q;
        }
        keys[i].key = c[0] + g * (c[1] + g * c[2]);
        keys[i].v = (uint32_t)i;
    }
    qsort(keys, m->nverts, sizeof *keys, cmp_keyed);
    d->ncl = 0;
    for (size_t i = 0; i < m->nverts; i++) {
        if (i && keys[i].key != keys[i - 1].key) d->ncl++;
        d->cid[keys[i].v] = (uint32_t)d->ncl;
    }
    if (m->nverts) d->ncl++;
    size_t nt = 0;
    for (size_t t = 0; t < m->ntris; t++) {
        uint32_t a = d->cid[m->tris[3 * t]], b = d->cid[m->tris[3 * t + 1]],
                 c = d->cid[m->tris[3 * t + 2]];
        if (a == b || b == c || a == c) continue;
        /* the smallest first, orientation kept */
        uint32_t *o = d->tris + 3 * nt++;
        if (a < b && a < c) {
            o[0] = a, o[1] = b, o[2] = c;
        } else if (b < c) {
            o[0] = b, o[1] = c, o[2] = a;
        } else {
            o[0] = c, o[1] = a, o[2] = b;
        }
    }
    qsort(d->tris, nt, 3 * sizeof *d->tris, cmp_tri);
    size_t u = 0;
    for (size_t t = 0; t < nt; t++)
        if (!u || cmp_tri(d->tris + 3 * t, d->tris + 3 * (u - 1)) != 0) {
            memmove(d->tris + 3 * u, d->tris + 3 * t, 3 * sizeof *d->tris);
            u++;
        }
    d->ntris = u;
}

static void drawing_free(drawing *d)
{
    free(d->cid);
    free(d->tris);
    free(d->pos);
    memset(d, 0, sizeof *d);
}

static cb_result drawing_make(const cb_mesh *m, drawing *d)
{
    memset(d, 0, sizeof *d);
    keyed *keys = NULL;
    d->cid = malloc(m->nverts * sizeof *d->cid + 1);
    d->tris = malloc(3 * m->ntris * sizeof *d->tris + 1);
    d->pos = malloc(3 * m->nverts * sizeof *d->pos + 1);
    if (!d->cid || !d->tris || !d->pos) goto nomem;
    if (m->ntris <= VIEW_TRI_CAP) {
        for (size_t i = 0; i < m->nverts; i++) d->cid[i] = (uint32_t)i;
        memcpy(d->tris, m->tris, 3 * m->ntris * sizeof *d->tris);
        d->ncl = m->nverts;
        d->ntris = m->ntris;
        return CB_OK;
    }
    keys = malloc(m->nverts * sizeof *keys + 1);
    if (!keys) goto nomem;
    /* The finest grid that stays under the cap (bisection on g). */
    size_t lo = 1, hi = 1024;
    while (lo < hi) {
        size_t g = (lo + hi + 1) / 2;
        cluster(m, g, keys, d);
        if (d->ntris <= VIEW_TRI_CAP)
            lo = g;
        else
            hi = g - 1;
    }
    d->grid = lo;
    cluster(m, lo, keys, d);
    free(keys);
    return CB_OK;
nomem:
    free(keys);
    drawing_free(d);
    return CB_ERR_NOMEM;
}

/* The clusters' positions for the model's positions pts. */
static void drawing_place(drawing *d, const double *pts, size_t nverts, size_t *count)
{
    if (!d->grid) {
        memcpy(d->pos, pts, 3 * nverts * sizeof *pts);
        return;
    }
    memset(d->pos, 0, 3 * d->ncl * sizeof *d->pos);
    memset(count, 0, d->ncl * sizeof *count);
    for (size_t i = 0; i < nverts; i++) {
        for (int k = 0; k < 3; k++) d->pos[3 * (size_t)d->cid[i] + k] += pts[3 * i + k];
        count[d->cid[i]]++;
    }
    for (size_t c = 0; c < d->ncl; c++)
        for (int k = 0; k < 3; k++) d->pos[3 * c + k] /= (double)(count[c] ? count[c] : 1);
}

/* One scale and centre for every view of every pose. */
typedef struct frame {
    double c[3];
    double scale; /* px per unit */
} frame;

static void frame_add(double lo[3], double hi[3], const double *p, size_t n)
{
    for (size_t i = 0; i < n; i++)
        for (int k = 0; k < 3; k++) {
            if (p[3 * i + k] < lo[k]) lo[k] = p[3 * i + k];
            if (p[3 * i + k] > hi[k]) hi[k] = p[3 * i + k];
        }
}

typedef struct depth_tri {
    double depth;
    size_t t;
} depth_tri;

static int cmp_depth(const void *a, const void *b)
{
    const depth_tri *x = a, *y = b;
    if (x->depth != y->depth) return x->depth < y->depth ? -1 : 1;
    return (x->t > y->t) - (x->t < y->t);
}

static void hex_rgb(const char *hex, double rgb[3])
{
    unsigned long v = strtoul(hex + 1, NULL, 16);
    rgb[0] = (double)((v >> 16) & 255);
    rgb[1] = (double)((v >> 8) & 255);
    rgb[2] = (double)(v & 255);
}

static void project(const view *v, const frame *fr, const double *p, double *x, double *y)
{
    *x = 0.5 * VIEW_PX + v->sr * (p[v->ar] - fr->c[v->ar]) * fr->scale;
    *y = 0.5 * VIEW_PX - v->su * (p[v->au] - fr->c[v->au]) * fr->scale;
}

static void svg_view(FILE *f, const view *v, const frame *fr, const drawing *d,
                     depth_tri *order, const char *colour, const cb_mesh *cage,
                     const double *cage_pos)
{
    double base[3];
    hex_rgb(colour, base);
    for (int k = 0; k < 3; k++) base[k] += 0.45 * (255.0 - base[k]);
    const double light[3] = {-0.40 / 1.0247, 0.60 / 1.0247,
                             0.70 / 1.0247}; /* unit, view space */
    size_t n = 0;
    for (size_t t = 0; t < d->ntris; t++) {
        const uint32_t *tri = d->tris + 3 * t;
        double z = 0;
        for (int k = 0; k < 3; k++) z += v->st * d->pos[3 * (size_t)tri[k] + v->at];
        order[n].depth = z;
        order[n++].t = t;
    }
    qsort(order, n, sizeof *order, cmp_depth);
    fprintf(f,
            "<svg class=\"view\" viewBox=\"0 0 %d %d\" width=\"%d\" height=\"%d\" role=\"img\" "
            "data-view=\"%s\" data-triangles=\"%zu\"><title>%s view (%s)</title>\n",
            VIEW_PX, VIEW_PX, VIEW_PX, VIEW_PX, v->name, d->ntris, v->name, v->desc);
    for (size_t i = 0; i < n; i++) {
        const uint32_t *tri = d->tris + 3 * order[i].t;
        const double *a = d->pos + 3 * (size_t)tri[0], *b = d->pos + 3 * (size_t)tri[1],
                     *c = d->pos + 3 * (size_t)tri[2];
        double u[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
        double w[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
        double nw[3] = {u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2],
                        u[0] * w[1] - u[1] * w[0]};
        double len = sqrt(nw[0] * nw[0] + nw[1] * nw[1] + nw[2] * nw[2]);
        if (!(len > 0)) continue;
        double nv[3] = {v->sr * nw[v->ar] / len, v->su * nw[v->au] / len,
                        v->st * nw[v->at] / len};
        double lit = 0.3 + 0.7 * fabs(nv[0] * light[0] + nv[1] * light[1] + nv[2] * light[2]);
        unsigned rgb[3];
        for (int k = 0; k < 3; k++) rgb[k] = (unsigned)lround(fmin(255.0, base[k] * lit));
        double x[3], y[3];
        project(v, fr, a, &x[0], &y[0]);
        project(v, fr, b, &x[1], &y[1]);
        project(v, fr, c, &x[2], &y[2]);
        fprintf(f,
                "<polygon points=\"%.1f,%.1f %.1f,%.1f %.1f,%.1f\" fill=\"#%02x%02x%02x\" "
                "stroke=\"#%02x%02x%02x\"/>\n",
                x[0], y[0], x[1], y[1], x[2], y[2], rgb[0], rgb[1], rgb[2], rgb[0], rgb[1],
                rgb[2]);
    }
    fputs("<path class=\"cage\" d=\"", f);
    size_t nf = cb_mesh_face_count(cage);
    for (size_t fc = 0; fc < nf; fc++) {
        const uint32_t *corners;
        size_t nc = cb_mesh_face(cage, fc, &corners, NULL);
        for (size_t k = 0; k <= nc; k++) {
            double x, y;
            project(v, fr, cage_pos + 3 * (size_t)corners[k % nc], &x, &y);
            fprintf(f, "%c%.1f %.1f", k ? 'L' : 'M', x, y);
        }
    }
    fputs("\"/>\n</svg>\n", f);
}

/* ---------------------------------------------------------------------- */
/* The page                                                                 */

static const char css[] =
    "body{font:15px/1.45 system-ui,sans-serif;color:#1a1a1a;background:#fff;margin:2em auto;"
    "max-width:1100px;padding:0 1em}"
    "h1{font-size:1.6em}h2{font-size:1.25em;margin-top:2em;border-bottom:1px solid #ccc}"
    "table{border-collapse:collapse;margin:.6em 0;font-variant-numeric:tabular-nums}"
    "th,td{border:1px solid #bbb;padding:.25em .55em}th{background:#f2f2f2;text-align:left}"
    "td[data-v]{text-align:right;white-space:nowrap}caption{caption-side:top;text-align:left;"
    "font-weight:600;"
    "padding:.3em 0}"
    ".sw{display:inline-block;width:.9em;height:.9em;vertical-align:-.1em;margin-right:.35em;"
    "border:1px solid #555}"
    "figure{margin:1.2em 0}figcaption{font-size:.9em;color:#333;max-width:60em}"
    ".views{display:flex;gap:8px;flex-wrap:wrap}.views div{text-align:center;font-size:.85em}"
    "svg.view{border:1px solid #ddd;background:#fcfcfc;display:block}"
    "svg.view polygon{stroke-width:.4;stroke-linejoin:round}"
    "svg.view .cage{fill:none;stroke:#222;stroke-opacity:.55;stroke-width:.7}"
    "svg.plot{display:block;max-width:100%;height:auto}"
    "svg.plot .axis{stroke:#222;stroke-width:1}svg.plot .grid{stroke:#e3e3e3;stroke-width:1}"
    "svg.plot .series{fill:none;stroke-width:2}"
    "svg.plot text{font:12px system-ui,sans-serif;fill:#222}"
    "svg.plot .label{font-size:13px}"
    "footer{margin-top:3em;font-size:.85em;color:#555}";

static void swatch(FILE *f, const char *colour)
{
    fprintf(f, "<span class=\"sw\" style=\"background:%s\"></span>", colour);
}

static void row_head(FILE *f, const report *r, size_t k)
{
    fprintf(f, "<tr data-run=\"%zu\"><td>", k);
    swatch(f, palette[k]);
    label(f, &r->runs[k], k);
    fputs("</td>", f);
}

static void section_inputs(FILE *f, const report *r)
{
    fputs("<h2 id=\"inputs\">Inputs</h2>\n<table class=\"inputs\">\n<tr><th>model</th><td>", f);
    esc(f, r->mesh_path);
    fprintf(f,
            "</td><td data-k=\"vertices\" data-v=\"%zu\">%zu vertices</td>"
            "<td data-k=\"triangles\" data-v=\"%zu\">%zu triangles</td></tr>\n",
            r->mesh->nverts, r->mesh->nverts, r->mesh->ntris, r->mesh->ntris);
    fputs("<tr><th>cage</th><td>", f);
    esc(f, r->cage_path);
    fprintf(f,
            "</td><td>%zu vertices</td><td>%zu faces</td></tr>\n<tr><th>deformed cage</th><td>",
            r->cage->nverts, cb_mesh_face_count(r->cage));
    esc(f, r->deformed_path);
    fprintf(f,
            "</td><td colspan=\"2\">bounding-box diagonal of the model at rest: "
            "%.6g</td></tr>\n"
            "</table>\n",
            r->diag);
    fputs("<table class=\"runs\"><caption>Weight files (the number and colour of each in the "
          "tables and plots below)</caption>\n<tr><th>run</th><th>file</th><th>method</th>"
          "<th>stored as</th><th>columns</th></tr>\n",
          f);
    for (size_t k = 0; k < r->nruns; k++) {
        const report_run *u = &r->runs[k];
        fprintf(f, "<tr data-run=\"%zu\"><td>", k);
        swatch(f, palette[k]);
        fprintf(f, "#%zu</td><td>", k + 1);
        esc(f, u->path);
        fprintf(f, "</td><td>%s</td><td>%s", cb_method_name(u->method),
                u->dtype == CB_DTYPE_F32 ? "float32" : "float64");
        if (u->sparse) fprintf(f, ", sparse CSR (%zu entries)", u->nnz);
        fprintf(f, "</td><td>%zu</td></tr>\n", u->ncols);
    }
    fputs("</table>\n", f);
}

static void section_quality(FILE *f, const report *r)
{
    fputs("<h2 id=\"quality\">Rest-pose quality</h2>\n<table class=\"quality\">\n<caption>"
          "Table 1. The weights at rest, on the values as stored: partition of unity, linear "
          "precision (reproduction error relative to the model's bounding-box diagonal) and "
          "negativity</caption>\n"
          "<tr><th>run</th><th>max |&#8721;w&#8722;1|</th><th>max error / diag</th>"
          "<th>mean error / diag</th><th>min weight</th><th>negative weights</th>"
          "<th>max negative mass</th><th>points outside the cage</th><th>on the "
          "cage</th></tr>\n",
          f);
    for (size_t k = 0; k < r->nruns; k++) {
        const cb_quality *q = &r->runs[k].q;
        row_head(f, r, k);
        td(f, "pou_max", q->pou_max);
        td(f, "err_max_rel", q->err_max_rel);
        td(f, "err_mean_rel", q->err_mean_rel);
        td(f, "min_weight", q->min_weight);
        td_percent(f, "neg_share", q->neg_share);
        td(f, "neg_mass_max", q->neg_mass_max);
        td_count(f, "outside", q->outside);
        td_count(f, "on", q->on);
        fputs("</tr>\n", f);
    }
    fputs("</table>\n<p>For Green coordinates, partition of unity is of &#966; and the "
          "reproduction is &#8721;&#966;v + &#8721;&#968;n. Negative weights: share of all "
          "entries below zero; negative mass: a point's sum of |negative weights|.</p>\n",
          f);
}

static cb_result section_views(FILE *f, const report *r)
{
    const cb_mesh *m = r->mesh;
    drawing d;
    cb_result rc = drawing_make(m, &d);
    if (rc) return rc;
    depth_tri *order = malloc(d.ntris * sizeof *order + 1);
    size_t *count = malloc(d.ncl * sizeof *count + 1);
    if (!order || !count) {
        rc = CB_ERR_NOMEM;
        goto done;
    }
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    frame_add(lo, hi, m->verts, m->nverts);
    frame_add(lo, hi, r->cage->verts, r->cage->nverts);
    frame_add(lo, hi, r->cage_def, r->cage->nverts);
    for (size_t k = 0; k < r->nruns; k++) frame_add(lo, hi, r->runs[k].pts, m->nverts);
    frame fr;
    double ext = 0;
    for (int k = 0; k < 3; k++) {
        fr.c[k] = isfinite(lo[k]) ? 0.5 * (lo[k] + hi[k]) : 0.0;
        if (isfinite(lo[k]) && hi[k] - lo[k] > ext) ext = hi[k] - lo[k];
    }
    fr.scale = ext > 0 ? (VIEW_PX - 16.0) / ext : 1.0;

    fputs("<h2 id=\"views\">The deformed model</h2>\n", f);
    char drawn[256];
    if (d.grid)
        snprintf(drawn, sizeof drawn,
                 "%zu of the model's %zu triangles are drawn: the mesh is simplified by vertex "
                 "clustering on a %zu&#179; grid to stay under %d per view",
                 d.ntris, m->ntris, d.grid, VIEW_TRI_CAP);
    else
        snprintf(drawn, sizeof drawn, "all %zu triangles are drawn", m->ntris);
    for (size_t k = 0; k <= r->nruns; k++) {
        const report_run *u = k ? &r->runs[k - 1] : NULL;
        drawing_place(&d, u ? u->pts : m->verts, m->nverts, count);
        if (u)
            fprintf(f, "<figure data-run=\"%zu\"><div class=\"views\">\n", k - 1);
        else
            fputs("<figure data-run=\"rest\"><div class=\"views\">\n", f);
        for (int v = 0; v < 3; v++) {
            fprintf(f, "<div>");
            svg_view(f, &views[v], &fr, &d, order, u ? palette[k - 1] : REST_FILL, r->cage,
                     u ? r->cage_def : r->cage->verts);
            fprintf(f, "%s</div>\n", views[v].name);
        }
        fputs("</div><figcaption>", f);
        if (u) {
            swatch(f, palette[k - 1]);
            fprintf(f, "<b>");
            label(f, u, k - 1);
            fprintf(f, "</b> (");
            esc(f, u->path);
            fprintf(f, "), deformed by the deformed cage (grey lines)");
        } else {
            fputs("<b>Rest pose</b>, with the cage (grey lines)", f);
        }
        fprintf(f,
                ": front (from +z), side (from +x) and top (from +y) views, orthographic, at "
                "one scale for every view; flat-shaded triangles in painter's order; "
                "%s.</figcaption>"
                "</figure>\n",
                drawn);
    }
done:
    free(order);
    free(count);
    drawing_free(&d);
    return rc;
}

static double finite_min(const double *v, size_t n)
{
    double m = INFINITY;
    for (size_t i = 0; i < n; i++)
        if (v[i] < m) m = v[i];
    return m;
}

static double finite_max(const double *v, size_t n)
{
    double m = -INFINITY;
    for (size_t i = 0; i < n; i++)
        if (v[i] > m) m = v[i];
    return m;
}

/* Two tables in the manner of the thesis's 5.x: size, then shape. */
static void section_measures(FILE *f, const report *r)
{
    fputs("<h2 id=\"measures\">Surface measures</h2>\n<p>The deformed model against the rest "
          "pose, as <code>cagebind measure</code> computes them (Custodio 2010, ch. 5).</p>\n"
          "<table class=\"measures\">\n<caption>Table 2. Area and volume (signed, by the "
          "divergence theorem), their ratios to the rest pose, and the extreme ratios of a "
          "triangle's area</caption>\n<tr><th>pose</th><th>area</th><th>volume</th>"
          "<th>area ratio</th><th>volume ratio</th><th>min triangle area ratio</th>"
          "<th>max triangle area ratio</th></tr>\n<tr data-run=\"rest\"><td>rest pose</td>",
          f);
    td(f, "a.area", r->rest->area);
    td(f, "a.volume", r->rest->volume);
    fputs("<td></td><td></td><td></td><td></td></tr>\n", f);
    for (size_t k = 0; k < r->nruns; k++) {
        const report_run *u = &r->runs[k];
        row_head(f, r, k);
        td(f, "b.area", u->m.area);
        td(f, "b.volume", u->m.volume);
        td(f, "area_ratio", u->ch.area_ratio);
        td(f, "volume_ratio", u->ch.volume_ratio);
        double lo = finite_min(u->tri_ratio, r->mesh->ntris),
               hi = finite_max(u->tri_ratio, r->mesh->ntris);
        td(f, "tri_area_ratio.min", isfinite(lo) ? lo : NAN);
        td(f, "tri_area_ratio.max", isfinite(hi) ? hi : NAN);
        fputs("</tr>\n", f);
    }
    fputs("</table>\n<table class=\"curvature\">\n<caption>Table 3. Gaussian curvature "
          "K (angle defect at a vertex, rad) and the cosine of the dihedral angle &#952; at an "
          "interior edge (1 = flat): means over the model, and the mean and largest change "
          "of a vertex's or an edge's value from the rest pose</caption>\n"
          "<tr><th>pose</th><th>mean |K| (rad)</th><th>mean |&#916;K| (rad)</th>"
          "<th>max |&#916;K| (rad)</th><th>mean cos &#952;</th><th>mean |&#916;cos &#952;|</th>"
          "<th>max |&#916;cos &#952;|</th></tr>\n<tr data-run=\"rest\"><td>rest pose</td>",
          f);
    td(f, "a.gauss_abs_mean", r->rest_st.gauss_abs_mean);
    fputs("<td></td><td></td>", f);
    td(f, "a.dihedral_cos_mean", r->rest_st.dihedral_cos_mean);
    fputs("<td></td><td></td></tr>\n", f);
    for (size_t k = 0; k < r->nruns; k++) {
        const report_run *u = &r->runs[k];
        row_head(f, r, k);
        td(f, "b.gauss_abs_mean", u->st.gauss_abs_mean);
        td(f, "gauss_change.mean", u->ch.gauss_mean);
        td(f, "gauss_change.max", u->ch.gauss_max);
        td(f, "b.dihedral_cos_mean", u->st.dihedral_cos_mean);
        td(f, "dihedral_cos_change.mean", u->ch.dihedral_cos_mean);
        td(f, "dihedral_cos_change.max", u->ch.dihedral_cos_max);
        fputs("</tr>\n", f);
    }
    fputs("</table>\n", f);
}

static cb_result section_histograms(FILE *f, const report *r)
{
    cb_result rc = CB_OK;
    size_t nr = r->nruns;
    const double *sets[REPORT_MAX_RUNS + 1];
    size_t ns[REPORT_MAX_RUNS + 1];
    cb_histogram h[REPORT_MAX_RUNS + 1];
    series s[REPORT_MAX_RUNS + 1];
    memset(h, 0, sizeof h);
    fputs("<h2 id=\"histograms\">Histograms</h2>\n<p>Every method's histogram of a measure "
          "shares one range: the 0.5th to the 99.5th percentile of the values of every pose "
          "together; values beyond it are counted in the end bins. The rest pose is "
          "dashed.</p>\n",
          f);
    for (int which = 0; which < 3 && !rc; which++) {
        /* 0: Gaussian curvature per vertex, 1: dihedral cosine per interior
         * edge, 2: triangle area ratio (no rest pose: it is 1). */
        size_t first = which == 2 ? 1 : 0, n = 0;
        for (size_t k = first; k <= nr; k++, n++) {
            const report_run *u = k ? &r->runs[k - 1] : NULL;
            const cb_measures *m = u ? &u->m : r->rest;
            sets[n] = which == 0 ? m->gauss : which == 1 ? m->dihedral_cos : u->tri_ratio;
            ns[n] = which == 0 ? m->nverts : which == 1 ? m->nedges : r->mesh->ntris;
            s[n].colour = u ? palette[k - 1] : REST_COLOUR;
            s[n].dashed = !u;
            s[n].run = u ? (int)(k - 1) : -1;
            if (u)
                snprintf(s[n].label, sizeof s[n].label, "#%zu %s", k,
                         cb_method_name(u->method));
            else
                snprintf(s[n].label, sizeof s[n].label, "rest pose");
        }
        double lo, hi;
        rc = shared_range(sets, ns, n, &lo, &hi);
        for (size_t k = 0; k < n && !rc; k++) {
            rc = cb_histogram_make(sets[k], ns[k], lo, hi, NBINS, &h[k]);
            s[k].counts = h[k].counts;
        }
        if (!rc) {
            static const char *const key[3] = {"gauss", "dihedral_cos", "tri_area_ratio"};
            static const char *const xl[3] = {
                "Gaussian curvature: angle defect at a vertex (rad)",
                "cosine of the dihedral angle at an interior edge (1 = flat; unitless)",
                "triangle area, deformed / rest (ratio; unitless)"};
            static const char *const yl[3] = {"vertices (count)", "interior edges (count)",
                                              "triangles (count)"};
            static const char *const cap[3] = {"Gaussian curvature of the model's vertices",
                                               "Dihedral-angle cosines of the model's interior "
                                               "edges",
                                               "Area ratios of the model's triangles"};
            fprintf(f, "<figure>\n");
            svg_histogram(f, key[which], xl[which], yl[which], lo, hi, s, n);
            fprintf(f,
                    "<figcaption>Figure %d. %s, %d bins over [%.6g, "
                    "%.6g].</figcaption></figure>\n",
                    which + 1, cap[which], NBINS, lo, hi);
        }
        for (size_t k = 0; k < n; k++) cb_histogram_free(&h[k]);
    }
    return rc;
}

static void section_differences(FILE *f, const report *r)
{
    fputs("<h2 id=\"differences\">Differences between methods</h2>\n", f);
    if (r->nruns < 2) {
        fputs("<p>One weight file: nothing to compare.</p>\n", f);
        return;
    }
    fputs("<table class=\"differences\">\n<caption>Table 4. Distance between the deformed "
          "models of two runs, per vertex, relative to the bounding-box diagonal of the model "
          "at rest</caption>\n<tr><th>runs</th><th>mean distance / diag</th>"
          "<th>max distance / diag</th><th>max distance</th></tr>\n",
          f);
    size_t nv = r->mesh->nverts;
    for (size_t i = 0; i < r->nruns; i++)
        for (size_t j = i + 1; j < r->nruns; j++) {
            const double *a = r->runs[i].pts, *b = r->runs[j].pts;
            double sum = 0, mx = 0;
            for (size_t v = 0; v < nv; v++) {
                double dx = a[3 * v] - b[3 * v], dy = a[3 * v + 1] - b[3 * v + 1],
                       dz = a[3 * v + 2] - b[3 * v + 2];
                double dd = sqrt(dx * dx + dy * dy + dz * dz);
                sum += dd;
                if (dd > mx) mx = dd;
            }
            double mean = nv ? sum / (double)nv : 0.0;
            double diag = r->diag > 0 ? r->diag : NAN;
            fprintf(f, "<tr data-pair=\"%zu-%zu\"><td>", i, j);
            swatch(f, palette[i]);
            label(f, &r->runs[i], i);
            fputs(" vs ", f);
            swatch(f, palette[j]);
            label(f, &r->runs[j], j);
            fputs("</td>", f);
            td(f, "mean_rel", mean / diag);
            td(f, "max_rel", mx / diag);
            td(f, "max", mx);
            fputs("</tr>\n", f);
        }
    fputs("</table>\n", f);
}

cb_result report_write_html(FILE *f, const report *r)
{
    fputs("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
          "<meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; "
          "style-src 'unsafe-inline'\">\n<meta name=\"viewport\" "
          "content=\"width=device-width, initial-scale=1\">\n<title>cagebind report: ",
          f);
    esc(f, r->mesh_path);
    fprintf(f, "</title>\n<style>%s</style>\n</head>\n<body>\n<h1>Deformation report: ", css);
    esc(f, r->mesh_path);
    fprintf(f,
            "</h1>\n<p>%zu weight file%s applied to one deformed cage and compared (cagebind "
            "%s; deformation on the CPU in double precision).</p>\n",
            r->nruns, r->nruns == 1 ? "" : "s", CB_VERSION);
    section_inputs(f, r);
    section_quality(f, r);
    cb_result rc = section_views(f, r);
    if (!rc) section_measures(f, r);
    if (!rc) rc = section_histograms(f, r);
    if (!rc) section_differences(f, r);
    if (rc) return rc;
    fputs("<footer>Measures after Custodio (2010), ch. 5; palette after Okabe &amp; Ito "
          "(2008); simplification by vertex clustering after Rossignac &amp; Borrel "
          "(1993).</footer>\n"
          "</body>\n</html>\n",
          f);
    return ferror(f) ? CB_ERR_IO : CB_OK;
}

/* cagebind warp: an image deformed by a 2D cage and its deformed copy
 * (thesis §3.4), with the warped grid's measures. */
#include "cli.h"
#include "engine.h"

#include <errno.h>
#include <jansson.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

/* The rest cage is validated (and reversed when it turns negatively); the
 * deformed one may fold, and follows the rest cage's reversal. */
static int load_cage(const char *path, int y_up, double height, cb_cage2d *c,
                     cb_cage2d_report *rep)
{
    cb_error err = {0};
    cb_result r = cb_cage2d_read_file(path, CB_CAGE2D_AUTO, c, &err);
    if (r) return cli_report_error(&err, r);
    if (y_up) cb_cage2d_flip_y(c, height);
    if (!rep) return 0;
    r = cb_cage2d_check(c, rep, &err);
    if (r == CB_ERR_CAGE) {
        fprintf(stderr, "cagebind: %s: 2D cage refused: %s\n", path, rep->reason);
        return 2;
    }
    if (r) return cli_report_error(&err, r);
    return 0;
}

static int parse_size(const char *s, const char *flag, size_t *out)
{
    char *end;
    errno = 0;
    unsigned long long v = strtoull(s, &end, 10);
    if (end == s || *end || errno || v == 0 || s[0] == '-')
        return cli_usage_error("%s needs a positive integer, got '%s'", flag, s);
    *out = (size_t)v;
    return 0;
}

int cmd_warp(int argc, char **argv)
{
    const char *out_path = NULL, *method = "mvc", *grid = NULL, *max_px = NULL;
    const char *engine_s = "cpu", *prec_s = NULL, *device = NULL;
    int backward = 0, keep = 0, y_up = 0, json = 0, quiet = 0;
    cli_opt opts[] = {
        {"--output", "-o", 1, &out_path, NULL},
        {"--method", NULL, 1, &method, NULL},
        {"--grid", NULL, 1, &grid, NULL},
        {"--max-pixels", NULL, 1, &max_px, NULL},
        {"--backward", NULL, 0, NULL, &backward},
        {"--keep-outside", NULL, 0, NULL, &keep},
        {"--y-up", NULL, 0, NULL, &y_up},
        {"--json", NULL, 0, NULL, &json},
        {"--quiet", "-q", 0, NULL, &quiet},
        {"--engine", NULL, 1, &engine_s, NULL},
        {"--precision", NULL, 1, &prec_s, NULL},
        {"--device", NULL, 1, &device, NULL},
        {NULL, NULL, 0, NULL, NULL},
    };
    cli_args a;
    int rc = cli_parse(argc, argv, opts, &a);
    if (rc) return rc;
    if (a.npos != 3) return cli_usage_error("warp needs IMAGE CAGE DEFORMED_CAGE");
    if (!out_path) return cli_usage_error("warp needs -o OUT.png");
    cb_warp_options wo = {0};
    int m = cb_method2d_from_name(method);
    if (m < 0) return cli_usage_error("--method: '%s' is not mvc, green or harmonic", method);
    wo.method = (cb_method2d)m;
    wo.backward = backward;
    wo.keep_outside = keep;
    if (grid) {
        char *end;
        wo.grid = strtod(grid, &end);
        if (end == grid || *end || !(wo.grid >= 1 && wo.grid <= 4096))
            return cli_usage_error("--grid needs a cell size in pixels in [1, 4096], got '%s'",
                                   grid);
    }
    size_t maxp = CB_IMAGE_MAX_PIXELS_DEFAULT;
    if (max_px && (rc = parse_size(max_px, "--max-pixels", &maxp))) return rc;

    cli_engine eng;
    if ((rc = cli_engine_open(&eng, engine_s, prec_s, device))) return rc;
    cb_map2d_cl_ctx clc = {eng.cl, eng.prec};
    if (eng.opencl && wo.method != CB_2D_HARMONIC) {
        wo.map = cb_map2d_cl_fn;
        wo.map_user = &clc;
    }
    cb_error err = {0};
    cb_image in = {0}, out = {0};
    cb_cage2d rest = {0}, def = {0};
    cb_cage2d_report rr;
    cb_warp_stats st;
    double t0 = cli_now();
    cb_result r = cb_image_read_file(a.pos[0], maxp, &in, &err);
    if (r) {
        cli_engine_close(&eng);
        return cli_report_error(&err, r);
    }
    double t1 = cli_now();
    if ((rc = load_cage(a.pos[1], y_up, (double)in.height, &rest, &rr))) goto done;
    if ((rc = load_cage(a.pos[2], y_up, (double)in.height, &def, NULL))) goto done;
    if (rest.n != def.n) {
        fprintf(stderr, "cagebind: %s: the deformed cage has %zu vertices, %s has %zu\n",
                a.pos[2], def.n, a.pos[1], rest.n);
        rc = 2;
        goto done;
    }
    if (rr.flipped) cb_cage2d_reverse(&def);
    r = cb_warp_image(&in, &rest, &def, &wo, &out, &st, &err);
    if (r) {
        rc = cli_report_error(&err, r);
        goto done;
    }
    double t2 = cli_now();
    r = cb_image_write_file(out_path, &out, &err);
    if (r) {
        rc = cli_report_error(&err, r);
        goto done;
    }
    double t3 = cli_now();
    const cb_grid2d_measures *ms = &st.measures;
    if (json) {
        json_t *o = json_pack(
            "{s:s, s:s, s:s, s:I, s:I, s:I, s:b, s:{s:I, s:I, s:f}, s:b, s:b}", "method",
            cb_method2d_name(wo.method), "engine", wo.map ? eng.name : "cpu-fp64", "output",
            out_path, "width", (json_int_t)in.width, "height", (json_int_t)in.height,
            "cage_vertices", (json_int_t)rest.n, "cage_flipped", rr.flipped, "grid", "nx",
            (json_int_t)st.grid.nx, "ny", (json_int_t)st.grid.ny, "cell", st.grid.h, "backward",
            backward, "keep_outside", keep);
        json_t *t = json_pack("{s:f, s:f, s:f, s:f, s:f}", "read_s", t1 - t0, "coords_s",
                              st.coords_s, "raster_s", st.raster_s, "write_s", t3 - t2,
                              "total_s", t3 - t0);
        json_t *mj = json_pack("{s:I}", "cells", (json_int_t)ms->cells);
        if (!o || !t || !mj) {
            json_decref(o), json_decref(t), json_decref(mj);
            rc = 1;
            goto done;
        }
        if (ms->cells) {
            json_object_set_new(mj, "area_ratio_mean", json_real(ms->area_ratio_mean));
            json_object_set_new(mj, "area_ratio_min", json_real(ms->area_ratio_min));
            json_object_set_new(mj, "area_ratio_max", json_real(ms->area_ratio_max));
            json_object_set_new(mj, "angle_deviation_mean_deg", json_real(ms->angle_dev_mean));
            json_object_set_new(mj, "angle_deviation_max_deg", json_real(ms->angle_dev_max));
        }
        json_object_set_new(o, "timing", t);
        json_object_set_new(o, "measures", mj);
        rc = cli_print_json(json_dumps(o, JSON_INDENT(2) | JSON_SORT_KEYS));
        json_decref(o);
    } else if (!quiet) {
        printf("warp %s -> %s: %zu x %zu, %s on %s, grid %zu x %zu nodes (cell %g px)%s%s\n",
               a.pos[0], out_path, in.width, in.height, cb_method2d_name(wo.method),
               wo.map ? eng.name : "cpu-fp64", st.grid.nx, st.grid.ny, st.grid.h,
               backward ? ", backward" : "",
               rr.flipped ? ", cages reversed to turn positively" : "");
        printf("  time      read %.3f s, coordinates %.3f s, raster %.3f s, write %.3f s\n",
               t1 - t0, st.coords_s, st.raster_s, t3 - t2);
        if (ms->cells)
            printf("  measures  %zu cells inside: area ratio mean %.4f (min %.4f, max %.4f); "
                   "angle deviation from 90 deg mean %.3f, max %.3f\n",
                   ms->cells, ms->area_ratio_mean, ms->area_ratio_min, ms->area_ratio_max,
                   ms->angle_dev_mean, ms->angle_dev_max);
    }
done:
    cli_engine_close(&eng);
    cb_image_free(&in);
    cb_image_free(&out);
    cb_cage2d_free(&rest);
    cb_cage2d_free(&def);
    return rc;
}

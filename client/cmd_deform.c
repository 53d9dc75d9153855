#include "cli.h"
#include "engine.h"

#include <errno.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <unistd.h>

static int has_ext(const char *path, const char *ext)
{
    size_t n = strlen(path), e = strlen(ext);
    return n >= e && strcasecmp(path + n - e, ext) == 0;
}

int cmd_deform(int argc, char **argv)
{
    const char *out = NULL, *engine_s = NULL, *prec_s = NULL, *device = NULL, *side_s = NULL;
    const char *gltf_mesh = NULL;
    int displacement = 0, quiet = 0, drop_normals = 0;
    cli_opt opts[] = {
        {"--output", "-o", 1, &out, NULL},
        {"--displacement", NULL, 0, NULL, &displacement},
        {"--drop-normals", NULL, 0, NULL, &drop_normals},
        {"--sidecar", NULL, 1, &side_s, NULL},
        {"--gltf-mesh", NULL, 1, &gltf_mesh, NULL},
        {"--engine", NULL, 1, &engine_s, NULL},
        {"--precision", NULL, 1, &prec_s, NULL},
        {"--device", NULL, 1, &device, NULL},
        {"--quiet", "-q", 0, NULL, &quiet},
        {NULL, NULL, 0, NULL, NULL},
    };
    cli_args a;
    int rc = cli_parse(argc, argv, opts, &a);
    if (rc) return rc;
    if (a.npos != 3) return cli_usage_error("deform needs MESH WEIGHTS DEFORMED_CAGE");
    if (!out) return cli_usage_error("deform needs -o OUT.{obj,off,ply,gltf,glb,npy}");
    int out_npy = has_ext(out, ".npy");
    cb_format out_fmt = cb_format_from_path(out);
    if (!out_npy && (out_fmt == CB_FMT_AUTO || out_fmt == CB_FMT_STL))
        return cli_usage_error("cannot write '%s': use .obj, .off, .ply, .gltf, .glb or .npy",
                               out);
    int out_gltf = out_fmt == CB_FMT_GLTF || out_fmt == CB_FMT_GLB;
    if (out_gltf && drop_normals)
        return cli_usage_error("--drop-normals: a glTF output keeps its NORMAL attribute, "
                               "recomputed for the new positions");
    cli_engine eng;
    rc = cli_engine_open(&eng, engine_s, prec_s, device);
    if (rc) return rc;

    const char *mesh_path = a.pos[0], *w_path = a.pos[1], *def_path = a.pos[2];
    cb_error err = {0};
    cb_mesh mesh = {0}, cage = {0}, defm = {0};
    cb_weights w = {0};
    cb_sparse_weights sw = {0};
    int sparse_in = has_ext(w_path, ".npz");
    double *wdata = NULL, *def = NULL, *res = NULL;
    size_t shape[3] = {0, 0, 0}, dshape[3] = {0, 0, 0};
    int ndim = 0, dndim = 0;
    cb_dtype dt;
    char side[4096], mh[72], ch[72], file_hash[72];
    size_t npoints = 0, nphi = 0, npsi = 0, nframes = 1;
    cb_method method;

    /* A mesh output keeps the input's faces and attributes: read them all. */
    cb_read_options mro = {0};
    if (out_npy) mro = *cli_read_model();
    mro.gltf_mesh = gltf_mesh;
    cb_result r = cb_mesh_read_file(mesh_path, CB_FMT_AUTO, &mro, &mesh, &err);
    if (r) goto fail;
    if (side_s)
        snprintf(side, sizeof side, "%s", side_s);
    else
        cb_sidecar_path(w_path, side, sizeof side);
    if (access(side, F_OK) != 0 && errno == ENOENT) {
        fprintf(stderr,
                "cagebind: %s: no sidecar %s: the weights need the JSON that describes "
                "them (cagebind bind -o writes it next to the weights; a server's binding "
                "has it at GET /v1/bindings/ID/sidecar); give its path with --sidecar FILE\n",
                w_path, side);
        rc = 2;
        goto done;
    }
    r = cb_sidecar_read(side, &method, &npoints, &nphi, &npsi, &cage, mh, ch, &err);
    if (r) goto fail;
    if (sparse_in) {
        r = cb_npz_read_csr(w_path, &sw, &dt, &err);
        if (r) goto fail;
        ndim = 2;
        shape[0] = sw.nrows;
        shape[1] = sw.ncols;
        if (npsi) {
            fprintf(stderr,
                    "cagebind: %s: sparse weights are affine only, but the sidecar %s says "
                    "%s\n",
                    w_path, side, cb_method_name(method));
            rc = 2;
            goto done;
        }
    } else {
        r = cb_npy_read(w_path, &wdata, shape, &ndim, &dt, &err);
        if (r) goto fail;
    }
    if (ndim != 2 || shape[0] != npoints || shape[1] != nphi + npsi) {
        fprintf(stderr,
                "cagebind: %s: weights of shape (%zu, %zu) do not match their sidecar %s (%zu "
                "points, %zu columns)\n",
                w_path, shape[0], ndim > 1 ? shape[1] : 0, side, npoints, nphi + npsi);
        rc = 2;
        goto done;
    }
    if (npoints != mesh.nverts) {
        fprintf(stderr,
                "cagebind: %s has %zu vertices but the weights were computed for %zu points\n",
                mesh_path, mesh.nverts, npoints);
        rc = 2;
        goto done;
    }
    if (!quiet && mh[0] && cb_sha256_file(mesh_path, file_hash, NULL) == CB_OK &&
        strcmp(file_hash, mh) != 0)
        fprintf(stderr,
                "cagebind: warning: %s is not the file the weights were bound on (vertex count "
                "matches)\n",
                mesh_path);
    w.method = method;
    w.npoints = npoints;
    w.nphi = nphi;
    w.npsi = npsi;
    w.ncols = nphi + npsi;
    w.w = wdata;
    wdata = NULL;

    if (has_ext(def_path, ".npy")) {
        r = cb_npy_read(def_path, &def, dshape, &dndim, &dt, &err);
        if (r) goto fail;
        if (dndim == 2 && dshape[0] == nphi && dshape[1] == 3)
            nframes = 1;
        else if (dndim == 3 && dshape[1] == nphi && dshape[2] == 3)
            nframes = dshape[0];
        else {
            fprintf(stderr,
                    "cagebind: %s: expected shape (%zu, 3) or (F, %zu, 3) for the deformed "
                    "cage\n",
                    def_path, nphi, nphi);
            rc = 2;
            goto done;
        }
    } else {
        r = cb_mesh_read_file(def_path, CB_FMT_AUTO, cli_read_model(), &defm, &err);
        if (r) goto fail;
        if (defm.nverts != nphi) {
            fprintf(stderr,
                    "cagebind: %s: deformed cage has %zu vertices, the bound cage has %zu\n",
                    def_path, defm.nverts, nphi);
            rc = 2;
            goto done;
        }
        def = defm.verts;
        defm.verts = NULL;
    }
    if (nframes == 0 || (!out_npy && nframes != 1)) {
        fprintf(stderr, "cagebind: %zu frames: write them to a .npy output (shape (F, N, 3))\n",
                nframes);
        rc = 2;
        goto done;
    }
    if (npoints && nframes > ((size_t)-1) / (3 * npoints * sizeof(double))) {
        r = CB_ERR_LIMIT;
        goto fail;
    }
    res = malloc(nframes * npoints * 3 * sizeof *res + 1);
    if (!res) {
        r = CB_ERR_NOMEM;
        goto fail;
    }
    cb_deform_options dopt = {displacement};
    if (sparse_in) {
        snprintf(eng.name, sizeof eng.name, "cpu-fp64, sparse");
        r = cb_deform_sparse(&sw, &cage, def, nframes, mesh.verts, &dopt, res, &err);
    } else {
        r = cli_engine_deform(&eng, &w, &cage, def, nframes, mesh.verts, &dopt, res, &err);
    }
    if (r) goto fail;
    if (out_npy) {
        size_t oshape[3] = {nframes, npoints, 3};
        r = cb_npy_write(out, CB_DTYPE_F64, res, nframes == 1 ? oshape + 1 : oshape,
                         nframes == 1 ? 2 : 3, &err);
    } else {
        /* Only the positions change: the faces as read, texture coordinates,
         * names and properties are written back, the normals recomputed. */
        free(mesh.verts);
        mesh.verts = res;
        res = NULL;
        if (drop_normals)
            cb_mesh_drop_normals(&mesh);
        else
            r = cb_mesh_recompute_normals(&mesh, &err); /* in place: no copy */
        /* A glTF's NORMAL is recomputed by the writer, in the file's buffer. */
        cb_write_options wo = {CB_WRITE_FACES | (out_gltf ? CB_WRITE_NORMALS : 0u)};
        if (!r) r = cb_mesh_write_file_opt(out, out_fmt, &mesh, &wo, &err);
    }
    if (r) goto fail;
    if (!quiet)
        printf("deformed %zu points (%zu frame%s) with %s (%s) -> %s\n", npoints, nframes,
               nframes == 1 ? "" : "s", cb_method_name(method), eng.name, out);
    goto done;
fail:
    rc = cli_report_error(&err, r);
done:
    free(wdata);
    free(def);
    free(res);
    cb_weights_free(&w);
    cb_sparse_weights_free(&sw);
    cb_mesh_free(&mesh);
    cb_mesh_free(&cage);
    cb_mesh_free(&defm);
    cli_engine_close(&eng);
    return rc;
}

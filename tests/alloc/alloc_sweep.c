/* Allocation-failure sweep (after SQLite's test_malloc.c): each engine call
 * below runs once to count its allocations, then again with allocation n
 * failing, for every n up to FULL and for SAMPLES values spread over the
 * rest. Every run must end with the baseline result when the failure did
 * not happen, with CB_ERR_NOMEM (and a message) when it did, with its
 * outputs zeroed on error, and with no block of the window still live. A
 * failure that jansson absorbs (it retries or does without: its dumper's
 * loop check) is accepted when the result and the output text are those of
 * the baseline.
 * Crashes and undefined behaviour are ASan's and UBSan's (make alloc-fail
 * builds this in the sanitize configuration).
 *   alloc_sweep [NAME...]   only the scenarios whose name starts with NAME
 * ALLOC_N=n runs only that n; FAULT_TRACE=1 prints where it fails. */
#include "fault.h"
#include "fixtures.h"

#include <jansson.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#if defined(__SANITIZE_ADDRESS__)
#include <sanitizer/common_interface_defs.h>
#endif

#define FULL 300
#define SAMPLES 60

void *__wrap_malloc(size_t n);
void __wrap_free(void *p);

/* What one run saw. */
typedef struct run_stats {
    long allocs;
    int fired;
    size_t live;
    int not_zeroed;    /* an output not left zeroed on error */
    int no_message;    /* an error without a message in cb_error */
    uint64_t digest;   /* of the output text, for the scenarios that make one */
    char message[512]; /* the first error's message */
} run_stats;

static run_stats st;
static const char *cur_name;
static long cur_n;
static char tmpdir[64];

static void arm(long n)
{
    fault_arm(n);
}
static void disarm(void)
{
    fault_disarm(&st.allocs, &st.fired, &st.live);
}

static int all_zero(const void *p, size_t n)
{
    const unsigned char *c = p;
    for (size_t i = 0; i < n; i++)
        if (c[i]) return 0;
    return 1;
}

/* FNV-1a; 0 is kept for "no output". */
static uint64_t digest_of(const void *p, size_t n)
{
    const unsigned char *c = p;
    uint64_t h = 1469598103934665603ull;
    for (size_t i = 0; i < n; i++) h = (h ^ c[i]) * 1099511628211ull;
    return h ? h : 1;
}

/* After the window: outputs must be zeroed and err must say why on error. */
static void expect_clean(cb_result r, const void *out, size_t size, const cb_error *e)
{
    if (r == CB_OK) return;
    if (e && !st.message[0]) snprintf(st.message, sizeof st.message, "%s", e->message);
    if (out && !all_zero(out, size)) st.not_zeroed = 1;
    if (e && !e->message[0]) st.no_message = 1;
}

/* ---------------------------------------------------------------------- */
/* Inputs, built before any window opens.                                   */

static cb_mesh cube, star, open_cage, inverted, big; /* big: the readers' growth paths */
static double *pts;
static size_t npts = 40;
static cb_weights w_mvc, w_green;
static char *obj_written, *off_written, *ply_written;
static size_t obj_size, off_size, ply_size;
static unsigned char *stl_bin;
static size_t stl_bin_size;
static char npy_path[128], npy_f32_path[128], sidecar_path[128], npz_path[128];
static void *npy_bytes;
static size_t npy_size;

static const char obj_poly[] = "# quads, a pentagon, negative indices, texture and normals\n"
                               "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
                               "v 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\nv 0.5 -0.5 0.5\n"
                               "vt 0 0\nvt 1 0\nvt 1 1\nvn 0 0 1\n"
                               "g top\nf 5/1/1 6/2/1 7/3/1 8/1/1\n"
                               "f -9 -6 -7 -8\n"
                               "f 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n"
                               "o extra\nf 1 9 2\n";
static const char off_poly[] = "OFF\n# a cube with quad faces\n8 6 12\n"
                               "0 0 0\n1 0 0\n1 1 0\n0 1 0\n0 0 1\n1 0 1\n1 1 1\n0 1 1\n"
                               "4 0 3 2 1\n4 4 5 6 7\n4 0 1 5 4\n4 1 2 6 5\n"
                               "4 2 3 7 6\n5 3 0 4 7 7 1 0 0\n";
static const char ply_ascii[] = "ply\nformat ascii 1.0\ncomment quads\n"
                                "element vertex 8\nproperty float x\nproperty float y\n"
                                "property float z\nproperty uchar red\n"
                                "element face 6\nproperty list uchar int vertex_indices\n"
                                "end_header\n"
                                "0 0 0 1\n1 0 0 2\n1 1 0 3\n0 1 0 4\n0 0 1 5\n1 0 1 6\n"
                                "1 1 1 7\n0 1 1 8\n"
                                "4 0 3 2 1\n4 4 5 6 7\n4 0 1 5 4\n4 1 2 6 5\n4 2 3 7 6\n"
                                "4 3 0 4 7\n";
static const char stl_ascii[] = "solid t\n"
                                "facet normal 0 0 -1\nouter loop\nvertex 0 0 0\nvertex 0 1 0\n"
                                "vertex 1 0 0\nendloop\nendfacet\n"
                                "facet normal 0 -1 0\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n"
                                "vertex 0 0 1\nendloop\nendfacet\n"
                                "facet normal -1 0 0\nouter loop\nvertex 0 0 0\nvertex 0 0 1\n"
                                "vertex 0 1 0\nendloop\nendfacet\n"
                                "facet normal 1 1 1\nouter loop\nvertex 1 0 0\nvertex 0 1 0\n"
                                "vertex 0 0 1\nendloop\nendfacet\n"
                                "endsolid t\n";

/* Binary STL of m: 80-byte header, count, 50 bytes per triangle. */
static unsigned char *stl_binary(const cb_mesh *m, size_t *size)
{
    *size = 84 + 50 * m->ntris;
    unsigned char *b = calloc(1, *size);
    if (!b) return NULL;
    uint32_t n = (uint32_t)m->ntris;
    memcpy(b + 80, &n, 4);
    for (size_t t = 0; t < m->ntris; t++) {
        unsigned char *f = b + 84 + 50 * t;
        for (int k = 0; k < 3; k++)
            for (int c = 0; c < 3; c++) {
                float x = (float)m->verts[3 * m->tris[3 * t + k] + c];
                memcpy(f + 12 + 12 * k + 4 * c, &x, 4);
            }
    }
    return b;
}

static void die(const char *what)
{
    fprintf(stderr, "alloc: setup failed: %s\n", what);
    exit(2);
}

static void setup(void)
{
    cb_error e;
    if (fx_cube(&cube, 0, 1) || fx_star_cage(&star, 1, 8) || fx_cube(&open_cage, 0, 1) ||
        fx_cube(&inverted, 0, 1) || fx_icosphere(&big, 3, 1.0))
        die("fixtures");
    open_cage.ntris -= 1; /* one triangle missing: a refused cage */
    for (size_t t = 0; t < inverted.ntris; t++) {
        uint32_t x = inverted.tris[3 * t + 1];
        inverted.tris[3 * t + 1] = inverted.tris[3 * t + 2];
        inverted.tris[3 * t + 2] = x;
    }
    double lo[3], hi[3];
    cb_mesh_bbox(&star, lo, hi);
    fx_inside_args a = {&star, 0.02};
    pts = fx_points_in_box(npts, lo, hi, fx_keep_inside, &a, 3);
    if (!pts) die("points");
    cb_bind_options o = {.method = CB_METHOD_MVC};
    if (cb_bind_cpu(&star, pts, npts, &o, &w_mvc, &e)) die("mvc weights");
    o.method = CB_METHOD_GREEN;
    if (cb_bind_cpu(&star, pts, npts, &o, &w_green, &e)) die("green weights");
    void *d;
    if (cb_mesh_write_memory(CB_FMT_OBJ, &big, &d, &obj_size, &e)) die("obj");
    obj_written = d;
    if (cb_mesh_write_memory(CB_FMT_OFF, &big, &d, &off_size, &e)) die("off");
    off_written = d;
    if (cb_mesh_write_memory(CB_FMT_PLY, &big, &d, &ply_size, &e)) die("ply");
    ply_written = d;
    stl_bin = stl_binary(&big, &stl_bin_size);
    if (!stl_bin) die("stl");

    snprintf(tmpdir, sizeof tmpdir, "/tmp/cb-alloc-XXXXXX");
    if (!mkdtemp(tmpdir)) die("mkdtemp");
    snprintf(npy_path, sizeof npy_path, "%s/w.npy", tmpdir);
    snprintf(npy_f32_path, sizeof npy_f32_path, "%s/w32.npy", tmpdir);
    snprintf(sidecar_path, sizeof sidecar_path, "%s/w.json", tmpdir);
    snprintf(npz_path, sizeof npz_path, "%s/w.npz", tmpdir);
    if (cb_npy_write_weights(npy_path, CB_DTYPE_F64, &w_green, &e)) die("npy");
    if (cb_npy_write_weights(npy_f32_path, CB_DTYPE_F32, &w_green, &e)) die("npy f32");
    FILE *f = fopen(npy_f32_path, "rb");
    if (!f) die("npy open");
    fseek(f, 0, SEEK_END);
    npy_size = (size_t)ftell(f);
    fseek(f, 0, SEEK_SET);
    npy_bytes = malloc(npy_size);
    if (!npy_bytes || fread(npy_bytes, 1, npy_size, f) != npy_size) die("npy read");
    fclose(f);
}

/* ---------------------------------------------------------------------- */
/* Scenarios: each opens the window around the engine call and the release */
/* of its outputs.                                                          */

/* What a read gave, so that a tolerated failure (a shrinking realloc) can
 * be told from a changed result. */
static uint64_t mesh_digest(const cb_mesh *m)
{
    uint64_t d = digest_of(m->verts, 3 * m->nverts * sizeof *m->verts);
    d = d * 31 + digest_of(m->tris, 3 * m->ntris * sizeof *m->tris);
    size_t nc = m->face_start ? m->face_start[m->nfaces] : 0;
    d = d * 31 + digest_of(m->corners, nc * sizeof *m->corners);
    d = d * 31 +
        digest_of(m->texcoords, m->texcoord_dim * m->ntexcoords * sizeof *m->texcoords);
    d = d * 31 + digest_of(m->normals, 3 * m->nnormals * sizeof *m->normals);
    return d;
}

static cb_result read_mem(long n, const void *data, size_t size, cb_format fmt,
                          const char *name)
{
    cb_mesh m = {0};
    cb_error e = {0};
    arm(n);
    cb_result r = cb_mesh_read_memory(data, size, fmt, name, NULL, &m, &e);
    if (r == CB_OK) st.digest = mesh_digest(&m);
    cb_mesh tmp = m;
    cb_mesh_free(&tmp);
    disarm();
    expect_clean(r, &m, sizeof m, &e);
    return r;
}

static cb_result sc_read_obj(long n)
{
    return read_mem(n, obj_written, obj_size, CB_FMT_OBJ, "w.obj");
}
static cb_result sc_read_obj_poly(long n)
{
    return read_mem(n, obj_poly, strlen(obj_poly), CB_FMT_AUTO, "p.obj");
}
static cb_result sc_read_off(long n)
{
    return read_mem(n, off_written, off_size, CB_FMT_OFF, "w.off");
}
static cb_result sc_read_off_poly(long n)
{
    return read_mem(n, off_poly, strlen(off_poly), CB_FMT_AUTO, "p.off");
}
static cb_result sc_read_ply_bin(long n)
{
    return read_mem(n, ply_written, ply_size, CB_FMT_PLY, "w.ply");
}
static cb_result sc_read_ply_ascii(long n)
{
    return read_mem(n, ply_ascii, strlen(ply_ascii), CB_FMT_AUTO, "a.ply");
}
static cb_result sc_read_stl_ascii(long n)
{
    return read_mem(n, stl_ascii, strlen(stl_ascii), CB_FMT_AUTO, "a.stl");
}
static cb_result sc_read_stl_bin(long n)
{
    return read_mem(n, stl_bin, stl_bin_size, CB_FMT_STL, "b.stl");
}

static cb_result sc_read_file(long n)
{
    cb_mesh m = {0};
    cb_error e = {0};
    char path[160];
    snprintf(path, sizeof path, "%s/in.obj", tmpdir);
    FILE *f = fopen(path, "wb");
    if (!f || fwrite(obj_poly, 1, strlen(obj_poly), f) != strlen(obj_poly)) die("write obj");
    fclose(f);
    arm(n);
    cb_result r = cb_mesh_read_file(path, CB_FMT_AUTO, NULL, &m, &e);
    if (r == CB_OK) st.digest = mesh_digest(&m);
    cb_mesh tmp = m;
    cb_mesh_free(&tmp);
    disarm();
    expect_clean(r, &m, sizeof m, &e);
    return r;
}

static cb_result write_mem(long n, cb_format fmt)
{
    void *d = NULL;
    size_t size = 0;
    cb_error e = {0};
    arm(n);
    cb_result r = cb_mesh_write_memory(fmt, &star, &d, &size, &e);
    free(d);
    disarm();
    if (r != CB_OK && d) st.not_zeroed = 1;
    expect_clean(r, NULL, 0, &e);
    return r;
}
static cb_result sc_write_obj(long n)
{
    return write_mem(n, CB_FMT_OBJ);
}
static cb_result sc_write_off(long n)
{
    return write_mem(n, CB_FMT_OFF);
}
static cb_result sc_write_ply(long n)
{
    return write_mem(n, CB_FMT_PLY);
}

/* glTF: the tetrahedron with normals as .glb and as .gltf (base64 buffer). */
static cb_result gltf_read(long n, int glb)
{
    fx_bytes bin, f;
    fx_gltf_tetra_bin(&bin);
    const char *json = glb ? FX_GLTF_TETRA_JSON
                           : "{\"asset\":{\"version\":\"2.0\"},\"meshes\":[{\"primitives\":[{"
                             "\"attributes\":{\"POSITION\":0,\"NORMAL\":1},\"indices\":2}]}],"
                             "\"accessors\":[{\"bufferView\":0,\"componentType\":5126,"
                             "\"count\":4,"
                             "\"type\":\"VEC3\"},{\"bufferView\":1,\"componentType\":5126,"
                             "\"count\":4,\"type\":\"VEC3\"},{\"bufferView\":2,"
                             "\"componentType\":5123,\"count\":12,\"type\":\"SCALAR\"}],"
                             "\"bufferViews\":[{\"buffer\":0,\"byteLength\":48},{\"buffer\":0,"
                             "\"byteOffset\":48,\"byteLength\":48},{\"buffer\":0,"
                             "\"byteOffset\":96,"
                             "\"byteLength\":24}],\"buffers\":[{\"byteLength\":120,\"uri\":"
                             "\"data:application/octet-stream;base64,@BIN@\"}]}";
    fx_gltf(json, bin.d, bin.n, glb, &f);
    return read_mem(n, f.d, f.n, glb ? CB_FMT_GLB : CB_FMT_GLTF, glb ? "t.glb" : "t.gltf");
}
static cb_result sc_read_glb(long n)
{
    return gltf_read(n, 1);
}
static cb_result sc_read_gltf(long n)
{
    return gltf_read(n, 0);
}

/* The tetrahedron .glb moved and written back (positions, min / max and
 * normals replaced), as .glb and as .gltf; the star as a new .glb. */
static cb_result gltf_write(long n, cb_format fmt)
{
    fx_bytes bin, f;
    fx_gltf_tetra_bin(&bin);
    fx_gltf(FX_GLTF_TETRA_JSON, bin.d, bin.n, 1, &f);
    cb_mesh m;
    if (cb_mesh_read_memory(f.d, f.n, CB_FMT_GLB, "t.glb", NULL, &m, NULL)) die("glb mesh");
    for (size_t i = 0; i < 3 * m.nverts; i += 3) m.verts[i + 2] += 0.5 * m.verts[i];
    cb_write_options wo = {CB_WRITE_FACES | CB_WRITE_NORMALS};
    void *d = NULL;
    size_t size = 0;
    cb_error e = {0};
    arm(n);
    cb_result r = cb_mesh_write_memory_opt(fmt, &m, &wo, &d, &size, &e);
    if (r != CB_OK && d) st.not_zeroed = 1;
    if (r == CB_OK) st.digest = digest_of(d, size);
    free(d);
    disarm();
    expect_clean(r, NULL, 0, &e);
    cb_mesh_free(&m);
    return r;
}
static cb_result sc_write_glb(long n)
{
    return gltf_write(n, CB_FMT_GLB);
}
static cb_result sc_write_glb_as_gltf(long n)
{
    return gltf_write(n, CB_FMT_GLTF);
}
static cb_result sc_write_new_glb(long n)
{
    return write_mem(n, CB_FMT_GLB);
}

/* A deformed OBJ of quads with texture coordinates, split normals and
 * names written back with its normals recomputed (on a copy). */
static cb_result sc_write_normals(long n)
{
    static const char text[] = "mtllib a.mtl\no box\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
                               "v 1 0 1\nv 1 1 1\nvt 0 0\nvt 1 0\nvt 1 1\nvn 0 0 1\n"
                               "vn 1 0 0\ng a\nusemtl red\nf 1/1/1 2/2/1 3/3/1 4/1/1\n"
                               "g b\nf 2//2 5//2 6//2 3//2\n";
    cb_mesh m;
    if (cb_mesh_read_memory(text, sizeof text - 1, CB_FMT_OBJ, "n.obj", NULL, &m, NULL))
        die("normals mesh");
    for (size_t i = 0; i < 3 * m.nverts; i += 3) m.verts[i + 2] += 0.5 * m.verts[i];
    cb_write_options wo = {CB_WRITE_FACES | CB_WRITE_NORMALS};
    void *d = NULL;
    size_t size = 0;
    cb_error e = {0};
    arm(n);
    cb_result r = cb_mesh_write_memory_opt(CB_FMT_OBJ, &m, &wo, &d, &size, &e);
    if (r != CB_OK && d) st.not_zeroed = 1;
    if (r == CB_OK) st.digest = digest_of(d, size);
    free(d);
    if (r == CB_OK) r = cb_mesh_recompute_normals(&m, &e);
    disarm();
    expect_clean(r, NULL, 0, &e);
    cb_mesh_free(&m);
    return r;
}

static cb_result check_cage(long n, const cb_mesh *src)
{
    cb_mesh c = {0};
    if (cb_mesh_copy(&c, src)) die("copy");
    cb_cage_report rep;
    cb_error e = {0};
    arm(n);
    cb_result r = cb_cage_check(&c, NULL, &rep, &e);
    expect_clean(r, NULL, 0, &e);
    if (r == CB_OK || r == CB_ERR_CAGE) {
        char *js = cb_cage_report_json(&rep); /* NULL on OOM, no cb_error */
        if (!js)
            r = CB_ERR_NOMEM;
        else
            st.digest = digest_of(js, strlen(js));
        free(js);
    }
    disarm();
    cb_mesh_free(&c);
    return r;
}
static cb_result sc_check_star(long n)
{
    return check_cage(n, &star);
}
static cb_result sc_check_inverted(long n)
{
    return check_cage(n, &inverted);
}
static cb_result sc_check_open(long n)
{
    return check_cage(n, &open_cage);
}

static cb_result sc_classify(long n)
{
    cb_error e = {0};
    uint8_t cls[64];
    size_t counts[3];
    arm(n);
    cb_result r = cb_classify_points(&star, pts, npts, 1e-9, cls, counts, &e);
    disarm();
    expect_clean(r, NULL, 0, &e);
    return r;
}

static cb_result bind_cpu(long n, cb_method m)
{
    cb_bind_options o = {.method = m, .chunk = 16};
    cb_weights w;
    cb_error e = {0};
    memset(&w, 0, sizeof w);
    arm(n);
    cb_result r = cb_bind_cpu(&star, pts, npts, &o, &w, &e);
    cb_weights tmp = w;
    cb_weights_free(&tmp);
    disarm();
    expect_clean(r, &w, sizeof w, &e);
    return r;
}
static cb_result sc_bind_mvc(long n)
{
    return bind_cpu(n, CB_METHOD_MVC);
}
static cb_result sc_bind_green(long n)
{
    return bind_cpu(n, CB_METHOD_GREEN);
}

static cb_result harmonic(long n, cb_harmonic_solver solver, int threads, int linear)
{
    cb_harmonic_options o = {.resolution = 16,
                             .solver = solver,
                             .threads = threads,
                             .boundary = linear ? CB_BOUNDARY_LINEAR : CB_BOUNDARY_HAT,
                             .max_iterations = solver == CB_SOLVER_JACOBI ? 50 : 0,
                             .tolerance = solver == CB_SOLVER_JACOBI ? 0.05 : 0};
    cb_weights w;
    cb_harmonic_report rep;
    cb_error e = {0};
    memset(&w, 0, sizeof w);
    arm(n);
    cb_result r = cb_bind_harmonic(&star, pts, npts, &o, &w, &rep, &e);
    cb_weights tmp = w;
    cb_weights_free(&tmp);
    disarm();
    expect_clean(r, &w, sizeof w, &e);
    return r;
}
static cb_result sc_harmonic_mg(long n)
{
    return harmonic(n, CB_SOLVER_MULTIGRID, 1, 0);
}
static cb_result sc_harmonic_mg_threads(long n)
{
    return harmonic(n, CB_SOLVER_MULTIGRID, 2, 1);
}
static cb_result sc_harmonic_cg(long n)
{
    return harmonic(n, CB_SOLVER_CG, 1, 0);
}
static cb_result sc_harmonic_jacobi(long n)
{
    return harmonic(n, CB_SOLVER_JACOBI, 1, 0);
}

static cb_result imvc(long n, cb_imvc_distance d, cb_imvc_correction c)
{
    cb_imvc_options o = {.distance = d, .correction = c, .surface_subdiv = 2};
    cb_weights w;
    cb_imvc_report rep;
    cb_error e = {0};
    memset(&w, 0, sizeof w);
    arm(n);
    cb_result r = cb_bind_imvc(&star, pts, npts, &o, &w, &rep, &e);
    cb_weights tmp = w;
    cb_weights_free(&tmp);
    disarm();
    expect_clean(r, &w, sizeof w, &e);
    return r;
}
static cb_result sc_imvc_edges(long n)
{
    return imvc(n, CB_IMVC_EDGES, CB_IMVC_EXACT);
}
static cb_result sc_imvc_surface(long n)
{
    return imvc(n, CB_IMVC_SURFACE, CB_IMVC_THESIS);
}

static cb_result sc_deform(long n)
{
    double *def = malloc(3 * star.nverts * sizeof *def);
    double *out = malloc(3 * npts * sizeof *out);
    if (!def || !out) die("deform buffers");
    for (size_t i = 0; i < 3 * star.nverts; i++) def[i] = star.verts[i] * 1.5;
    cb_deform_options o = {.displacement = 1};
    cb_error e = {0};
    arm(n);
    cb_result r = cb_deform(&w_green, &star, def, 1, pts, &o, out, &e);
    disarm();
    free(def);
    free(out);
    expect_clean(r, NULL, 0, &e);
    return r;
}

static cb_result sc_measure(long n)
{
    cb_measures m;
    cb_histogram h;
    cb_error e = {0};
    memset(&m, 0, sizeof m);
    memset(&h, 0, sizeof h);
    arm(n);
    cb_result r = cb_measure(&star, &m, &e);
    if (r == CB_OK) r = cb_histogram_make(m.gauss, m.nverts, -1, 1, 16, &h);
    cb_histogram_free(&h);
    cb_measures_free(&m);
    disarm();
    return r;
}

static cb_result sc_quality(long n)
{
    cb_quality q;
    cb_error e = {0};
    arm(n);
    cb_result r = cb_quality_compute(&w_green, &star, pts, npts, &q, &e);
    char *js = r == CB_OK ? cb_quality_json(&q) : NULL;
    if (r == CB_OK && !js) r = CB_ERR_NOMEM;
    if (js) st.digest = digest_of(js, strlen(js));
    free(js);
    disarm();
    expect_clean(r, NULL, 0, r == CB_ERR_NOMEM && !e.message[0] ? NULL : &e);
    return r;
}

/* Weights rounded to floats and back: a failure leaves them as they were. */
static cb_result sc_weights_convert(long n)
{
    cb_weights w;
    if (cb_weights_alloc(&w, CB_METHOD_MVC, w_mvc.npoints, w_mvc.nphi, 0)) die("weights");
    memcpy(w.w, w_mvc.w, w.npoints * w.ncols * sizeof *w.w);
    cb_error e = {0};
    arm(n);
    cb_result r = cb_weights_convert(&w, CB_DTYPE_F32, &e);
    if (r == CB_OK) r = cb_weights_convert(&w, CB_DTYPE_F64, &e);
    if (r != CB_OK && !cb_weights_have_data(&w)) st.not_zeroed = 1; /* lost its data */
    if (r == CB_OK) st.digest = digest_of(w.w, w.npoints * w.ncols * sizeof *w.w);
    cb_weights_free(&w);
    disarm();
    expect_clean(r, NULL, 0, &e);
    return r;
}

static cb_result sc_npy_write(long n)
{
    char path[160];
    snprintf(path, sizeof path, "%s/out.npy", tmpdir);
    cb_error e = {0};
    size_t shape[2] = {w_mvc.npoints, w_mvc.ncols};
    arm(n);
    cb_result r = cb_npy_write(path, CB_DTYPE_F32, w_mvc.w, shape, 2, &e);
    if (r == CB_OK) r = cb_npy_write_weights(path, CB_DTYPE_F64, &w_green, &e);
    disarm();
    expect_clean(r, NULL, 0, &e);
    return r;
}

static cb_result sc_npy_read(long n)
{
    double *d = NULL, *d2 = NULL;
    size_t shape[3];
    int ndim;
    cb_dtype dt;
    cb_error e = {0};
    arm(n);
    cb_result r = cb_npy_read(npy_path, &d, shape, &ndim, &dt, &e);
    if (r == CB_OK)
        r = cb_npy_read_memory(npy_bytes, npy_size, "w32.npy", &d2, shape, &ndim, &dt, &e);
    free(d);
    free(d2);
    disarm();
    expect_clean(r, NULL, 0, &e);
    return r;
}

static cb_result sc_sidecar(long n)
{
    cb_quality q;
    memset(&q, 0, sizeof q);
    q.npoints = npts;
    q.err_max = 1.0 / 3;
    cb_cage_report rep;
    memset(&rep, 0, sizeof rep);
    rep.nverts = star.nverts;
    rep.ntris = star.ntris;
    rep.ok = 1;
    cb_binding_meta meta;
    memset(&meta, 0, sizeof meta);
    meta.method = CB_METHOD_GREEN;
    meta.params_json = "{\"tol_rel\": 1e-10}";
    meta.engine = "cpu-fp64";
    cb_sha256_hex("mesh", 4, meta.mesh_hash);
    cb_sha256_hex("cage", 4, meta.cage_hash);
    meta.cage = &star;
    meta.npoints = npts;
    meta.nphi = star.nverts;
    meta.npsi = star.ntris;
    meta.quality = &q;
    meta.cage_report = &rep;
    cb_error e = {0};
    cb_mesh back = {0};
    cb_method m;
    size_t np, nc, nf;
    char mh[72], ch[72];
    arm(n);
    cb_result r = cb_sidecar_write(sidecar_path, &meta, &e);
    if (r == CB_OK) r = cb_sidecar_read(sidecar_path, &m, &np, &nc, &nf, &back, mh, ch, &e);
    expect_clean(r, &back, sizeof back, &e);
    cb_mesh_free(&back);
    disarm();
    if (r == CB_OK) {
        FILE *f = fopen(sidecar_path, "rb");
        char text[1 << 16];
        size_t len = f ? fread(text, 1, sizeof text, f) : 0;
        if (f) fclose(f);
        st.digest = digest_of(text, len);
    }
    return r;
}

static cb_result sc_sparsify(long n)
{
    cb_sparse_weights s;
    cb_sparse_report rep;
    cb_error e = {0};
    memset(&s, 0, sizeof s);
    double *out = malloc(3 * npts * sizeof *out);
    if (!out) die("deform buffer");
    arm(n);
    cb_result r = cb_weights_sparsify(&w_mvc, 1e-3, &star, pts, &s, &rep, &e);
    expect_clean(r, &s, sizeof s, &e);
    if (r == CB_OK) {
        r = cb_npz_write_csr(npz_path, &s, CB_DTYPE_F32, &e);
        expect_clean(r, NULL, 0, &e);
    }
    /* Read back, measured and deformed as cagebind deform and bind do. */
    cb_sparse_weights back;
    memset(&back, 0, sizeof back);
    cb_quality q;
    if (r == CB_OK) {
        r = cb_npz_read_csr(npz_path, &back, NULL, &e);
        expect_clean(r, &back, sizeof back, &e);
    }
    if (r == CB_OK) {
        r = cb_quality_compute_sparse(&back, &star, pts, npts, &q, &e);
        expect_clean(r, NULL, 0, &e);
    }
    if (r == CB_OK) {
        r = cb_deform_sparse(&back, &star, star.verts, 1, pts, NULL, out, &e);
        expect_clean(r, NULL, 0, &e);
    }
    if (r == CB_OK) st.digest = digest_of(out, 3 * npts * sizeof *out);
    cb_sparse_weights_free(&back);
    cb_sparse_weights_free(&s);
    disarm();
    free(out);
    return r;
}

/* The method registry: strict JSON parameters, their canonical text, a bind
 * through the one entry point and the report built from it. */
static cb_result sc_method_params(long n)
{
    cb_method_params mp;
    cb_error e = {0};
    arm(n);
    cb_result r = cb_method_params_from_json(&mp, CB_METHOD_HARMONIC,
                                             "{\"resolution\": 32, \"solver\": \"cg\"}", 0, &e);
    char *js = r == CB_OK ? cb_method_params_json(&mp, CB_PARAMS_CANONICAL) : NULL;
    if (r == CB_OK && !js) r = CB_ERR_NOMEM;
    if (js) st.digest = digest_of(js, strlen(js));
    free(js);
    disarm();
    expect_clean(r, NULL, 0, r == CB_ERR_NOMEM && !e.message[0] ? NULL : &e);
    return r;
}

static cb_result sc_bind_method(long n)
{
    cb_method_params mp;
    cb_run_options run = {0};
    cb_bind_reports rep;
    cb_weights w;
    cb_error e = {0};
    memset(&w, 0, sizeof w);
    if (cb_method_params_init(&mp, CB_METHOD_IMVC, &e) != CB_OK) die("params init");
    arm(n);
    cb_result r = cb_bind_method(&star, pts, npts, &mp, &run, &w, &rep, &e);
    expect_clean(r, &w, sizeof w, &e);
    char *js = r == CB_OK ? cb_bind_report_json(NULL, &rep, NULL) : NULL;
    if (r == CB_OK && !js) r = CB_ERR_NOMEM;
    if (r == CB_OK) st.digest = digest_of(w.w, w.npoints * w.ncols * sizeof *w.w);
    free(js);
    cb_weights_free(&w);
    disarm();
    return r;
}

static void problem(const char *fmt, long n, const char *what, const char *detail);

/* A streamed bind into a .npy writer, with its quality: a failing
 * allocation anywhere leaves no file. */
typedef struct sweep_sink {
    cb_npy_writer *w;
    const char *path;
    size_t ncols;
} sweep_sink;

static cb_result sweep_begin(void *user, const cb_weights *shape, cb_error *err)
{
    sweep_sink *s = user;
    size_t dims[2] = {shape->npoints, shape->ncols};
    s->ncols = shape->ncols;
    return cb_npy_writer_open(s->path, shape->dtype, dims, 2, &s->w, err);
}

static cb_result sweep_rows(void *user, size_t first, size_t count, const void *data,
                            cb_error *err)
{
    (void)first;
    sweep_sink *s = user;
    return cb_npy_writer_write(s->w, data, count * s->ncols, err);
}

static cb_result bind_stream(long n, cb_method m)
{
    char path[160];
    snprintf(path, sizeof path, "%s/stream.npy", tmpdir);
    cb_method_params mp;
    cb_error e = {0};
    if (cb_method_params_init(&mp, m, &e) != CB_OK) die("params init");
    cb_run_options run = {0};
    run.chunk = 16;
    cb_quality q;
    sweep_sink ss = {NULL, path, 0};
    cb_row_sink sink = {sweep_begin, sweep_rows, &ss, CB_DTYPE_F32, &q};
    arm(n);
    cb_result r = cb_bind_stream(&star, pts, npts, &mp, &run, &sink, NULL, &e);
    if (r == CB_OK) {
        r = cb_npy_writer_commit(ss.w, &e);
    } else {
        cb_npy_writer_abort(ss.w);
    }
    disarm();
    expect_clean(r, NULL, 0, &e);
    if (r != CB_OK && access(path, F_OK) == 0) problem("", n, "a file was left", path);
    if (r == CB_OK) {
        st.digest = digest_of(&q, sizeof q);
        remove(path);
    }
    return r;
}
static cb_result sc_bind_stream_mvc(long n)
{
    return bind_stream(n, CB_METHOD_MVC);
}
static cb_result sc_bind_stream_green(long n)
{
    return bind_stream(n, CB_METHOD_GREEN);
}

/* ---------------------------------------------------------------------- */

typedef struct scenario {
    const char *name;
    cb_result (*run)(long n);
} scenario;

static const scenario scenarios[] = {
    {"read-obj", sc_read_obj},
    {"read-obj-polygons", sc_read_obj_poly},
    {"read-off", sc_read_off},
    {"read-off-polygons", sc_read_off_poly},
    {"read-ply-binary", sc_read_ply_bin},
    {"read-ply-ascii", sc_read_ply_ascii},
    {"read-stl-ascii", sc_read_stl_ascii},
    {"read-stl-binary", sc_read_stl_bin},
    {"read-file", sc_read_file},
    {"read-glb", sc_read_glb},
    {"read-gltf", sc_read_gltf},
    {"write-glb", sc_write_glb},
    {"write-glb-as-gltf", sc_write_glb_as_gltf},
    {"write-new-glb", sc_write_new_glb},
    {"write-obj", sc_write_obj},
    {"write-off", sc_write_off},
    {"write-ply", sc_write_ply},
    {"write-normals", sc_write_normals},
    {"cage-check", sc_check_star},
    {"cage-check-inverted", sc_check_inverted},
    {"cage-check-open", sc_check_open},
    {"classify", sc_classify},
    {"bind-mvc", sc_bind_mvc},
    {"bind-green", sc_bind_green},
    {"harmonic-multigrid", sc_harmonic_mg},
    {"harmonic-multigrid-threads", sc_harmonic_mg_threads},
    {"harmonic-cg", sc_harmonic_cg},
    {"harmonic-jacobi", sc_harmonic_jacobi},
    {"imvc-edges", sc_imvc_edges},
    {"imvc-surface", sc_imvc_surface},
    {"deform", sc_deform},
    {"measure", sc_measure},
    {"quality", sc_quality},
    {"weights-convert", sc_weights_convert},
    {"npy-write", sc_npy_write},
    {"npy-read", sc_npy_read},
    {"sidecar", sc_sidecar},
    {"sparsify", sc_sparsify},
    {"method-params", sc_method_params},
    {"bind-method", sc_bind_method},
    {"bind-stream-mvc", sc_bind_stream_mvc},
    {"bind-stream-green", sc_bind_stream_green},
};

#if defined(__SANITIZE_ADDRESS__)
static void on_death(void)
{
    fprintf(stderr, "alloc: died in %s with allocation %ld failing\n",
            cur_name ? cur_name : "?", cur_n);
}
#endif

static int problems;

static void problem(const char *fmt, long n, const char *what, const char *detail)
{
    problems++;
    if (problems <= 200)
        fprintf(stderr, "alloc: FAIL %s n=%ld: %s%s%s\n", cur_name, n, what, detail ? ": " : "",
                detail ? detail : "");
    (void)fmt;
}

static int selected(int argc, char **argv, const char *name)
{
    if (argc < 2) return 1;
    for (int i = 1; i < argc; i++)
        if (strncmp(name, argv[i], strlen(argv[i])) == 0) return 1;
    return 0;
}

static double now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

/* The shim itself: a planned failure fires, and a block kept past the
 * window is seen; otherwise the sweep could not fail. */
static void self_test(void)
{
    /* volatile: the compiler may not drop an allocation it sees unused. */
    void *volatile p;
    void *volatile q;
    arm(1);
    p = malloc(16);
    disarm();
    if (p || !st.fired || st.allocs != 1) die("the shim did not fail allocation 1");
    arm(0);
    p = malloc(16);
    q = calloc(2, 8);
    free(q);
    disarm();
    if (!p || st.fired || st.allocs != 2 || st.live != 1)
        die("the shim did not see a kept block");
    free(p);
}

int main(int argc, char **argv)
{
#if defined(__SANITIZE_ADDRESS__)
    __sanitizer_set_death_callback(on_death);
#endif
    /* jansson's allocations in a window are counted and failed too. */
    json_set_alloc_funcs(__wrap_malloc, __wrap_free);
    self_test();
    setup();
    double t_all = now();
    long total_runs = 0;
    for (size_t si = 0; si < sizeof scenarios / sizeof *scenarios; si++) {
        const scenario *sc = &scenarios[si];
        if (!selected(argc, argv, sc->name)) continue;
        cur_name = sc->name;
        double t0 = now();
        int before = problems;
        /* Twice: a first call may fill a cache that the second reuses. */
        memset(&st, 0, sizeof st);
        cur_n = 0;
        sc->run(0);
        memset(&st, 0, sizeof st);
        cb_result r0 = sc->run(0);
        long total = st.allocs;
        uint64_t base_digest = st.digest;
        size_t base_live = st.live;
        if (base_live) problem("", 0, "the call leaves blocks allocated", NULL);
        long tried = 0, nomem = 0, absorbed = 0;
        const char *only_n = getenv("ALLOC_N");
        for (long k = 1;; k++) {
            long n;
            if (only_n)
                n = k == 1 ? atol(only_n) : total + 1;
            else if (k <= FULL)
                n = k;
            else
                n = FULL + (total - FULL) * (k - FULL) / SAMPLES;
            if (n > total || (k > FULL && k - FULL > SAMPLES)) break;
            cur_n = n;
            memset(&st, 0, sizeof st);
            cb_result r = sc->run(n);
            tried++;
            char msg[640];
            if (st.fired) {
                if (r == CB_ERR_NOMEM)
                    nomem++;
                else if (r == r0 && base_digest && st.digest == base_digest)
                    absorbed++;
                else {
                    snprintf(msg, sizeof msg, "%s (baseline %s): %s", cb_strerror(r),
                             cb_strerror(r0), st.message);
                    problem("", n, "an allocation failure gave", msg);
                }
                if (r == CB_ERR_NOMEM && st.no_message)
                    problem("", n, "CB_ERR_NOMEM without a message in cb_error", NULL);
            } else if (r != r0) {
                snprintf(msg, sizeof msg, "%s instead of %s", cb_strerror(r), cb_strerror(r0));
                problem("", n, "no failure fired but the result changed", msg);
            }
            if (st.not_zeroed) problem("", n, "an output was not left zeroed on error", NULL);
            if (st.live > base_live) {
                snprintf(msg, sizeof msg, "%zu blocks", st.live - base_live);
                problem("", n, "leak", msg);
            }
        }
        total_runs += tried;
        printf("alloc: %-27s %5ld allocations, %4ld runs, %4ld NOMEM, %2ld absorbed, %d "
               "problems, "
               "%.1f s\n",
               sc->name, total, tried, nomem, absorbed, problems - before, now() - t0);
        fflush(stdout);
    }
    printf("alloc: %ld runs, %d problems, %.1f s\n", total_runs, problems, now() - t_all);
    char cmd[128];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", tmpdir);
    if (system(cmd) != 0) fprintf(stderr, "alloc: could not remove %s\n", tmpdir);
    cb_weights_free(&w_mvc);
    cb_weights_free(&w_green);
    cb_mesh_free(&cube);
    cb_mesh_free(&star);
    cb_mesh_free(&big);
    cb_mesh_free(&open_cage);
    cb_mesh_free(&inverted);
    free(pts);
    free(obj_written);
    free(off_written);
    free(ply_written);
    free(stl_bin);
    free(npy_bytes);
    return problems ? 1 : 0;
}

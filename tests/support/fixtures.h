/* Small cages and point sets for tests and benchmarks. Every cage is closed,
 * manifold and outward-oriented (positive signed volume). */
#ifndef CB_FIXTURES_H
#define CB_FIXTURES_H

#include "cagebind.h"

/* Tetrahedron (0,0,0), (1,0,0), (0,1,0), (0,0,1). */
cb_result fx_tetra(cb_mesh *m);
/* Axis-aligned cube [lo,hi]^3: 8 vertices, 12 triangles (quads split as
 * a fan from their first corner). */
cb_result fx_cube(cb_mesh *m, double lo, double hi);
/* Boundary surface of a set of unit voxels: cells[x + nx*(y + ny*z)] != ' '
 * and != '.' marks a filled cell [x,x+1]x[y,y+1]x[z,z+1]. Each boundary
 * square becomes two triangles; vertices are shared grid corners. The voxel
 * set must not touch itself only along an edge or a corner. */
cb_result fx_voxels(cb_mesh *m, int nx, int ny, int nz, const char *cells);
/* Non-convex cages: an L (3x3x1 cells, one arm cut away) and a U with two
 * legs (3x3x1: legs at x=0 and x=2, bridge at y=2). */
cb_result fx_lshape(cb_mesh *m);
cb_result fx_ushape(cb_mesh *m);
/* Icosphere of radius r centred at the origin (subdiv 0: 12 vertices). */
cb_result fx_icosphere(cb_mesh *m, int subdiv, double r);
/* Star-shaped cage: icosphere whose vertex radii are random in [0.7, 1.3]. */
cb_result fx_star_cage(cb_mesh *m, int subdiv, unsigned seed);

/* Deterministic PRNG (splitmix64). */
typedef struct fx_rng {
    unsigned long long s;
} fx_rng;
void fx_rng_seed(fx_rng *r, unsigned long long seed);
double fx_uniform(fx_rng *r); /* [0, 1) */

/* n random points (3n doubles, malloc'ed) uniformly in the box [lo,hi]^3
 * that satisfy keep(p, user) (NULL keeps all). Returns NULL on failure. */
double *fx_points_in_box(size_t n, const double lo[3], const double hi[3],
                         int (*keep)(const double p[3], void *user), void *user,
                         unsigned long long seed);
/* Points inside, outside and near the surface of cage (3 (n_box + n_surf)
 * doubles, malloc'ed; NULL on failure): n_box uniform in the cage's box
 * grown by grow (a fraction of its size; negative shrinks), then n_surf on
 * random triangles at offsets of 0, +-1e-9, +-1e-6, +-1e-4 and +-1e-2 of the
 * diagonal along the normal. */
double *fx_points_near_cage(const cb_mesh *cage, size_t n_box, size_t n_surf, double grow,
                            unsigned seed);
/* Keep-predicates: strictly inside a cage (winding number > 0.5 and at
 * least `margin` from the surface) — user is a const fx_inside_args *. */
typedef struct fx_inside_args {
    const cb_mesh *cage;
    double margin;
} fx_inside_args;
int fx_keep_inside(const double p[3], void *user);
/* Distance from p to the triangle mesh surface. */
double fx_surface_distance(const cb_mesh *m, const double p[3]);

/* The five acceptance cages by index: tetra, cube [-1,1]^3, L, U, star. */
#define FX_NFIX 5
extern const char *const fx_fixture_names[FX_NFIX];
cb_result fx_fixture(int i, cb_mesh *m);
/* Outward unit normal of triangle t. */
void fx_unit_normal(const cb_mesh *m, size_t t, double n[3]);
/* The acceptance point set of a cage (malloc'ed, NULL on failure): random
 * points inside (margin 1e-3 diag), random points in a box twice the cage's
 * size, points 1e-6 diag off every face (both sides), edge and vertex, and
 * points exactly on every vertex, edge midpoint and face. */
double *fx_acceptance_points(const cb_mesh *m, size_t *count, unsigned long long seed);

/* Rotation matrix (row-major) R = Rz(az) Ry(ay) Rx(ax). */
void fx_rotation(double ax, double ay, double az, double R[9]);
/* out_i = A in_i + b for n points (3n doubles); in and out may alias. */
void fx_apply_affine(const double A[9], const double b[3], const double *in, double *out,
                     size_t n);

/* Float storage of w's values rounded to float (*f32), and the same floats
 * held as doubles (*wide): what an fp32 bind stores either way. */
void fx_weights_as_floats(const cb_weights *w, cb_weights *f32, cb_weights *wide);

/* Bytes of a binary test file being written (at most 4096), little endian,
 * or big endian when big is set: fx_put writes one value of sz bytes,
 * byte-swapped for big; fx_put_text writes a string as is. */
typedef struct fx_bytes {
    unsigned char d[4096];
    size_t n;
    int big;
} fx_bytes;
void fx_put(fx_bytes *b, const void *v, size_t sz);
void fx_put_text(fx_bytes *b, const char *s);

/* A glTF file of JSON text json and binary buffer bin: for glb a GLB with a
 * BIN chunk (when binlen), else the JSON with every "@BIN@" replaced by
 * the buffer's base64 (for a data: URI). */
void fx_gltf(const char *json, const void *bin, size_t binlen, int glb, fx_bytes *out);
/* fx_tetra's vertices as a glTF primitive: FX_GLTF_TETRA_JSON describes
 * fx_gltf_tetra_bin's buffer (positions, normals, u16 indices: 120 bytes). */
#define FX_GLTF_TETRA_JSON                                                                   \
    "{\"asset\":{\"version\":\"2.0\"},\"scene\":0,\"scenes\":[{\"nodes\":[0]}],"             \
    "\"nodes\":[{\"mesh\":0,\"translation\":[5,0,0]}],"                                      \
    "\"meshes\":[{\"name\":\"Tet\",\"primitives\":[{\"attributes\":{\"POSITION\":0,"         \
    "\"NORMAL\":1},\"indices\":2,\"mode\":4}]}],"                                            \
    "\"accessors\":[{\"bufferView\":0,\"componentType\":5126,\"count\":4,\"type\":\"VEC3\"," \
    "\"min\":[0,0,0],\"max\":[1,1,1]},{\"bufferView\":1,\"componentType\":5126,\"count\":4," \
    "\"type\":\"VEC3\"},{\"bufferView\":2,\"componentType\":5123,\"count\":12,"              \
    "\"type\":\"SCALAR\"}],"                                                                 \
    "\"bufferViews\":[{\"buffer\":0,\"byteLength\":48,\"target\":34962},"                    \
    "{\"buffer\":0,\"byteOffset\":48,\"byteLength\":48,\"target\":34962},"                   \
    "{\"buffer\":0,\"byteOffset\":96,\"byteLength\":24,\"target\":34963}],"                  \
    "\"buffers\":[{\"byteLength\":120}]}"
void fx_gltf_tetra_bin(fx_bytes *bin);

#endif

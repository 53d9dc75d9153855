/*
 * cagebind — cage-based deformation weights.
 *
 * The one public header of the engine. Conventions:
 *   - every public symbol starts with cb_ / CB_;
 *   - functions return a cb_result (0 = CB_OK) and, when given a non-NULL
 *     cb_error, fill it with the code, the file, line or byte offset and a
 *     message; errors are per call, the engine keeps no global error state;
 *   - arrays are plain, caller-visible and row-major; coordinates are double
 *     xyz triples; triangle indices are uint32_t triples, 0-based;
 *   - option structs are zero-initialisable: zero means "default";
 *   - everything the engine allocates for a caller is released by the
 *     matching *_free function, which accepts NULL and zeroed structs.
 */
#ifndef CAGEBIND_H
#define CAGEBIND_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Every declaration below is the interface of libcagebind.so, which is built
 * with hidden visibility: this marks them, and only them, exported. */
#if defined(__GNUC__) && __GNUC__ >= 4
#pragma GCC visibility push(default)
#endif

#define CB_VERSION "0.1.0"
/* The release of the library linked at run time (CB_VERSION when it was
 * built): a program built against another header can tell. */
const char *cb_version(void);
/* The weights' own version: what a bind computes for given inputs. It goes
 * into binding ids and sidecars and changes only when results change (a
 * new formula, a fixed bug), never with a release that computes the same. */
#define CB_WEIGHTS_VERSION 2

/* ------------------------------------------------------------------------ */
/* Results and errors                                                        */

typedef enum cb_result {
    CB_OK = 0,
    CB_ERR_NOMEM,       /* allocation failed */
    CB_ERR_IO,          /* open/read/write failed (errno in message) */
    CB_ERR_PARSE,       /* malformed input: syntax, bad token */
    CB_ERR_TRUNCATED,   /* input ends before the header says it should */
    CB_ERR_RANGE,       /* an index out of range */
    CB_ERR_NONFINITE,   /* NaN or Inf coordinate */
    CB_ERR_LIMIT,       /* a count above a configured limit */
    CB_ERR_FORMAT,      /* unknown or unsupported format / variant */
    CB_ERR_INVALID,     /* invalid argument or option */
    CB_ERR_CAGE,        /* cage refused by validation (see cb_cage_report) */
    CB_ERR_MISMATCH,    /* sizes that must agree do not */
    CB_ERR_CANCELED,    /* the progress callback asked to stop */
    CB_ERR_OPENCL,      /* an OpenCL call failed */
    CB_ERR_UNSUPPORTED, /* feature not available (e.g. fp64 on a device) */
    CB_ERR_INTERNAL,    /* a bug */
    CB_RESULT_COUNT_
} cb_result;

/* Static English description of a code ("malformed input", ...). */
const char *cb_strerror(cb_result r);

typedef struct cb_error {
    cb_result code;
    long line;         /* 1-based text line, 0 when not applicable */
    long long offset;  /* byte offset, -1 when not applicable */
    char file[256];    /* source name (path or upload name), may be "" */
    char message[512]; /* human-readable, precise: what and where */
} cb_error;

/* Formats err as "file:line: message" (or "file: byte N: message") into buf. */
void cb_error_format(const cb_error *err, char *buf, size_t cap);

/* ------------------------------------------------------------------------ */
/* Meshes                                                                     */

/* How the triangles of one face as read were made: the one triangulation
 * rule of every method that uses triangles. A polygon is projected into the
 * plane of its Newell normal; when it turns left at every corner and once in
 * total it is convex: a convex quad is split along its shorter diagonal
 * (ties: the diagonal through the corner of least vertex index), a larger
 * convex polygon becomes a fan from its first corner. Anything else is
 * ear-clipped (Meisters 1975). A polygon with no plane (collinear corners)
 * is fanned. */
typedef enum cb_tri_rule {
    CB_TRI_AS_READ = 0, /* a triangle in the file: one triangle, corners kept */
    CB_TRI_FAN,         /* n corners -> (c0 ck ck+1), k = 1 .. n-2 */
    CB_TRI_EAR,         /* ear clipping; n - 2 triangles, orientation kept */
    CB_TRI_DIAGONAL,    /* convex quad: (c0 c1 c2)(c0 c2 c3) when |c0 c2| is the
                         * shorter diagonal, else (c1 c2 c3)(c1 c3 c0) */
} cb_tri_rule;

/* The rule above as the sidecar and the binding metadata name it. */
#define CB_TRIANGULATION_RULE "quad-shorter-diagonal,fan-convex,ear-clip"

/* "No index": a corner without a texture coordinate or normal, a face before
 * the first g / o / usemtl statement. */
#define CB_NO_INDEX UINT32_MAX

/* Item types of extra properties, as PLY names them. */
typedef enum cb_prop_type {
    CB_PROP_NONE = 0,
    CB_PROP_I8,  /* char, int8 */
    CB_PROP_U8,  /* uchar, uint8 */
    CB_PROP_I16, /* short, int16 */
    CB_PROP_U16, /* ushort, uint16 */
    CB_PROP_I32, /* int, int32 */
    CB_PROP_U32, /* uint, uint32 */
    CB_PROP_F32, /* float, float32 */
    CB_PROP_F64, /* double, float64 */
} cb_prop_type;

/* One extra per-vertex or per-face property (a PLY property other than
 * x, y, z and the face's vertex_indices). Values are kept exactly as read:
 * in their declared type, native byte order, one item per record for a
 * scalar; a list's items back to back, record r's at
 * [list_start[r], list_start[r + 1]). cb_mesh_prop_value reads any as double. */
typedef struct cb_mesh_prop {
    char name[64];           /* as in the file, NUL-terminated */
    cb_prop_type type;       /* of the items */
    cb_prop_type count_type; /* of a list's lengths; CB_PROP_NONE for a scalar */
    size_t *list_start;      /* lists: records + 1 item offsets; NULL for a scalar */
    void *data;              /* the items (records or list_start[records] of them) */
} cb_mesh_prop;

/* Names given to runs of faces (OBJ g, o, usemtl, mtllib). One entry per statement
 * that changed the name, so a name may appear twice; face[f] indexes names. */
typedef struct cb_mesh_names {
    size_t count;
    char **names;   /* count NUL-terminated strings: the statement's text
                     * after the keyword, trimmed */
    uint32_t *face; /* per face as read; CB_NO_INDEX before the first;
                     * NULL when count is 0 */
} cb_mesh_names;

/* A triangle mesh for the methods, with the faces and attributes of the file
 * it came from. Only verts and tris are needed by the engine: a zeroed mesh
 * filled with those two is complete, and every array below may be NULL.
 *
 * Faces as read: face f has corners[face_start[f] .. face_start[f + 1]), in
 * file order, and became triangles tri_first(f) = face_start[f] - 2 f up to
 * face_start[f + 1] - 2 (f + 1) (n - 2 triangles for n corners, in face
 * order). When face_start is NULL the faces are the triangles (face f is
 * triangle f, CB_TRI_AS_READ): readers leave it so for a file of triangles
 * without per-corner attributes, to cost nothing on large scans. Use
 * cb_mesh_face_count and cb_mesh_face to cover both cases. */
typedef struct cb_mesh {
    size_t nverts;
    double *verts; /* 3 * nverts, xyz interleaved, file order */
    size_t ntris;
    uint32_t *tris; /* 3 * ntris, 0-based */
    /* What triangulation did on read (informational). */
    size_t polys_split;     /* polygons with more than 3 corners */
    size_t nonconvex_split; /* of which non-convex (ear-clipped) */

    /* Faces as read (see above); all NULL when the faces are the triangles. */
    size_t nfaces;      /* faces as read; 0 with face_start NULL */
    size_t *face_start; /* nfaces + 1 offsets into corners, face_start[0] = 0 */
    uint32_t *corners;  /* face_start[nfaces] vertex indices */
    uint32_t *tri_face; /* ntris: the face each triangle came from */
    uint8_t *face_rule; /* nfaces cb_tri_rule values */

    /* OBJ texture coordinates (vt) and normals (vn), in their own index
     * spaces as OBJ has them, and each corner's indices into them
     * (CB_NO_INDEX where a corner has none). A corner array is NULL when no
     * corner refers to that attribute; it implies face_start. */
    size_t ntexcoords;
    unsigned texcoord_dim; /* 1..3: the most values a vt line gave */
    double *texcoords;     /* texcoord_dim * ntexcoords (missing values 0) */
    size_t nnormals;
    double *normals;           /* 3 * nnormals, as written (not normalised) */
    uint32_t *corner_texcoord; /* face_start[nfaces] indices, or NULL */
    uint32_t *corner_normal;   /* face_start[nfaces] indices, or NULL */

    /* OBJ face groups (g), objects (o) and materials (usemtl). */
    cb_mesh_names groups, objects, materials;
    /* OBJ material libraries (mtllib), labelling the faces that follow the
     * statement as the names above do (written back before the first). */
    cb_mesh_names mtllibs;

    /* PLY extra properties: one record per vertex, one per face as read
     * (cb_mesh_face_count). Other PLY elements are not kept. */
    size_t nvert_props;
    cb_mesh_prop *vert_props;
    size_t nface_props;
    cb_mesh_prop *face_props;

    /* glTF: the file as read (source_size bytes) and the mesh whose first
     * primitive was read (an index into its meshes). Written as glTF with
     * CB_WRITE_FACES, the file comes back with the positions replaced and
     * everything else passed through. NULL for other formats and with
     * CB_READ_SKIP_ATTRIBUTES. */
    void *source;
    size_t source_size;
    size_t gltf_mesh;
} cb_mesh;

/* Allocates verts and tris (uninitialised) for the given counts; the rest of
 * the mesh is zeroed. */
cb_result cb_mesh_alloc(cb_mesh *m, size_t nverts, size_t ntris);
/* Deep copy of every array; dst must not own memory. */
cb_result cb_mesh_copy(cb_mesh *dst, const cb_mesh *src);
void cb_mesh_free(cb_mesh *m);
/* Faces as read: nfaces, or ntris when the faces are the triangles. */
size_t cb_mesh_face_count(const cb_mesh *m);
/* Face f's corner count; *corners points at its vertex indices in m, in file
 * order; *first_corner (may be NULL) receives the offset of its first corner
 * in the per-corner arrays (3 f when the faces are the triangles). */
size_t cb_mesh_face(const cb_mesh *m, size_t f, const uint32_t **corners, size_t *first_corner);
/* The face triangle t came from. */
size_t cb_mesh_tri_face(const cb_mesh *m, size_t t);
/* The rule that triangulated face f. */
cb_tri_rule cb_mesh_face_rule(const cb_mesh *m, size_t f);
/* Bytes per item of a property type (0 for CB_PROP_NONE). */
size_t cb_prop_type_size(cb_prop_type t);
/* Item i of a property's data (i counts items, not records), as a double
 * (exact for every type). */
double cb_mesh_prop_value(const cb_mesh_prop *p, size_t i);
/* The property named name among n, or NULL. */
const cb_mesh_prop *cb_mesh_prop_find(const cb_mesh_prop *props, size_t n, const char *name);
/* Axis-aligned bounds of all vertices; zeros for an empty mesh. */
void cb_mesh_bbox(const cb_mesh *m, double lo[3], double hi[3]);
/* Length of the bounding-box diagonal. */
double cb_mesh_diagonal(const cb_mesh *m);
/* Bounding-box diagonal of an arbitrary point array (3 * n doubles). */
double cb_points_diagonal(const double *pts, size_t n);

typedef enum cb_format {
    CB_FMT_AUTO = 0,
    CB_FMT_OBJ,
    CB_FMT_OFF,
    CB_FMT_PLY,
    CB_FMT_STL,
    CB_FMT_GLTF, /* glTF 2.0 JSON, buffers embedded as data: URIs */
    CB_FMT_GLB,  /* glTF 2.0 binary container */
} cb_format;

/* "obj", "off", "ply", "stl", "gltf", "glb"; NULL for AUTO/unknown. */
const char *cb_format_name(cb_format f);
/* Parses "obj", "OFF", "model/obj", "application/ply", "model/gltf-binary",
 * "model/gltf+json", ... ; AUTO if unknown. */
cb_format cb_format_from_name(const char *name);
/* From a path's extension (case-insensitive); AUTO if unknown. */
cb_format cb_format_from_path(const char *path);
/* Sniffs content: "glTF" (GLB), a JSON object with "asset" (glTF), "ply\n",
 * "OFF", binary STL size rule, "solid ... facet", otherwise OBJ when it looks
 * like text with v/f lines; AUTO if unknown. */
cb_format cb_format_detect(const void *data, size_t size);

/* cb_read_options.skip bits: what a reader need not keep. */
#define CB_READ_SKIP_FACES                                                    \
    1u                             /* faces as read, tri_face, face_rule, and \
                                    * with them the per-corner attributes and \
                                    * PLY face properties; names then label   \
                                    * the triangles */
#define CB_READ_SKIP_ATTRIBUTES 2u /* texcoords, normals, names, properties */
#define CB_READ_FAN_QUADS                                                  \
    4u /* convex quads fanned from their first corner (CB_TRI_FAN) rather  \
        * than split along the shorter diagonal: triangles that do not     \
        * depend on the positions, so a deformed copy of a model read back \
        * has the rest pose's triangles. For models; cages take the rule. */

typedef struct cb_read_options {
    size_t max_vertices;    /* default 50,000,000 */
    size_t max_faces;       /* default 100,000,000 (after triangulation) */
    size_t max_face_degree; /* corners of one polygon, default 65536 */
    unsigned skip;          /* CB_READ_SKIP_* bits; 0 keeps everything */
    const char *gltf_mesh;  /* glTF: the mesh of this name; NULL: the first */
} cb_read_options;

/* Reads a mesh. fmt AUTO detects from content. name is used in messages.
 * On failure *out is left zeroed and err names file, line/offset, problem. */
cb_result cb_mesh_read_memory(const void *data, size_t size, cb_format fmt, const char *name,
                              const cb_read_options *opt, cb_mesh *out, cb_error *err);
/* Same, from a path; fmt AUTO uses the extension, then the content. */
cb_result cb_mesh_read_file(const char *path, cb_format fmt, const cb_read_options *opt,
                            cb_mesh *out, cb_error *err);

/* Writers: OBJ, OFF (ascii), PLY (binary little endian), glTF and GLB.
 * Vertex order kept. Coordinates are written with round-trip precision
 * (%.17g) in text formats, as floats in glTF (its positions are float32).
 * A mesh read from a glTF and written as glTF or GLB with CB_WRITE_FACES is
 * its source file with the POSITION accessor's values and min / max
 * replaced (with CB_WRITE_NORMALS also the NORMAL accessor's), every other
 * byte of the buffers and of the JSON passed through; otherwise a new file
 * holds the triangles (one mesh, float positions, u32 indices). */
cb_result cb_mesh_write_file(const char *path, cb_format fmt, const cb_mesh *m, cb_error *err);
/* Writes into a malloc'ed buffer (*data, *size); caller frees with free(). */
cb_result cb_mesh_write_memory(cb_format fmt, const cb_mesh *m, void **data, size_t *size,
                               cb_error *err);

/* cb_write_options.flags. Without flags the writers write the triangles
 * only, exactly as cb_mesh_write_memory. */
#define CB_WRITE_FACES                                      \
    1u /* the faces as read instead of the triangles, and   \
        * their attributes: OBJ vt, vn, per-corner indices, \
        * mtllib / o / g / usemtl; PLY extra properties     \
        * (after x, y, z, in their types); OFF polygons */
#define CB_WRITE_NORMALS                                       \
    2u /* the normals recomputed for the positions written, as \
        * cb_mesh_recompute_normals does (on a copy: the mesh  \
        * given is not changed) */

typedef struct cb_write_options {
    unsigned flags; /* CB_WRITE_* bits */
} cb_write_options;

/* The file's normals for the current positions (after a deformation): each
 * normal becomes the unit angle-weighted sum of the unit normals of the
 * faces whose corners use it (Thürmer and Wüthrich 1998; face normals by
 * Newell's method, so polygons need not be planar). OBJ normals keep their
 * per-corner indices: a vertex the file split into several normals (a hard
 * edge) keeps them split, a shared one is a vertex normal. PLY nx/ny/nz
 * float vertex properties become vertex normals. A normal no face with an
 * area uses keeps its value; a mesh without normals is left as it is.
 * CB_ERR_RANGE for a face corner out of range, CB_ERR_NOMEM. */
cb_result cb_mesh_recompute_normals(cb_mesh *m, cb_error *err);
/* Removes the normals: OBJ vn and the per-corner normal indices, PLY nx,
 * ny, nz vertex properties. */
void cb_mesh_drop_normals(cb_mesh *m);

/* As cb_mesh_write_file / cb_mesh_write_memory with options (NULL: none).
 * With CB_WRITE_FACES the face and attribute arrays are checked as the
 * triangles are (CB_ERR_RANGE, CB_ERR_INVALID) and reading the output gives
 * back the same faces, triangles, attributes and properties. */
cb_result cb_mesh_write_file_opt(const char *path, cb_format fmt, const cb_mesh *m,
                                 const cb_write_options *opt, cb_error *err);
cb_result cb_mesh_write_memory_opt(cb_format fmt, const cb_mesh *m, const cb_write_options *opt,
                                   void **data, size_t *size, cb_error *err);

/* ------------------------------------------------------------------------ */
/* Cage validation and inside/outside classification                          */

typedef struct cb_check_options {
    double degenerate_rel;  /* area tolerance relative to diag^2, default 1e-12 */
    int no_fix_orientation; /* nonzero: report an inverted cage, do not flip */
    cb_format numbering;    /* how the reason counts vertices and faces: CB_FMT_OBJ
                               from 1, as OBJ files do ("vertex 12 (1-based, as in
                               the OBJ file)"); other formats and AUTO from 0, and
                               the reason says so. Faces are the faces as read
                               when the cage has them (a polygon's triangles are
                               its face), else its triangles */
} cb_check_options;

typedef struct cb_cage_report {
    size_t nverts, ntris, nedges;
    int closed;                  /* every edge in exactly two triangles */
    size_t boundary_edges;       /* edges in one triangle */
    size_t nonmanifold_edges;    /* edges in more than two triangles */
    size_t nonmanifold_vertices; /* vertices whose fan is not one disc */
    int edge_manifold, vertex_manifold;
    int oriented; /* every interior edge used once each way */
    size_t misoriented_edges;
    double volume; /* signed, after any flip */
    int inverted;  /* the input had negative volume */
    int flipped;   /* ... and it was flipped (reported fix) */
    size_t degenerate_tris;
    size_t duplicate_verts; /* vertices at exactly the position of another */
    size_t unused_verts;
    size_t self_intersections; /* intersecting non-adjacent triangle pairs */
    size_t components;         /* edge-connected triangle components */
    long euler;                /* V - E + F over used vertices */
    long genus;                /* per closed orientable surface, summed; -1 if n/a */
    int ok;                    /* usable as a cage */
    char reason[256];          /* why not, when !ok ("" when ok) */
    /* Filled by cb_cage_check_points / the CLI with --mesh. */
    int has_points;
    size_t inside, outside, on;
    /* Quads among the faces as read and their planarity: a quad's distance
     * from planar is the largest distance of a corner from its best-fit
     * plane (through the corners' centroid, normal to both diagonals: the
     * plane halfway between the diagonal lines, which for a quad is the
     * Newell plane), over its longer diagonal. A quad above
     * CB_QUAD_NONPLANAR_REL is strongly non-planar: its triangulation, and so
     * any triangle method's weights, depend on the diagonal chosen (qmvc
     * uses the bilinear quad itself). Informational: no cage is refused for
     * it. */
    size_t quads;
    size_t nonplanar_quads;     /* above CB_QUAD_NONPLANAR_REL */
    double quad_planarity_max;  /* 0 for no quads */
    size_t quad_planarity_face; /* the face as read where the max is (as
                                   numbered for the file: see numbering) */
} cb_cage_report;

#define CB_QUAD_NONPLANAR_REL 0.05

/* Validates a cage. When the cage is closed, manifold and consistently oriented
 * but inverted, it is flipped in place (unless no_fix_orientation) and
 * report->flipped is set. Returns CB_OK for a usable cage, CB_ERR_CAGE with
 * report->reason (and err) when refused, other codes on internal failure. */
cb_result cb_cage_check(cb_mesh *cage, const cb_check_options *opt, cb_cage_report *report,
                        cb_error *err);

/* The report as a JSON object text (malloc'ed, caller frees; NULL on OOM). */
char *cb_cage_report_json(const cb_cage_report *report);

/* Generalized winding number of a closed triangle mesh at p (1 inside). */
double cb_winding_number(const cb_mesh *cage, const double p[3]);

/* Closest point of the triangles to p (brute force, O(F)). Returns the
 * distance (INFINITY for no triangles); *tri (may be NULL) gets the triangle
 * index and bary (may be NULL) the barycentric coordinates of the closest
 * point in that triangle (each in [0,1], summing to 1). */
double cb_surface_closest(const double *verts, const uint32_t *tris, size_t nt,
                          const double p[3], size_t *tri, double bary[3]);

enum { CB_OUTSIDE = 0, CB_INSIDE = 1, CB_ON = 2 };
/* Classifies n points (3n doubles): ON within tol_rel*diag of the surface,
 * else by winding number. cls may be NULL; counts[3] gets the totals by class. */
cb_result cb_classify_points(const cb_mesh *cage, const double *pts, size_t n, double tol_rel,
                             uint8_t *cls, size_t counts[3], cb_error *err);

/* ------------------------------------------------------------------------ */
/* Binding: weights of every model point with respect to the cage             */

typedef enum cb_method {
    CB_METHOD_NONE = 0,
    CB_METHOD_MVC,
    CB_METHOD_GREEN,
    CB_METHOD_HARMONIC,
    CB_METHOD_IMVC,
    CB_METHOD_QMVC,
} cb_method;

const char *cb_method_name(cb_method m);      /* "mvc", "green", ... */
cb_method cb_method_from_name(const char *s); /* NONE if unknown */

/* The precision vocabulary: cb_precision is what a computation runs in,
 * cb_dtype the element type of weight files and of weights in memory. Zero
 * is 64-bit in both, so a zeroed options struct means double precision. */
typedef enum cb_precision { CB_PREC_FP64 = 0, CB_PREC_FP32 = 1 } cb_precision;
typedef enum cb_dtype { CB_DTYPE_F64 = 0, CB_DTYPE_F32 = 1 } cb_dtype;

/* Dense weights, row-major npoints x ncols. Affine methods: ncols = C
 * (one column per cage vertex). Green: ncols = C + F, phi columns first
 * (one per cage vertex), then psi (one per cage triangle). Stored as
 * doubles in w (dtype CB_DTYPE_F64, the default) or, for binds computed in
 * single precision that ask for it, as floats in wf (CB_DTYPE_F32): half the
 * memory, and on a CPU device half the first-touch cost of the output. Every
 * function that takes cb_weights reads both; cb_weights_row gives a row as
 * doubles either way. */
typedef struct cb_weights {
    cb_method method;
    size_t npoints;
    size_t ncols;
    size_t nphi; /* = C */
    size_t npsi; /* = F for Green, 0 otherwise */
    double *w;   /* CB_DTYPE_F64 storage, else NULL */
    cb_dtype dtype;
    float *wf; /* CB_DTYPE_F32 storage, else NULL */
} cb_weights;

cb_result cb_weights_alloc(cb_weights *w, cb_method m, size_t npoints, size_t nphi,
                           size_t npsi);
/* Same, stored as dt. */
cb_result cb_weights_alloc_as(cb_weights *w, cb_method m, size_t npoints, size_t nphi,
                              size_t npsi, cb_dtype dt);
void cb_weights_free(cb_weights *w);
/* Row r as doubles: a pointer into w->w, or buf (ncols doubles) filled from
 * w->wf. */
const double *cb_weights_row(const cb_weights *w, size_t r, double *buf);
/* Nonzero when the weights hold their data (w or wf, as dtype says). */
int cb_weights_have_data(const cb_weights *w);
/* Stores the weights as dt in place: F64 -> F32 rounds each value to the
 * nearest float (what a float32 file holds), F32 -> F64 is exact. Nothing
 * to do when they are stored so already. CB_ERR_NOMEM leaves w as it was;
 * CB_ERR_INVALID for weights without data. */
cb_result cb_weights_convert(cb_weights *w, cb_dtype dt, cb_error *err);

/* An OpenCL device with its context, queue and compiled programs (see the
 * OpenCL engine section). Use from one thread at a time (one engine per
 * worker thread). */
typedef struct cb_cl_engine cb_cl_engine;

/* Return nonzero to cancel. stage is a static string ("mvc", "green", ...). */
typedef int (*cb_progress_fn)(void *user, const char *stage, size_t done, size_t total);

typedef struct cb_bind_options {
    cb_method method;
    double tol_rel;          /* geometric tolerance relative to the cage's
                                diagonal, in (0, 1), default 1e-10 */
    cb_progress_fn progress; /* may be NULL; called between chunks */
    void *progress_user;
    size_t chunk;     /* points per progress step, default 4096 */
    cb_dtype storage; /* CB_DTYPE_F32: a single-precision device bind
                         keeps its weights as floats (out->wf); other
                         binds store doubles whatever this says */
} cb_bind_options;

/* Double-precision CPU reference, single thread.
 * cage: a validated, outward-oriented closed cage. pts: 3*npts doubles.
 * MVC: out->w rows are normalized mean value coordinates (Ju et al. 2005),
 *      valid inside, outside and on the cage.
 * Green: phi then psi (Lipman et al. 2008, Urago's closed form), exterior
 *      points extended across a face so that every point reproduces itself.
 * On error or cancel *out is left zeroed. */
cb_result cb_bind_cpu(const cb_mesh *cage, const double *pts, size_t npts,
                      const cb_bind_options *opt, cb_weights *out, cb_error *err);

/* One point, MVC: writes nv normalized weights into w. tol is absolute.
 * unnorm, dist may be NULL; else they receive the unnormalized weights and
 * the distances |v_i - p| (what interior-distance MVC needs). Returns 0, or
 * 1 when p was on the cage surface (w is then the exact surface
 * interpolation and unnorm is unset). */
int cb_mvc_point(const double *cverts, size_t nv, const uint32_t *tris, size_t nt,
                 const double p[3], double tol, double *w, double *unnorm, double *dist);

/* Quad mean value coordinates (Thiery, Memari, Boubekeur 2018), fp64 CPU
 * reference, single thread: out->method = CB_METHOD_QMVC, one column per
 * cage vertex, rows normalized. The cage's faces as read decide: each convex
 * quad is the bilinear patch through its corners (its weights the
 * quad-MVC integral, evaluated by adaptive Gauss-Legendre quadrature on the
 * patch to about 1e-10 relative, then linear precision restored exactly),
 * other faces use their triangles as MVC does; a cage of triangles gets
 * exactly cb_bind_cpu's MVC. Points on the cage get the surface
 * interpolation (bilinear on a quad), points outside the signed integrals
 * normalized, as MVC. opt may be NULL (defaults; opt->method is not read).
 * On error or cancel *out is left zeroed. */
cb_result cb_bind_qmvc(const cb_mesh *cage, const double *pts, size_t npts,
                       const cb_bind_options *opt, cb_weights *out, cb_error *err);

/* One point, Green: writes nv phi and nt psi values (raw, no exterior
 * extension). Face normals are outward unit normals of the triangles. */
void cb_green_point(const double *cverts, size_t nv, const uint32_t *tris, size_t nt,
                    const double p[3], double tol, double *phi, double *psi);

/* ------------------------------------------------------------------------ */
/* Deformation                                                                */

typedef struct cb_deform_options {
    int displacement; /* nonzero: p' = p + W (V' - V) (needs rest points) */
} cb_deform_options;

/* Deforms with nframes deformed cages at once.
 * rest_cage: the cage the weights were computed on (its triangles, and its
 *            rest positions for Green stretch factors and displacement).
 * deformed:  nframes * C * 3 doubles.
 * rest_pts:  npoints * 3 doubles, needed only with displacement.
 * out:       nframes * npoints * 3 doubles, caller-allocated.
 * Affine methods: p' = W V'. Green: p' = Phi V' + Psi (s .* N'), with s the
 * per-face stretch of Lipman et al. Float weights (CB_DTYPE_F32) are read as
 * floats: up to 4 frames the product is accumulated in double (the result of
 * the same values held as doubles, to double rounding); more frames take an
 * fp32 product (sgemm), within about 1e-6 of the deformed model's extent of
 * that result. */
cb_result cb_deform(const cb_weights *w, const cb_mesh *rest_cage, const double *deformed,
                    size_t nframes, const double *rest_pts, const cb_deform_options *opt,
                    double *out, cb_error *err);

/* Green helpers: outward unit normals (3*F) of a cage with given vertex
 * positions, and per-face stretch factors s_j between rest and deformed. */
void cb_face_normals(const double *verts, const uint32_t *tris, size_t nt, double *normals);
void cb_green_stretch(const double *rest, const double *deformed, const uint32_t *tris,
                      size_t nt, double *s);

/* ------------------------------------------------------------------------ */
/* Measures (docs/REFERENCES.md: thesis ch. 5) and binding quality           */

typedef struct cb_histogram {
    double lo, hi; /* range of the bins */
    size_t nbins;
    size_t *counts; /* nbins entries */
} cb_histogram;

typedef struct cb_measures {
    double area;
    double volume; /* signed, divergence theorem */
    size_t nverts;
    double *gauss;        /* per vertex angle defect, 2pi - sum(angles) */
    size_t nedges;        /* interior edges (two triangles) */
    double *dihedral_cos; /* per interior edge, n1 . n2 */
    uint32_t *edges;      /* 2 * nedges vertex pairs (a < b), sorted */
} cb_measures;

cb_result cb_measure(const cb_mesh *m, cb_measures *out, cb_error *err);
void cb_measures_free(cb_measures *m);
/* Histogram of n values into nbins over [lo, hi] (values clamped). */
cb_result cb_histogram_make(const double *v, size_t n, double lo, double hi, size_t nbins,
                            cb_histogram *h);
void cb_histogram_free(cb_histogram *h);

typedef struct cb_quality {
    size_t npoints;
    double diag;                      /* model bounding-box diagonal */
    double err_mean, err_max;         /* |p - sum w v| (Green: + psi n) */
    double err_mean_rel, err_max_rel; /* divided by diag */
    double pou_max;                   /* max |sum_i w_i - 1| (phi for Green) */
    double min_weight;
    double neg_share;                   /* share of negative entries */
    double neg_mass_mean, neg_mass_max; /* per point sum of |negative w| */
    size_t outside;                     /* points outside the cage (winding number) */
    size_t on;                          /* points on the cage surface */
} cb_quality;

/* The quality report as a JSON object text (malloc'ed; NULL on OOM). */
char *cb_quality_json(const cb_quality *q);

/* Rest-pose quality of weights for pts (3*npts) against cage, measured on
 * the values as stored (floats for CB_DTYPE_F32 weights): to report on what a
 * file holds, cb_weights_convert the weights to the file's dtype first. */
cb_result cb_quality_compute(const cb_weights *w, const cb_mesh *cage, const double *pts,
                             size_t npts, cb_quality *q, cb_error *err);

/* ------------------------------------------------------------------------ */
/* Weight files: NumPy .npy and a JSON sidecar                                */

/* Builds a .npy header (version 1.0, or 2.0 when it does not fit) for a
 * little-endian C-order array; writes it into buf (cap >= 192 is enough for
 * any shape of up to 3 dimensions, 128 for dimensions below 10^9; CB_ERR_LIMIT
 * when cap is too small). *len gets the header size (a multiple of 64). */
cb_result cb_npy_header(cb_dtype dt, const size_t *shape, int ndim, char *buf, size_t cap,
                        size_t *len);
/* Writes data (product of shape doubles, converted to dt) as .npy. */
cb_result cb_npy_write(const char *path, cb_dtype dt, const double *data, const size_t *shape,
                       int ndim, cb_error *err);
/* Writes weights (either storage) as an npoints x ncols .npy of dt. */
cb_result cb_npy_write_weights(const char *path, cb_dtype dt, const cb_weights *w,
                               cb_error *err);
/* A .npy written element by element, as the rows of a streamed bind come:
 * open writes the header into PATH.tmp; write appends n elements of dt
 * (more than the shape holds is CB_ERR_MISMATCH); commit checks the count,
 * closes and renames PATH.tmp over PATH, and frees w whatever it returns;
 * abort (NULL is fine) closes, removes PATH.tmp and frees w. On error after
 * open, call abort: nothing is left behind. */
typedef struct cb_npy_writer cb_npy_writer;
cb_result cb_npy_writer_open(const char *path, cb_dtype dt, const size_t *shape, int ndim,
                             cb_npy_writer **out, cb_error *err);
cb_result cb_npy_writer_write(cb_npy_writer *w, const void *data, size_t n, cb_error *err);
cb_result cb_npy_writer_commit(cb_npy_writer *w, cb_error *err);
void cb_npy_writer_abort(cb_npy_writer *w);
/* Reads a .npy of '<f4', '<f8', '>f4', '>f8' (C or Fortran order, ndim 1..3)
 * into a malloc'ed double array. shape gets up to 3 dims, *ndim the count. */
cb_result cb_npy_read_memory(const void *data, size_t size, const char *name, double **out,
                             size_t shape[3], int *ndim, cb_dtype *dt, cb_error *err);
cb_result cb_npy_read(const char *path, double **out, size_t shape[3], int *ndim, cb_dtype *dt,
                      cb_error *err);

/* Content hash "sha256:<64 hex>" of bytes or of a file (out: 72 bytes). */
void cb_sha256_hex(const void *data, size_t size, char out[72]);
cb_result cb_sha256_file(const char *path, char out[72], cb_error *err);
/* The geometry id "sha256:<hex>" of a mesh as read (out: 72 bytes): the
 * positions bit for bit, in file order, and with with_faces the faces as
 * read (corner counts and indices, before any orientation fix). The same
 * geometry from another file (another format, a comment, other attributes)
 * has the same id. Binding ids are made of geometry ids. */
cb_result cb_mesh_geometry_id(const cb_mesh *m, int with_faces, char out[72], cb_error *err);

/* What a weight file's JSON sidecar records. */
typedef struct cb_binding_meta {
    cb_method method;
    const char *params_json; /* JSON object text of method parameters, or NULL */
    const char *engine;      /* "cpu-fp64", "opencl-fp32", ... */
    char mesh_hash[72];
    char cage_hash[72];
    const cb_mesh *cage; /* embedded (vertices and triangles) */
    size_t npoints, nphi, npsi;
    cb_dtype dtype;
    const cb_quality *quality;         /* may be NULL */
    const cb_cage_report *cage_report; /* may be NULL */
    /* Sparse (CSR .npz) weights: "sparse": {"threshold", "nnz"} from the
     * report; NULL for dense weights. */
    const struct cb_sparse_report *sparse;
    const char *precision;    /* "fp32" | "fp64" as asked for; NULL leaves it out */
    const char *binding;      /* the binding id; NULL leaves it out */
    const char *quality_json; /* the quality as a JSON object, used when quality is NULL */
    const char *report_json;  /* the method's own report (a JSON object), or NULL */
    const char *version;      /* the release that computed the weights; NULL: CB_VERSION */
} cb_binding_meta;

/* The sidecar as JSON text (*out malloc'ed, free with free()): format,
 * format_version, version (CB_VERSION), weights_version, binding, method,
 * precision, engine, params, dtype, points, columns, mesh, cage (vertices
 * and the triangles the weights use), green (the rest-pose terms of the
 * stretch factors), quality, report, cage_report. docs/formats.md. */
cb_result cb_sidecar_json(const cb_binding_meta *meta, char **out, cb_error *err);
/* Writes the sidecar JSON (atomically: a temp file renamed). */
cb_result cb_sidecar_write(const char *path, const cb_binding_meta *meta, cb_error *err);
/* Writes sidecar text made elsewhere (a server's), after checking it as
 * cb_sidecar_read does; extra members are kept. */
cb_result cb_sidecar_write_json(const char *path, const char *text, cb_error *err);
/* Reads a sidecar: fills method, counts, hashes and the embedded cage
 * (cage_out owns its memory; free with cb_mesh_free). */
cb_result cb_sidecar_read(const char *path, cb_method *method, size_t *npoints, size_t *nphi,
                          size_t *npsi, cb_mesh *cage_out, char mesh_hash[72],
                          char cage_hash[72], cb_error *err);
/* The sidecar path for a weights path: "w.npy" -> "w.json" (else appends). */
void cb_sidecar_path(const char *weights_path, char *out, size_t cap);

/* ------------------------------------------------------------------------ */
/* OpenCL engine                                                              */

typedef struct cb_cl_device_info {
    unsigned index; /* position in cb_cl_list_devices order */
    char platform[128];
    char name[128];
    char vendor[128];
    char driver_version[64];
    char cl_version[64];
    int is_gpu;
    unsigned compute_units;
    unsigned long long global_mem, max_alloc; /* bytes */
    int fp64; /* cl_khr_fp64 (or an OpenCL >= 1.2 double config) */
} cb_cl_device_info;

/* All OpenCL devices of all platforms; *out is malloc'ed (free with free()).
 * No platform is not an error: *n = 0. */
cb_result cb_cl_list_devices(cb_cl_device_info **out, size_t *n, cb_error *err);

typedef struct cb_cl_options {
    const char *device;     /* NULL: first GPU, else first device; "N": index
                               in cb_cl_list_devices order; else a substring
                               of the device name (case-insensitive) */
    const char *cache_dir;  /* NULL: $CAGEBIND_CACHE_DIR or ~/.cache/cagebind */
    const char *kernel_dir; /* NULL: $CAGEBIND_KERNEL_DIR or the embedded sources */
} cb_cl_options;

/* Programs are built lazily per precision (or by cb_cl_engine_warm). */
cb_result cb_cl_engine_create(const cb_cl_options *opt, cb_cl_engine **out, cb_error *err);
void cb_cl_engine_free(cb_cl_engine *e);
const cb_cl_device_info *cb_cl_engine_device(const cb_cl_engine *e);
/* Builds the programs of precision p and runs a tiny bind of each method,
 * so that the first real request pays no compile time. */
cb_result cb_cl_engine_warm(cb_cl_engine *e, cb_precision p, cb_error *err);

/* Same contract as cb_bind_cpu (MVC and Green; QMVC on a device is
 * cb_bind_method's, with an engine in the run options). Regular points are computed
 * on the device; points the kernel flags as near a cage vertex, edge or face
 * (thresholds depend on prec) and Green's exterior points are computed on
 * the host with the fp64 reference. fp64 on a device without it is
 * CB_ERR_UNSUPPORTED. Progress is reported between chunks of points; a
 * cancel returns CB_ERR_CANCELED with *out zeroed. */
cb_result cb_bind_cl(cb_cl_engine *e, const cb_mesh *cage, const double *pts, size_t npts,
                     const cb_bind_options *opt, cb_precision prec, cb_weights *out,
                     cb_error *err);

/* Same contract as cb_deform, computed on the device in precision prec. */
cb_result cb_deform_cl(cb_cl_engine *e, const cb_weights *w, const cb_mesh *rest_cage,
                       const double *deformed, size_t nframes, const double *rest_pts,
                       const cb_deform_options *opt, cb_precision prec, double *out,
                       cb_error *err);

/* ------------------------------------------------------------------------ */
/* Harmonic coordinates                                                       */

/* Harmonic coordinates (Joshi et al. 2007; thesis §2.3.2, §3.2; see
 * docs/REFERENCES.md): one Laplace problem per cage vertex on a regular grid
 * around the cage, all cage vertices solved together (grid values fp32,
 * cell-major with the functions contiguous), model points sampled
 * trilinearly. */
typedef enum cb_harmonic_solver {
    CB_SOLVER_MULTIGRID = 0, /* V-cycles, red-black Gauss-Seidel smoothing
                                (partly over-relaxed; CPU threads or OpenCL
                                device) */
    CB_SOLVER_CG,            /* conjugate gradients (Jacobi-preconditioned:
                                the 7-point diagonal is constant) */
    CB_SOLVER_JACOBI         /* plain Jacobi averaging, as in the thesis */
} cb_harmonic_solver;

/* Where the grid meets the cage (cb_harmonic_options.boundary). */
typedef enum cb_harmonic_boundary {
    CB_BOUNDARY_HAT = 0, /* whole cells: the cells a cage face passes through
                            hold the hat functions at the closest cage point
                            (the thesis); weights >= 0 (maximum principle) */
    CB_BOUNDARY_LINEAR,  /* whole cells, each value corrected (over the
                            triangle's vertex neighbourhood) to reproduce the
                            cell centre: linear precision up to the solver
                            tolerance, weights slightly negative at most */
    CB_BOUNDARY_SUBCELL  /* sub-cell: every grid edge that crosses the cage
                            ends at the crossing, with the cage's values
                            there (the face's own interpolant); second order
                            in the cell size, linear precision up to the
                            solver tolerance, weights >= 0 (docs/REFERENCES.md,
                            T3) */
} cb_harmonic_boundary;

typedef struct cb_harmonic_options {
    int resolution;   /* cells along the longest side, default 64, 16..256 */
    double tolerance; /* relative residual |r|/|r0|, default 1e-6,
                         [1e-12, 0.1] */
    cb_harmonic_solver solver;
    int max_iterations;            /* V-cycles / CG iterations / sweeps; default
                                      100 / 5000 / 100000 */
    size_t max_memory;             /* bytes, default 2 GiB; CB_ERR_LIMIT above */
    int exact_correction;          /* nonzero: smallest weighted change restoring
                                      sum w = 1 and sum w v = p
                                      (docs/REFERENCES.md, T1). The method
                                      registry's default (cb_method_params_init:
                                      the CLI, the daemon) is 1; a zeroed struct
                                      keeps the grid values (0) */
    cb_cl_engine *cl_engine;       /* run the multigrid or Jacobi
                                      solve on that OpenCL device (kernels/harmonic.cl,
                                      fp32 grid values; report on_device = 1); CG has
                                      no device version: CB_ERR_UNSUPPORTED. NULL: CPU.
                                      Classification, boundary values and sampling
                                      stay on the CPU either way. */
    cb_harmonic_boundary boundary; /* see the enum; a zeroed struct: hat. The
                                      method registry's default
                                      (cb_method_params_init: the CLI, the
                                      daemon) is CB_BOUNDARY_SUBCELL */
    cb_progress_fn progress;       /* stage "harmonic", done/total iterations */
    void *progress_user;
    int threads; /* CPU solver threads; 0: all online cores (at
                    most 16); the device solver ignores it */
} cb_harmonic_options;

typedef struct cb_harmonic_report {
    int nx, ny, nz; /* grid cells per axis (margin included) */
    double cell;    /* cell edge length */
    size_t cells_interior, cells_boundary, cells_exterior;
    size_t memory_bytes;         /* estimate of the solver's memory */
    int levels;                  /* multigrid levels (1 for CG / Jacobi) */
    int iterations;              /* V-cycles / CG iterations / sweeps */
    double fine_sweeps;          /* work in fine-grid sweep equivalents */
    double residual;             /* final relative residual */
    double max_change;           /* thesis criterion: largest change of a grid
                                    value in the last fine sweep */
    int thesis_stop_iteration;   /* Jacobi: first sweep whose largest change
                                    fell below 1e-6 (thesis stop), else -1 */
    double thesis_stop_residual; /* relative residual at that sweep */
    size_t outside_points;       /* points outside the cage or on it, or in
                                    exterior cells: given the cage's hat values
                                    at their nearest cage point */
    double drift_max;            /* max |sum w - 1| before renormalization */
    double recon_err_max_rel;    /* max |sum w v - p| / point diagonal, before
                                    any exact correction */
    double t_classify, t_boundary, t_solve, t_sample; /* seconds */
    int on_device;                                    /* the solve ran on the OpenCL engine */
    int threads; /* CPU solver threads used (0 on the device) */
} cb_harmonic_report;

/* Harmonic coordinates of npts points (3*npts doubles) in a closed,
 * outward-oriented cage. out->w: npts x C, rows summing to one.
 * CB_ERR_INVALID: options out of range or no interior grid cell;
 * CB_ERR_CAGE: cage not closed; CB_ERR_LIMIT: the grid would need more than
 * max_memory (the report then holds the dims and the estimate).
 * rep may be NULL. On error *out is left zeroed. */
cb_result cb_bind_harmonic(const cb_mesh *cage, const double *pts, size_t npts,
                           const cb_harmonic_options *opt, cb_weights *out,
                           cb_harmonic_report *rep, cb_error *err);
/* Bytes cb_bind_harmonic's memory estimate (report.memory_bytes, checked
 * against max_memory) can reach for these inputs, before the grid is
 * classified: every cell counted as an unknown, so never below it. The
 * grid's values are cells x cage vertices x 4 bytes, plus the coarse levels
 * and the npts x C weights. 0 when opt or the cage is out of range. */
double cb_harmonic_memory_bound(const cb_mesh *cage, size_t npts,
                                const cb_harmonic_options *opt);

/* ------------------------------------------------------------------------ */
/* Interior-distance mean value coordinates                                   */
/* Thesis ch. 4 (docs/REFERENCES.md), after Rustamov, Lipman, Funkhouser,
 * "Interior distance using barycentric coordinates" (SGP 2009): MVC whose
 * 1/|v_i - p| factor uses an interior distance propagated from cage-surface
 * distances by MDS. */

typedef enum cb_imvc_distance {
    CB_IMVC_EDGES = 0, /* shortest paths along cage edges (the thesis) */
    CB_IMVC_SURFACE    /* shortest paths through Steiner points on the faces:
                          approaches the surface geodesic as subdiv grows */
} cb_imvc_distance;

typedef enum cb_imvc_correction {
    CB_IMVC_EXACT = 0, /* least change (weighted by |w|) restoring partition
                          of unity and linear precision: a 4x4 solve */
    CB_IMVC_THESIS,    /* w <- w - omega(eps), eq. (4-12): weights then sum
                          to ZERO, so translating the cage does not
                          translate the model; kept for comparison only */
    CB_IMVC_NONE       /* normalized modified weights, no correction */
} cb_imvc_correction;

typedef struct cb_imvc_options {
    cb_imvc_distance distance;
    cb_imvc_correction correction;
    int surface_subdiv;      /* SURFACE: segments per cage edge, default 4 */
    double tol_rel;          /* as cb_bind_options.tol_rel, default 1e-10 */
    int no_euclidean_bound;  /* nonzero: use the interior distance as is (the
                                thesis); default raises it to |v_i - p| where
                                it comes out shorter, as no path is */
    cb_progress_fn progress; /* stage "imvc", called between chunks */
    void *progress_user;
    cb_cl_engine *cl_engine;   /* the weights of each chunk come from the
                                  device: its MVC kernel (points it flags from
                                  cb_mvc_point), then the product Lambda D, the
                                  modified weights and the correction; NULL = CPU */
    cb_precision cl_precision; /* of the kernel when cl_engine is set
                                  (zero: CB_PREC_FP64) */
} cb_imvc_options;

typedef struct cb_imvc_report {
    size_t negative_eigenvalues; /* of the MDS Gram matrix -1/2 J D J */
    double negative_eig_mass;    /* sum |negative eig| / sum |eig| */
    size_t clamped;              /* entries with interior d^2 <= floor */
    size_t raised;               /* entries raised to the Euclidean bound */
    size_t surface_points;       /* on the cage: plain MVC interpolation */
    /* Rest-pose reconstruction |sum w v - p| (and relative to the points'
     * bounding-box diagonal) before and after the correction. */
    double err_before_mean, err_before_max;
    double err_before_mean_rel, err_before_max_rel;
    double err_after_mean, err_after_max;
    double pou_after_max; /* max |sum w - 1| after the correction */
    double t_distances, t_mvc, t_product, t_correction; /* seconds */
    double t_transfer; /* seconds moving rows between host and device (OpenCL) */
} cb_imvc_report;

/* Cage vertex-to-vertex distances along the surface (not squared): D gets
 * C*C doubles, symmetric, zero diagonal. subdiv is used by SURFACE only
 * (<= 0: 4). A cage whose vertices are not all connected by its edges
 * (several components, unused vertices) is CB_ERR_CAGE. */
cb_result cb_cage_distances(const cb_mesh *cage, cb_imvc_distance kind, int subdiv, double *D,
                            cb_error *err);

/* Interior-distance MVC weights (out->method = CB_METHOD_IMVC, C columns),
 * fp64 on the CPU, or on the OpenCL engine when opt->cl_engine is set (MVC,
 * the interior distances and the correction; the points its MVC kernel
 * hands back get cb_mvc_point, rows stored as doubles). Points on
 * the cage keep the MVC surface interpolation; exterior points are treated as interior ones.
 * rep may be NULL. On error or cancel *out is left zeroed. */
cb_result cb_bind_imvc(const cb_mesh *cage, const double *pts, size_t npts,
                       const cb_imvc_options *opt, cb_weights *out, cb_imvc_report *rep,
                       cb_error *err);

/* ------------------------------------------------------------------------ */
/* Sparse weights                                                             */

/* Compressed sparse rows, SciPy's layout: row r holds data/indices
 * [indptr[r], indptr[r+1]). */
typedef struct cb_sparse_weights {
    cb_method method;
    size_t nrows, ncols, nnz;
    int64_t *indptr;  /* nrows + 1 */
    int32_t *indices; /* nnz, increasing within a row */
    double *data;     /* nnz */
} cb_sparse_weights;

typedef struct cb_sparse_report {
    double kept_share;        /* nnz / (nrows * ncols) */
    double dropped_mass_max;  /* max per row of sum |dropped w| */
    double recon_err_max;     /* max |sum w v - p| after dropping (needs pts) */
    double recon_err_max_rel; /* ... divided by the points' diagonal */
    double threshold;         /* entries with |w| >= threshold were kept */
    size_t nnz;               /* entries kept */
} cb_sparse_report;

/* Drops entries with |w| < threshold and renormalizes each row to the sum it
 * had (one for affine weights). Only affine weights (npsi == 0) are accepted.
 * cage and pts may be NULL; when both are given the report holds the
 * reconstruction error of the sparse weights. rep may be NULL. A row whose
 * kept entries sum to zero keeps its largest entry. */
cb_result cb_weights_sparsify(const cb_weights *w, double threshold, const cb_mesh *cage,
                              const double *pts, cb_sparse_weights *out, cb_sparse_report *rep,
                              cb_error *err);
void cb_sparse_weights_free(cb_sparse_weights *s);
/* Rounds s->data to the values a file of dtype dt holds (CB_DTYPE_F32: the
 * nearest float; CB_DTYPE_F64: unchanged), so that what is measured on s is
 * what cb_npz_write_csr writes. */
void cb_sparse_weights_round(cb_sparse_weights *s, cb_dtype dt);
/* cb_quality_compute's figures for sparse affine weights (s->ncols ==
 * cage->nverts), the dropped entries counting as zeros. CB_ERR_INVALID /
 * CB_ERR_RANGE for a CSR structure that does not hold together. */
cb_result cb_quality_compute_sparse(const cb_sparse_weights *s, const cb_mesh *cage,
                                    const double *pts, size_t npts, cb_quality *q,
                                    cb_error *err);
/* cb_deform for sparse affine weights (s->ncols == rest_cage->nverts), on the
 * CPU: p' = W V', or p + W (V' - V) with opt->displacement. Same arguments
 * and layout as cb_deform; a CSR structure that does not hold together is
 * CB_ERR_INVALID / CB_ERR_RANGE. */
cb_result cb_deform_sparse(const cb_sparse_weights *s, const cb_mesh *rest_cage,
                           const double *deformed, size_t nframes, const double *rest_pts,
                           const cb_deform_options *opt, double *out, cb_error *err);

/* Writes s as a SciPy CSR .npz (scipy.sparse.load_npz): an uncompressed zip
 * of data.npy (<f8 or <f4 by dt), indices.npy (<i4), indptr.npy (<i8),
 * format.npy (b'csr') and shape.npy (<i8, 2). */
cb_result cb_npz_write_csr(const char *path, const cb_sparse_weights *s, cb_dtype dt,
                           cb_error *err);
/* Reads a SciPy CSR .npz (that layout, its members stored uncompressed: what
 * cb_npz_write_csr and scipy.sparse.save_npz(compressed=False) write) into
 * *out (method CB_METHOD_NONE: the sidecar says which); *dt (may be NULL)
 * gets data.npy's element type. A deflated member is CB_ERR_UNSUPPORTED
 * with the way out; a structure that does not hold together (indptr not
 * from 0 to nnz, decreasing, a column out of range) CB_ERR_FORMAT or
 * CB_ERR_RANGE, naming the file. On error *out is left zeroed. */
cb_result cb_npz_read_csr(const char *path, cb_sparse_weights *out, cb_dtype *dt,
                          cb_error *err);
cb_result cb_npz_read_csr_memory(const void *data, size_t size, const char *name,
                                 cb_sparse_weights *out, cb_dtype *dt, cb_error *err);

/* ------------------------------------------------------------------------ */
/* Methods and their parameters                                               */
/* One table names every method's parameters: the command line, the daemon's
 * JSON, the binding id, the sidecar and the option structs all come from it. */

typedef enum cb_param_type {
    CB_PARAM_INT = 0, /* an integer */
    CB_PARAM_NUMBER,  /* a real number (JSON integers are accepted) */
    CB_PARAM_CHOICE   /* one of a list of names */
} cb_param_type;

/* cb_param_spec.flags */
enum {
    /* In the canonical form (and so in the binding id) only when given: a
     * parameter added after binding ids were handed out leaves them alone. */
    CB_PARAM_CANON_IF_GIVEN = 1,
    /* An option of the command-line bind's output, not of the weights: no
     * JSON key, never in the canonical form. */
    CB_PARAM_CLI_ONLY = 2
};

typedef struct cb_param_spec {
    const char *name; /* the JSON key, e.g. "resolution" */
    const char *flag; /* the command-line flag, e.g. "--resolution" */
    cb_param_type type;
    double def;             /* INT, NUMBER: the default; CHOICE: its index */
    double lo, hi;          /* INT, NUMBER: the valid range ... */
    int lo_open, hi_open;   /* ... nonzero: that end excluded */
    const char *choices[6]; /* CHOICE: NULL-terminated; the index is the
                               option's enum value */
    const char *range;      /* as messages spell it: "an integer in 16..256" */
    const char *help;       /* one line */
    unsigned flags;         /* CB_PARAM_* */
} cb_param_spec;

typedef struct cb_method_spec {
    cb_method method;
    const char *name;    /* cb_method_name(method) */
    const char *summary; /* one line */
    size_t nparams;      /* cb_method_param(s, i) for i < nparams */
} cb_method_spec;

/* The methods in table order (i < cb_method_count()), or by enum; NULL for
 * an index out of range or CB_METHOD_NONE. */
size_t cb_method_count(void);
const cb_method_spec *cb_method_spec_at(size_t i);
const cb_method_spec *cb_method_spec_of(cb_method m);
/* Parameter i of a method (NULL when i >= s->nparams). */
const cb_param_spec *cb_method_param(const cb_method_spec *s, size_t i);
/* Index of the parameter named name (JSON key or flag) in s, or -1. */
int cb_method_param_find(const cb_method_spec *s, const char *name);

#define CB_MAX_PARAMS 16

/* A method's parameter values. value[i] belongs to spec->params[i]: the
 * number, or a CHOICE's index; a parameter not given holds its default. */
typedef struct cb_method_params {
    cb_method method;
    unsigned given; /* bit i: params[i] was given */
    double value[CB_MAX_PARAMS];
} cb_method_params;

/* Every parameter at its default, none given. CB_ERR_INVALID for NONE. */
cb_result cb_method_params_init(cb_method_params *p, cb_method m, cb_error *err);
/* Sets the parameter whose flag (or name) is flag from command-line text.
 * CB_ERR_UNSUPPORTED: the method has no such parameter (the message names
 * the methods that do); CB_ERR_INVALID: "--flag must be RANGE, not 'text'". */
cb_result cb_method_param_set(cb_method_params *p, const char *flag, const char *text,
                              cb_error *err);
/* Value of the parameter named name: 1 given, 0 default, -1 no such
 * parameter (value untouched). value may be NULL. */
int cb_method_param_get(const cb_method_params *p, const char *name, double *value);

/* cb_method_params_from_json flags */
enum {
    /* Ignore unknown keys and bad values (they keep the default): for text
     * the daemon validated and stored itself. */
    CB_PARAMS_LENIENT = 1
};
/* Reads a JSON object text (NULL or "": {}) strictly. CB_ERR_UNSUPPORTED:
 * an unknown key, "unknown parameter 'k' (params.k) for method m (known:
 * a, b)"; CB_ERR_INVALID: a bad value, "params.k must be RANGE";
 * CB_ERR_PARSE: not a JSON object. The first offending key in document
 * order is named. */
cb_result cb_method_params_from_json(cb_method_params *p, cb_method m, const char *json,
                                     unsigned flags, cb_error *err);

typedef enum cb_params_form {
    CB_PARAMS_CANONICAL = 0, /* compact, sorted keys: what the binding id
                                hashes. Every parameter, at its default when
                                not given, except CB_PARAM_CANON_IF_GIVEN ones
                                not given; numbers as reals */
    CB_PARAMS_SIDECAR,       /* the same members in table order */
    CB_PARAMS_GIVEN          /* only the given parameters, table order */
} cb_params_form;
/* The parameters as a JSON object text (malloc'ed; NULL on OOM). Command-
 * line-only parameters are never included. */
char *cb_method_params_json(const cb_method_params *p, cb_params_form form);

/* The binding id "sha256:<hex>" (out: 72 bytes) of the model's geometry id
 * (positions), the cage's (positions and faces), a method name, a precision
 * name, the canonical params text and CB_WEIGHTS_VERSION: the same inputs
 * give the same id in every release that computes the same weights. */
void cb_binding_id(const char *mesh, const char *cage, const char *method,
                   const char *precision, const char *canonical_params, char out[72]);
/* The binding id releases up to 0.1.0 handed out (out: 72 bytes), of the
 * mesh's and the cage's file ids: a server finds bindings stored under it. */
void cb_binding_id_v1(const char *mesh_file, const char *cage_file, const char *method,
                      const char *precision, const char *canonical_params, char out[72]);

/* Fills the option fields the parameters stand for (bind: tol_rel; harmonic,
 * imvc: their method's fields); NULL structs are skipped, other fields are
 * left as they are. A CB_PARAM_CANON_IF_GIVEN parameter not given leaves
 * its field alone (zero: the library's default, the same value). */
void cb_method_params_apply(const cb_method_params *p, cb_bind_options *bind,
                            cb_harmonic_options *harmonic, cb_imvc_options *imvc);

/* How cb_bind_method runs a bind. Zero: the CPU, default chunking. */
typedef struct cb_run_options {
    cb_cl_engine *engine;    /* NULL: the CPU reference; else the device
                                (harmonic: its solve; imvc: its MVC part) */
    cb_precision precision;  /* of the device kernels (mvc, green, imvc) */
    cb_dtype storage;        /* as cb_bind_options.storage */
    cb_progress_fn progress; /* may be NULL */
    void *progress_user;
    size_t chunk; /* mvc, green: points per progress step (and per chunk of
                     cb_bind_stream; every method there) */
} cb_run_options;

/* What a bind reports beyond its weights, by method. */
typedef struct cb_bind_reports {
    cb_method method;
    cb_harmonic_report harmonic; /* method harmonic */
    cb_imvc_report imvc;         /* method imvc */
} cb_bind_reports;

/* Binds with any method of the table: cb_bind_cpu / cb_bind_cl for mvc and
 * green, cb_bind_harmonic, cb_bind_imvc, with p's options. rep may be NULL.
 * Same results and errors as those functions; no fallback between engines
 * (the caller chooses). On error *out is left zeroed. */
cb_result cb_bind_method(const cb_mesh *cage, const double *pts, size_t npts,
                         const cb_method_params *p, const cb_run_options *run, cb_weights *out,
                         cb_bind_reports *rep, cb_error *err);

/* A streamed bind's destination: the rows go to the sink a chunk at a time,
 * in order, while the next chunk is being computed, so that no npoints x
 * ncols matrix is ever held (mvc and green; harmonic and imvc compute their
 * weights in memory first, then hand them over the same way). */
typedef struct cb_row_sink {
    /* May be NULL. Called once, before any rows, with the weights' shape
     * (method, npoints, ncols, nphi, npsi, dtype; no data). A result other
     * than CB_OK stops the bind with it (fill err to say why). */
    cb_result (*begin)(void *user, const cb_weights *shape, cb_error *err);
    /* Rows [first, first + count): count x ncols values of dtype, row-major,
     * valid during the call only. Every row comes exactly once, first
     * increasing. A result other than CB_OK stops the bind with it. */
    cb_result (*rows)(void *user, size_t first, size_t count, const void *data, cb_error *err);
    void *user;
    cb_dtype dtype;      /* of the rows handed over (f64 rows of an fp32 bind
                            are its floats widened; f32 rows of an fp64 bind
                            the doubles rounded once) */
    cb_quality *quality; /* NULL, or filled on success with cb_quality_compute's
                            figures of the rows as handed over */
} cb_row_sink;

/* cb_bind_method with the rows handed to sink instead of stored: the same
 * values, bit for bit, as cb_bind_method then cb_weights_convert to
 * sink->dtype. run->chunk sets the points per chunk (mvc, green: the device
 * buffers stay below a few tens of MiB whatever it is); a cancel from
 * run->progress returns CB_ERR_CANCELED after some rows may have been
 * handed over: the caller discards them. rep may be NULL. */
cb_result cb_bind_stream(const cb_mesh *cage, const double *pts, size_t npts,
                         const cb_method_params *p, const cb_run_options *run,
                         const cb_row_sink *sink, cb_bind_reports *rep, cb_error *err);

/* One JSON object text (malloc'ed; NULL on OOM) of a bind's reports: the
 * quality figures at the top level (when q), a "harmonic" or "imvc" object
 * by rep->method (when rep), a "sparse" object (when s). A figure that is
 * NaN or infinite (does not apply) is null. */
char *cb_bind_report_json(const cb_quality *q, const cb_bind_reports *rep,
                          const cb_sparse_report *s);

/* ------------------------------------------------------------------------ */
/* 2D cages, coordinates in the plane and image warping                      */

/* A closed polygon, one outer boundary, in pixel coordinates of an image:
 * origin at the top-left corner, x to the right, y down, the centre of the
 * pixel in row i, column j at (j + 0.5, i + 0.5). After cb_cage2d_check its
 * signed area (shoelace, in these coordinates) is positive. */
typedef struct cb_cage2d {
    size_t n;   /* vertices (= edges: vertex i to vertex i + 1 mod n) */
    double *xy; /* 2 * n */
} cb_cage2d;

typedef enum cb_cage2d_format {
    CB_CAGE2D_AUTO = 0, /* sniffed: '{' JSON, '<' SVG, otherwise text */
    CB_CAGE2D_TEXT,     /* a vertex count, then one "x y" per line */
    CB_CAGE2D_JSON,     /* {"vertices": [[x, y], ...]} */
    CB_CAGE2D_SVG       /* the first <polygon points> or <path d> (M L H V Z) */
} cb_cage2d_format;

/* Most vertices a 2D cage may have (CB_ERR_LIMIT above). */
#define CB_CAGE2D_MAX_VERTS 16384

/* Reads a 2D cage; name labels errors (file and line). A last vertex equal
 * to the first is dropped (the polygon is closed by definition); an SVG
 * path must end with Z or at its start. On failure *out is zeroed. Errors:
 * CB_ERR_PARSE, CB_ERR_TRUNCATED (fewer vertices than the count),
 * CB_ERR_NONFINITE, CB_ERR_LIMIT, CB_ERR_FORMAT (an SVG without a polygon
 * or path, a curve segment), CB_ERR_NOMEM, CB_ERR_IO. */
cb_result cb_cage2d_read_memory(const void *data, size_t size, cb_cage2d_format fmt,
                                const char *name, cb_cage2d *out, cb_error *err);
cb_result cb_cage2d_read_file(const char *path, cb_cage2d_format fmt, cb_cage2d *out,
                              cb_error *err);
/* Format from the extension (.json, .svg, otherwise text). */
cb_cage2d_format cb_cage2d_format_from_path(const char *path);
void cb_cage2d_free(cb_cage2d *c);
/* A deep copy; CB_ERR_NOMEM. */
cb_result cb_cage2d_copy(const cb_cage2d *src, cb_cage2d *dst, cb_error *err);
/* Reverses the vertex order (vertex i becomes vertex n - 1 - i), as
 * cb_cage2d_check does to a cage that turns negatively: apply it to a
 * deformed copy of such a cage too. */
void cb_cage2d_reverse(cb_cage2d *c);
/* For a cage drawn y-up: y becomes height - y (height of the image). */
void cb_cage2d_flip_y(cb_cage2d *c, double height);

typedef struct cb_cage2d_report {
    size_t nverts;
    double area;               /* signed, after any flip */
    int flipped;               /* the input turned the other way: reversed */
    size_t degenerate_edges;   /* zero length, or turning back on the previous one */
    size_t self_intersections; /* intersecting pairs of non-adjacent edges */
    int ok;
    char reason[256]; /* why refused, "" when ok */
} cb_cage2d_report;

/* Validates a 2D cage with exact predicates: at least 3 vertices, no
 * degenerate edge, simple (no two non-adjacent edges touch), non-zero area;
 * reverses it in place when its area is negative (report->flipped).
 * CB_OK for a usable cage, CB_ERR_CAGE (report->reason) otherwise. */
cb_result cb_cage2d_check(cb_cage2d *c, cb_cage2d_report *report, cb_error *err);

/* Mean value coordinates (Floater 2003; Hormann & Floater 2006 for
 * arbitrary polygons): w must hold npts * cage->n doubles (row per point).
 * Defined everywhere in the plane: inside, outside (signed weights) and on
 * the boundary (linear along an edge, exact at a vertex). */
cb_result cb_mvc2d(const cb_cage2d *cage, const double *pts, size_t npts, double *w,
                   cb_error *err);

/* Green coordinates in the plane (Lipman, Levin & Cohen-Or 2008): phi holds
 * npts * n vertex coordinates, psi npts * n edge coordinates (edge j from
 * vertex j to j + 1). A point outside the cage gets the extension across
 * its nearest edge (op. cit. §3.4), so the map is continuous through that
 * edge. */
cb_result cb_green2d(const cb_cage2d *cage, const double *pts, size_t npts, double *phi,
                     double *psi, cb_error *err);
/* The Green map of npts points: out[p] = sum phi v'_i + sum psi s_j n'_j,
 * n'_j the outward unit normal of the deformed edge j and s_j its length
 * over the rest length. out holds 2 * npts doubles. CB_ERR_MISMATCH for
 * cages of different sizes, CB_ERR_NOMEM. */
cb_result cb_green2d_apply(const cb_cage2d *rest, const cb_cage2d *deformed, const double *phi,
                           const double *psi, size_t npts, double *out, cb_error *err);

/* Harmonic coordinates on a regular grid of nx * ny nodes, node (i, j) at
 * (x0 + i * h, y0 + j * h): the Laplace equation inside the cage with the
 * cage's piecewise linear hat functions on its boundary (Joshi et al. 2007),
 * solved by a cascadic multigrid of Gauss-Seidel sweeps until the largest
 * update is below tol (default 1e-6). w holds nx * ny * n doubles (row per
 * node); nodes outside the cage get the values of the nearest boundary
 * point, so weights are in [0, 1] everywhere and sum to 1. */
typedef struct cb_grid2d {
    size_t nx, ny;
    double x0, y0, h;
} cb_grid2d;
cb_result cb_harmonic2d(const cb_cage2d *cage, const cb_grid2d *grid, double tol, double *w,
                        cb_error *err);

/* Images: interleaved channels, 8 or 16 bits (16-bit samples native-endian
 * uint16_t), rows top to bottom. */
typedef struct cb_image {
    size_t width, height;
    int channels; /* 1 grey, 2 grey + alpha, 3 RGB, 4 RGBA */
    int depth;    /* 8 or 16 */
    void *pixels; /* width * height * channels * depth / 8 bytes */
    void *icc;    /* colour profile (PNG iCCP, JPEG APP2), or NULL */
    size_t icc_size;
    char *icc_name; /* the PNG profile name, or NULL */
} cb_image;

#define CB_IMAGE_MAX_PIXELS_DEFAULT ((size_t)256 << 20)

/* Reads a PNG (8 or 16 bit; palettes expanded) or a JPEG (8 bit, grey or
 * RGB; CMYK refused), sniffed from its first bytes. A header with more
 * than max_pixels pixels (0: the default, 256 Mi) is CB_ERR_LIMIT before
 * any pixel is decoded. Errors: CB_ERR_FORMAT, CB_ERR_PARSE (a damaged
 * file), CB_ERR_LIMIT, CB_ERR_NOMEM, CB_ERR_IO. */
cb_result cb_image_read_memory(const void *data, size_t size, const char *name,
                               size_t max_pixels, cb_image *out, cb_error *err);
cb_result cb_image_read_file(const char *path, size_t max_pixels, cb_image *out, cb_error *err);
/* PNG with the profile when the image has one; *data malloc'ed. */
cb_result cb_image_write_png_memory(const cb_image *img, void **data, size_t *size,
                                    cb_error *err);
/* PNG or, for a .jpg / .jpeg path and an 8-bit image, JPEG (quality 92;
 * alpha dropped). Written to PATH.tmp, then renamed. */
cb_result cb_image_write_file(const char *path, const cb_image *img, cb_error *err);
void cb_image_free(cb_image *img);

typedef enum cb_method2d { CB_2D_MVC = 0, CB_2D_GREEN, CB_2D_HARMONIC } cb_method2d;
/* "mvc", "green", "harmonic"; -1 for another name. */
int cb_method2d_from_name(const char *name);
const char *cb_method2d_name(cb_method2d m);

/* Moves npts points (2 * npts doubles in, the same out) by coordinates of
 * the rest cage applied to the deformed one: how the warp computes its grid
 * on an engine other than the CPU reference. */
typedef cb_result (*cb_map2d_fn)(void *user, cb_method2d method, const cb_cage2d *rest,
                                 const cb_cage2d *deformed, const double *pts, size_t npts,
                                 double *out, cb_error *err);

/* The same on an OpenCL device (kernels/plane.cl; fp32 or fp64), MVC and
 * Green only (CB_ERR_UNSUPPORTED otherwise): points the kernel finds near a
 * vertex or an edge are computed by the fp64 reference. */
cb_result cb_map2d_cl(cb_cl_engine *engine, cb_precision precision, cb_method2d method,
                      const cb_cage2d *rest, const cb_cage2d *deformed, const double *pts,
                      size_t npts, double *out, cb_error *err);
/* cb_map2d_cl as a cb_map2d_fn, its user a cb_map2d_cl_ctx. */
typedef struct cb_map2d_cl_ctx {
    cb_cl_engine *engine;
    cb_precision precision;
} cb_map2d_cl_ctx;
cb_result cb_map2d_cl_fn(void *user, cb_method2d method, const cb_cage2d *rest,
                         const cb_cage2d *deformed, const double *pts, size_t npts, double *out,
                         cb_error *err);

typedef struct cb_warp_options {
    cb_method2d method;
    double grid;         /* cell size in pixels, default 4 */
    int backward;        /* per output pixel, Newton inversion of the grid map */
    int keep_outside;    /* pixels outside the cage kept; otherwise transparent */
    double harmonic_tol; /* default 1e-6 */
    cb_map2d_fn map;     /* mvc and green on another engine; NULL: the CPU */
    void *map_user;
} cb_warp_options;

/* The warped grid against the rest grid (thesis ch. 5 in the plane): over
 * the cells whose four nodes are inside the cage. */
typedef struct cb_grid2d_measures {
    size_t cells;
    double area_ratio_mean, area_ratio_min, area_ratio_max;
    double angle_dev_mean, angle_dev_max; /* |corner angle - 90 deg|, degrees */
} cb_grid2d_measures;

typedef struct cb_warp_stats {
    cb_grid2d grid;
    double coords_s, raster_s; /* seconds: coordinates at the nodes, drawing */
    cb_grid2d_measures measures;
} cb_warp_stats;

/* Warps an image by the cage pair (thesis §3.4): coordinates at the nodes
 * of a grid over the image, the nodes moved by the deformed cage, each
 * moved cell drawn from its rest cell with bilinear sampling. The output has
 * the input's size, depth and profile; without keep_outside it gains an
 * alpha channel, zero outside the image of the cage. stats may be NULL.
 * Errors: CB_ERR_MISMATCH (cages of different sizes), CB_ERR_INVALID,
 * CB_ERR_LIMIT, CB_ERR_NOMEM. */
cb_result cb_warp_image(const cb_image *in, const cb_cage2d *rest, const cb_cage2d *deformed,
                        const cb_warp_options *opt, cb_image *out, cb_warp_stats *stats,
                        cb_error *err);

/* Measures of a moved grid (2 * nx * ny node positions) against its rest
 * grid; a cell counts when mask is NULL or its four nodes are set in mask. */
void cb_grid2d_measure(const double *rest, const double *moved, size_t nx, size_t ny,
                       const unsigned char *mask, cb_grid2d_measures *m);

#if defined(__GNUC__) && __GNUC__ >= 4
#pragma GCC visibility pop
#endif

#ifdef __cplusplus
}
#endif
#endif /* CAGEBIND_H */

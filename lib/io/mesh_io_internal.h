/* Shared by the mesh readers and writers. Not installed. Every reader feeds
 * a cbio_builder: it owns the growing vertex and triangle arrays, the faces
 * as read and their attributes, enforces the cb_read_options limits and
 * triangulates polygons, so each format only has to tokenize. */
#ifndef CB_MESH_IO_INTERNAL_H
#define CB_MESH_IO_INTERNAL_H

#include "core/internal.h"

#include <stddef.h>
#include <stdint.h>

#define CBIO_DEFAULT_MAX_VERTICES 50000000u
#define CBIO_DEFAULT_MAX_FACES 100000000u
#define CBIO_DEFAULT_MAX_DEGREE 65536u

/* Scratch space reused by cbio_triangulate across polygons. */
typedef struct cbio_tri_scratch {
    size_t cap;
    double *uv;   /* 2 * cap: polygon projected into its best-fit plane */
    size_t *next; /* cap: ear clipping's circular list */
    size_t *prev;
    unsigned char *reflex;
} cbio_tri_scratch;

/* Growing per-face name labels (OBJ g, o, usemtl, mtllib). */
typedef struct cbio_names {
    cb_mesh_names n;
    size_t namecap, facecap;
    uint32_t cur; /* label of the faces that follow; CB_NO_INDEX at first */
} cbio_names;

/* Per-property read state next to the cb_mesh_prop it fills. */
typedef struct cbio_prop_fill {
    size_t nrec;        /* records appended */
    size_t nitems, cap; /* items in data, capacity in items */
    size_t rcap;        /* lists: capacity of list_start */
} cbio_prop_fill;

enum { CBIO_VERT = 0, CBIO_FACE = 1 };

typedef struct cbio_builder {
    const char *name; /* for messages; never NULL */
    cb_error *err;
    size_t max_v, max_f, max_deg;
    unsigned skip; /* cb_read_options.skip */
    double *verts;
    size_t nv, vcap;
    uint32_t *tris;
    size_t nt, tcap;
    size_t polys_split, nonconvex_split;
    uint32_t *poly;    /* one face's corners, as the readers collect them */
    uint32_t *poly_vt; /* OBJ: their texcoord and normal indices (polycap) */
    uint32_t *poly_vn;
    size_t polycap;
    char *line; /* OBJ: a logical line joined across '\' continuations */
    size_t linecap;
    cbio_tri_scratch ts;

    /* Faces as read. Until the first polygon or attributed corner the faces
     * are the triangles and nothing is stored; then the arrays below are
     * filled for the faces so far and kept from there on. */
    size_t nf; /* faces so far */
    int faces_on;
    size_t *fstart; /* fcap + 1 */
    uint8_t *frule; /* fcap */
    size_t fcap;
    uint32_t *corners; /* ccap, as are ctex and cnrm */
    uint32_t *ctex, *cnrm;
    size_t ncorners, ccap;
    uint32_t *tri_face; /* tcap once faces_on */

    /* OBJ attributes; texcoords stored 3 per entry until cbio_finish. */
    double *tex, *nrm;
    size_t ntex, texcap, nnrm, nrmcap;
    unsigned texdim;
    cbio_names groups, objects, materials, mtllibs;

    /* PLY extra properties, [CBIO_VERT] and [CBIO_FACE]. */
    cb_mesh_prop *props[2];
    cbio_prop_fill *fill[2];
    size_t nprops[2];
} cbio_builder;

void cbio_init(cbio_builder *b, const char *name, const cb_read_options *opt, cb_error *err);
void cbio_release(cbio_builder *b);
/* Fills err with b's file name and the given position (line > 0 for text,
 * offset >= 0 for binary) and returns code. */
cb_result cbio_fail(cbio_builder *b, cb_result code, long line, long long off, const char *fmt,
                    ...) CB_PRINTF(5, 6);
/* Capacity hints; callers have already bounded the counts by the input size. */
cb_result cbio_reserve(cbio_builder *b, size_t nv, size_t nt);
/* Appends a vertex: CB_ERR_NONFINITE, CB_ERR_LIMIT or CB_ERR_NOMEM on failure. */
cb_result cbio_vertex(cbio_builder *b, double x, double y, double z, long line, long long off);
/* Makes room for n polygon corners in b->poly, poly_vt and poly_vn
 * (CB_ERR_LIMIT above max_deg). */
cb_result cbio_poly_room(cbio_builder *b, size_t n, long line, long long off);
/* Appends polygon idx[0..n) (indices already checked < nv), triangulated. */
cb_result cbio_face(cbio_builder *b, const uint32_t *idx, size_t n, long line, long long off);
/* Same, with each corner's texcoord and normal index (CB_NO_INDEX for none;
 * vt or vn NULL when no corner has one; indices already checked). */
cb_result cbio_face_attr(cbio_builder *b, const uint32_t *idx, const uint32_t *vt,
                         const uint32_t *vn, size_t n, long line, long long off);
/* OBJ attributes: a texture coordinate of dim (1..3) values, a normal. */
cb_result cbio_texcoord(cbio_builder *b, const double *uvw, unsigned dim, long line);
cb_result cbio_normal(cbio_builder *b, const double *n, long line);
/* Sets the name of the faces that follow (text [s, e), already trimmed). */
cb_result cbio_set_name(cbio_builder *b, cbio_names *names, const char *s, const char *e,
                        long line);
/* Declares an extra property of kind CBIO_VERT or CBIO_FACE (count_type
 * CB_PROP_NONE for a scalar) with room for nrec scalar records; returns its
 * slot or -1 after reporting CB_ERR_NOMEM. */
int cbio_prop_add(cbio_builder *b, int kind, const char *name, cb_prop_type type,
                  cb_prop_type count_type, size_t nrec, long line, long long off);
/* Appends one item to property slot (the next scalar record, or the current
 * list's next item). */
cb_result cbio_prop_item(cbio_builder *b, int kind, int slot, long long i, double d);
/* Lists: starts the next record (its items follow through cbio_prop_item). */
cb_result cbio_prop_list(cbio_builder *b, int kind, int slot);
/* Moves everything into out (which becomes the caller's). */
cb_result cbio_finish(cbio_builder *b, cb_mesh *out);

/* Triangulates polygon idx[0..n), n >= 4, into out (3 * (n - 2) indices).
 * Convex quads (in the plane of their Newell normal) are split along their
 * shorter diagonal (fanned like the others with fan_quads), other convex
 * polygons become a fan from idx[0]; others
 * are ear-clipped. Returns CB_TRI_DIAGONAL, CB_TRI_FAN or CB_TRI_EAR, or -1
 * when scratch allocation failed. */
int cbio_triangulate(const double *verts, const uint32_t *idx, size_t n, int fan_quads,
                     uint32_t *out, cbio_tri_scratch *s);
void cbio_tri_scratch_free(cbio_tri_scratch *s);

/* Text helpers. The input is not NUL-terminated: everything takes an end. */
typedef struct cbio_text {
    const char *p, *end;
    long line; /* number of the line last returned / being read */
} cbio_text;

int cbio_is_space(char c);
/* Next physical line [*ls, *le), newline and trailing '\r' removed; 0 at end. */
int cbio_next_line(cbio_text *t, const char **ls, const char **le);
/* Next whitespace-separated token in [*p, end); 0 when none. */
int cbio_token(const char **p, const char *end, const char **ts, const char **te);
/* Next token across lines (t->line follows the newlines); 0 at end. */
int cbio_stream_token(cbio_text *t, const char **ts, const char **te);
/* 0 on success, -1 malformed; *v may be non-finite (callers decide). */
int cbio_parse_double(const char *ts, const char *te, double *v);
/* 0 on success, -1 malformed, -2 magnitude above 2^62. */
int cbio_parse_ll(const char *ts, const char *te, long long *v);
int cbio_token_is(const char *ts, const char *te, const char *word);
int cbio_token_is_nocase(const char *ts, const char *te, const char *word);
/* [ST][C][N][4][n]OFF: a Geomview OFF header keyword. */
int cbio_is_off_keyword(const char *s, size_t n);
/* Line number (1-based) of byte pos, for messages about binary junk. */
long cbio_line_of(const char *data, const char *pos);

cb_result cbio_read_obj(const char *data, size_t size, cbio_builder *b);
cb_result cbio_read_off(const char *data, size_t size, cbio_builder *b);
cb_result cbio_read_ply(const char *data, size_t size, cbio_builder *b);
cb_result cbio_read_stl(const char *data, size_t size, cbio_builder *b);
/* glTF (glb: the data must be a GLB container): the first primitive of the
 * mesh named mesh_name (NULL: of the first mesh), whose index goes to
 * *mesh_index. */
cb_result cbio_read_gltf(const char *data, size_t size, int glb, const char *mesh_name,
                         cbio_builder *b, size_t *mesh_index);
/* fmt CB_FMT_GLTF or CB_FMT_GLB; m already checked. */
cb_result cbio_write_gltf(cb_format fmt, const cb_mesh *m, unsigned flags, void **data,
                          size_t *size, cb_error *err);

#endif

/* What the REST API tests (tests/test_api_*.c) share: a real daemon
 * (cbd_server_start on port 0, its own temporary data directory) driven over
 * loopback with libcurl, request helpers, and per-test fixture uploads.
 * Linked into the API test binaries only; include after <cmocka.h>.
 *
 * Every test sets up the state it needs, so any one of them passes alone:
 *   CB_TEST_FILTER='deform_*' build/release/tests/test_api_deform
 * (a cmocka pattern, '*' and '?'; CB_TEST_SKIP skips the tests it matches). */
#ifndef CB_API_HARNESS_H
#define CB_API_HARNESS_H

#include <stddef.h>

#include <jansson.h>

#include "../../server/cbd.h"
#include "cagebind.h"

/* ------------------------------------------------------------------ HTTP */

typedef struct resp {
    long status;
    char *body;
    size_t len;
    char *hdrs;
    size_t hlen;
    int curl_rc;
} resp;

/* Base URL of the server under test ("http://127.0.0.1:PORT"): set by
 * server_up, put back by server_down; change it only before client threads
 * start. */
extern char g_base[64];
/* A header line every request sends besides h1 and h2 ("Authorization:
 * Bearer ..."), "" for none; change it only while no client thread runs. */
extern char g_auth[256];

/* One request to g_base + path; h1 and h2 are extra header lines (or NULL).
 * "Expect:" is sent empty unless h1 is an Expect header. A body without a
 * Content-Type line in h1/h2 is sent as application/json to POST
 * /v1/bindings and without any Content-Type elsewhere. Free with resp_free. */
resp http(const char *method, const char *path, const void *body, size_t len, const char *h1,
          const char *h2);
void resp_free(resp *r);
/* Value of a response header (copied into out), NULL when absent. */
const char *header(const resp *r, const char *name, char *out, size_t cap);
json_t *body_json(const resp *r);
/* Asserts an RFC 9457 problem with this status and a slug in its type;
 * returns its JSON (the caller's to json_decref). */
json_t *assert_problem(const resp *r, long status, const char *slug);
const char *detail_of(json_t *o);
const char *jstr(json_t *o, const char *k);

/* --------------------------------------------------------------- servers */

typedef struct server_ctx {
    cbd_server *srv;
    char dir[256];
    cbd_config cfg;
    char prev_base[64]; /* g_base when server_init ran, back at server_down */
} server_ctx;

/* Defaults, port 0, a fresh data directory under /tmp, warnings only. */
void server_init(server_ctx *s, const char *engine, int workers);
/* Starts s->cfg, points g_base at it, waits until it is ready. */
void server_up(server_ctx *s);
/* Stops it (the data directory is removed when remove != 0). */
void server_down(server_ctx *s, int remove);
void rm_rf(const char *dir);

/* The daemon a test file's group shares ("auto" engine, 2 workers): group
 * setup and teardown for cmocka_run_group_tests_name. Tests on it create
 * their own objects (api_pair) and never rely on another test's. */
extern server_ctx api_main;
int api_main_setup(void **state);
int api_main_teardown(void **state);

/* Call first and last in main: libcurl's global state and the test filter
 * from CB_TEST_FILTER / CB_TEST_SKIP. */
void api_init(void);
void api_done(void);

/* ------------------------------------------------------------- test data */

/* The mesh as OBJ text ("v" and "f" lines; malloc'ed, length in *len).
 * Asserts nothing, so client threads may call it. */
char *obj_text(const cb_mesh *m, size_t *len);
/* n points in [-h, h]^3 as an OBJ with one triangle (the first corners);
 * m receives the mesh (the caller frees it). */
char *points_obj(size_t n, double h, unsigned long long seed, cb_mesh *m, size_t *len);

/* The fixture pair: a cube cage [-1, 1]^3 (8 vertices, 12 triangles) and an
 * icosphere of radius 0.5 inside it (42 vertices, 80 triangles), as OBJ text
 * that starts with a comment naming the test. The icosphere's radius differs
 * from 0.5 by less than 1e-6, by the test's name: content ids and geometry
 * (and with it binding ids) are the test's own, so tests sharing a daemon
 * never share an upload or a binding. */
typedef struct api_pair {
    cb_mesh cage, mesh;
    char *cage_obj, *mesh_obj; /* what is uploaded */
    size_t cage_len, mesh_len;
    char cage_id[80], mesh_id[80];
} api_pair;
void pair_make(api_pair *p, const char *name);
/* pair_make, then both uploads, each expected to be new (201). */
void pair_setup(api_pair *p, const char *name);
void pair_free(api_pair *p);

/* Uploads OBJ text to route (/v1/meshes, /v1/cages), asserts the status and
 * copies the id. */
void upload(const char *route, const char *text, size_t len, long expect, char id[80]);
/* POST /v1/bindings; returns the status, copies the job id and Location. */
int post_binding(const char *mesh, const char *cage, const char *method, const char *precision,
                 const char *params, char job[64], char loc[256]);
/* Binds the pair's mesh to its cage (202), waits for the job to succeed and
 * copies the binding id. */
void bind_done(const api_pair *p, const char *method, const char *precision, const char *params,
               char binding[80]);
/* Posts a binding body without precision and returns the response JSON
 * (status in *status, Location in loc when not NULL). */
json_t *post_binding_json(const api_pair *p, const char *method, const char *params,
                          long *status, char loc[256]);
/* Polls a job until it leaves queued/running; returns its JSON (NULL when
 * the job is gone or the timeout passed). */
json_t *wait_job(const char *job, double timeout);
/* GET /v1/bindings/BINDING/weights + query. */
resp get_weights(const char *binding, const char *query, const char *h1);
/* DELETE /v1/WHAT/ID, expecting 204. */
void delete_path(const char *what, const char *id);

/* GET first, then every "next" URL of a listing ({"KEY": [...], "next"}),
 * checking that each page holds at most limit items (exactly limit when
 * another follows) and that its Link rel=next header is the "next" URL.
 * Returns all items in order (the caller's to json_decref). */
json_t *list_all(const char *first, const char *key, size_t limit);
/* Index of the item with this id in a JSON array, or -1. */
long index_of(json_t *arr, const char *id);

/* Checks a v1/v2 .npy header (magic, 64-byte alignment, descr and shape
 * text); returns the data offset. */
size_t npy_check(const char *data, size_t len, const char *descr, const char *shape);

#endif

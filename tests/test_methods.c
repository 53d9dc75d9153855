/* The method registry: canonical params and binding ids pinned to what the
 * daemon handed out before the registry existed, strict JSON and flag
 * parsing with the daemon's messages, one valid range per parameter in the
 * registry and the library, the option structs it fills, the one bind entry
 * point, the one report JSON, and docs/openapi.yaml's bind request: params tied to
 * method, each method's parameter schema the registry's. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fixtures.h"

#include <jansson.h>

static const char MESH_ID[] = "sha256:"
                              "111111111111111111111111111111111111111111111111111111111111111"
                              "1";
static const char CAGE_ID[] = "sha256:"
                              "222222222222222222222222222222222222222222222222222222222222222"
                              "2";

/* Computed with the daemon's own canonical_params and binding_id before
 * they moved into the registry: these ids are in stores out there (the
 * server still finds bindings under them, cb_binding_id_v1). */
static const struct {
    const char *method, *params, *precision, *canonical, *id;
} pinned[] = {
    {"mvc", "{}", "fp64", "{}",
     "sha256:5e27e0461da4b22cf70642be1fe96db525f1b659c5e5bc0b49ef80466897ba4f"},
    {"green", "{}", "fp32", "{}",
     "sha256:552738e370b79fb89dd4a4474021388ac0c1ae7371e8fea188ae5be047c850bf"},
    {"mvc", "{\"tol_rel\":1e-9}", "fp64", "{\"tol_rel\":1.0000000000000001e-9}",
     "sha256:9888cb68d3517c8aaffeafbfbd7ae014abea19114b93ecc556ae6af51e1cae0a"},
    {"mvc", "{\"tol_rel\":1e-10}", "fp64", "{\"tol_rel\":1e-10}",
     "sha256:9f10542ebb8dd4c2344355f794d34fec17ba5a0ec7984f40c18ec8c77ea30454"},
    {"green", "{\"tol_rel\":3e-10}", "fp64", "{\"tol_rel\":3e-10}",
     "sha256:8ea8abb79684b0b1a4e0aebe8738f8d161b7842b333a976851e436778a3f2b1c"},
    {"harmonic", "{\"boundary\":\"hat\",\"correction\":\"none\"}", "fp64",
     "{\"boundary\":\"hat\",\"correction\":\"none\",\"resolution\":64,\"solver\":\"multigrid\","
     "\"tolerance\":9.9999999999999995e-7}",
     "sha256:c32bb5f8e7a35f504f98723596f4c0643deb69c35df78a7a07ef48f71530cc47"},
    {"harmonic",
     "{\"resolution\":64,\"tolerance\":1e-6,\"solver\":\"multigrid\",\"boundary\":\"hat\","
     "\"correction\":\"none\"}",
     "fp64",
     "{\"boundary\":\"hat\",\"correction\":\"none\",\"resolution\":64,\"solver\":\"multigrid\","
     "\"tolerance\":9.9999999999999995e-7}",
     "sha256:c32bb5f8e7a35f504f98723596f4c0643deb69c35df78a7a07ef48f71530cc47"},
    {"harmonic",
     "{\"resolution\":32,\"tolerance\":1e-8,\"solver\":\"cg\",\"boundary\":\"hat\","
     "\"correction\":\"none\"}",
     "fp32",
     "{\"boundary\":\"hat\",\"correction\":\"none\",\"resolution\":32,\"solver\":\"cg\","
     "\"tolerance\":1e-8}",
     "sha256:4f9f77c3951b61eb2e2563b6b1cf2ea1e6e3470ef00a80355b42f8126488f60d"},
    {"harmonic", "{\"tolerance\":1e-12,\"boundary\":\"hat\",\"correction\":\"none\"}", "fp64",
     "{\"boundary\":\"hat\",\"correction\":\"none\",\"resolution\":64,\"solver\":\"multigrid\","
     "\"tolerance\":9.9999999999999998e-13}",
     "sha256:542a14a1fa6a60cc33c327e577c03fae49520c9118df4a44f1ce6183f527b902"},
    {"harmonic", "{\"tolerance\":0.1,\"boundary\":\"hat\",\"correction\":\"none\"}", "fp64",
     "{\"boundary\":\"hat\",\"correction\":\"none\",\"resolution\":64,\"solver\":\"multigrid\","
     "\"tolerance\":0.10000000000000001}",
     "sha256:24730bd914396cd7dec2fab00735bcd2674e5d2a08db8cfe066444424718be94"},
    {"harmonic", "{\"boundary\":\"linear\",\"correction\":\"exact\",\"resolution\":256}",
     "fp64",
     "{\"boundary\":\"linear\",\"correction\":\"exact\",\"resolution\":256,\"solver\":"
     "\"multigrid\",\"tolerance\":9.9999999999999995e-7}",
     "sha256:d96125ee2abff099f6d6a1f86e2c3094c01420005e9fd091e5e8ea6dc3612a96"},
    /* the defaults since the sub-cell boundary and the exact correction */
    {"harmonic", "{}", "fp64",
     "{\"boundary\":\"subcell\",\"correction\":\"exact\",\"resolution\":64,\"solver\":"
     "\"multigrid\",\"tolerance\":9.9999999999999995e-7}",
     "sha256:27492f12d1519d676a987d3395ad8ef4c7efbd1eb46e8ab08d3c625b1a3b51e1"},
    {"imvc", "{}", "fp64", "{\"correction\":\"exact\",\"distance\":\"edges\"}",
     "sha256:2ba3011eaa897967beb48406043a4e994bffee9735860fe1fe882216da597857"},
    {"imvc", "{\"distance\":\"edges\",\"correction\":\"exact\"}", "fp64",
     "{\"correction\":\"exact\",\"distance\":\"edges\"}",
     "sha256:2ba3011eaa897967beb48406043a4e994bffee9735860fe1fe882216da597857"},
    {"imvc", "{\"distance\":\"surface\",\"correction\":\"thesis\"}", "fp32",
     "{\"correction\":\"thesis\",\"distance\":\"surface\"}",
     "sha256:8e5d7b0f5c9e6381a3f285b99a6a1b0fb643b431154f5ff0165fd3774e9bbb96"},
    {"imvc", "{\"correction\":\"none\"}", "fp64",
     "{\"correction\":\"none\",\"distance\":\"edges\"}",
     "sha256:8703972605f92b34f867af6bf34a9633585e0e70754dcb3467a3efad59b0690a"},
};

static void canonical_params_and_binding_ids_are_those_handed_out_before(void **state)
{
    (void)state;
    for (size_t i = 0; i < sizeof pinned / sizeof pinned[0]; i++) {
        cb_method_params p;
        cb_error err;
        cb_method m = cb_method_from_name(pinned[i].method);
        assert_int_equal(cb_method_params_from_json(&p, m, pinned[i].params, 0, &err), CB_OK);
        char *canon = cb_method_params_json(&p, CB_PARAMS_CANONICAL);
        assert_non_null(canon);
        assert_string_equal(canon, pinned[i].canonical);
        char id[72];
        cb_binding_id_v1(MESH_ID, CAGE_ID, pinned[i].method, pinned[i].precision, canon, id);
        assert_string_equal(id, pinned[i].id);
        free(canon);
    }
}

static void an_integer_given_for_a_number_is_canonically_a_real(void **state)
{
    (void)state;
    cb_method_params a, b;
    cb_error err;
    /* No integer lies in tol_rel's (0, 1) or tolerance's [1e-12, 0.1]; the
     * rule still holds for the real that equals an integer's value. */
    assert_int_equal(cb_method_params_from_json(&a, CB_METHOD_MVC, "{\"tol_rel\":1}", 0, &err),
                     CB_ERR_INVALID);
    assert_string_equal(err.message, "params.tol_rel must be a number in (0, 1)");
    assert_int_equal(
        cb_method_params_from_json(&a, CB_METHOD_MVC, "{\"tol_rel\":5e-1}", 0, &err), CB_OK);
    assert_int_equal(
        cb_method_params_from_json(&b, CB_METHOD_MVC, "{\"tol_rel\":0.5}", 0, &err), CB_OK);
    char *ca = cb_method_params_json(&a, CB_PARAMS_CANONICAL);
    char *cb = cb_method_params_json(&b, CB_PARAMS_CANONICAL);
    assert_string_equal(ca, "{\"tol_rel\":0.5}");
    assert_string_equal(ca, cb);
    free(ca);
    free(cb);
    /* A real with an integer's value is no integer for resolution. */
    assert_int_equal(
        cb_method_params_from_json(&a, CB_METHOD_HARMONIC, "{\"resolution\":32.0}", 0, &err),
        CB_ERR_INVALID);
    assert_string_equal(err.message, "params.resolution must be an integer in 16..256");
}

static void json_params_are_strict_and_name_the_key(void **state)
{
    (void)state;
    static const struct {
        const char *method, *params;
        cb_result r;
        const char *message;
    } cases[] = {
        {"mvc", "{\"k\":1}", CB_ERR_UNSUPPORTED,
         "unknown parameter 'k' (params.k) for method mvc (known: tol_rel)"},
        {"mvc", "{\"sparse\":0.1}", CB_ERR_UNSUPPORTED,
         "unknown parameter 'sparse' (params.sparse) for method mvc (known: tol_rel)"},
        {"green", "{\"--tol-rel\":0.1}", CB_ERR_UNSUPPORTED,
         "unknown parameter '--tol-rel' (params.--tol-rel) for method green (known: tol_rel)"},
        {"harmonic", "{\"resolution\":8}", CB_ERR_INVALID,
         "params.resolution must be an integer in 16..256"},
        {"harmonic", "{\"resolution\":\"64\"}", CB_ERR_INVALID,
         "params.resolution must be an integer in 16..256"},
        {"harmonic", "{\"tolerance\":0}", CB_ERR_INVALID,
         "params.tolerance must be a number in [1e-12, 0.1]"},
        {"harmonic", "{\"tolerance\":0.100001}", CB_ERR_INVALID,
         "params.tolerance must be a number in [1e-12, 0.1]"},
        {"harmonic", "{\"solver\":\"sor\"}", CB_ERR_INVALID,
         "params.solver must be one of multigrid, cg, jacobi"},
        {"harmonic", "{\"boundary\":1}", CB_ERR_INVALID,
         "params.boundary must be one of hat, linear, subcell"},
        {"imvc", "{\"resolution\":64}", CB_ERR_UNSUPPORTED,
         "unknown parameter 'resolution' (params.resolution) for method imvc (known: distance, "
         "correction, surface_subdiv)"},
        /* The first offending key in document order. */
        {"imvc", "{\"distance\":\"x\",\"k\":1}", CB_ERR_INVALID,
         "params.distance must be one of edges, surface"},
        {"imvc", "[]", CB_ERR_PARSE, "params must be a JSON object"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        cb_method_params p;
        cb_error err;
        memset(&err, 0, sizeof err);
        assert_int_equal(cb_method_params_from_json(&p, cb_method_from_name(cases[i].method),
                                                    cases[i].params, 0, &err),
                         cases[i].r);
        assert_string_equal(err.message, cases[i].message);
        assert_int_equal(p.given, 0);
    }
    /* Lenient (the daemon's own stored rows): odd keys keep the defaults. */
    cb_method_params p;
    assert_int_equal(cb_method_params_from_json(&p, CB_METHOD_HARMONIC,
                                                "{\"k\":1,\"resolution\":8,\"solver\":\"cg\"}",
                                                CB_PARAMS_LENIENT, NULL),
                     CB_OK);
    double v;
    assert_int_equal(cb_method_param_get(&p, "resolution", &v), 0);
    assert_true(v == 64);
    assert_int_equal(cb_method_param_get(&p, "solver", &v), 1);
    assert_true(v == 1);
}

static void flags_parse_with_the_registry_ranges(void **state)
{
    (void)state;
    cb_method_params p;
    cb_error err;
    assert_int_equal(cb_method_params_init(&p, CB_METHOD_HARMONIC, &err), CB_OK);
    assert_int_equal(cb_method_param_set(&p, "--resolution", "32", &err), CB_OK);
    assert_int_equal(cb_method_param_set(&p, "--tolerance", "1e-8", &err), CB_OK);
    assert_int_equal(cb_method_param_set(&p, "--solver", "cg", &err), CB_OK);
    assert_int_equal(cb_method_param_set(&p, "--boundary", "hat", &err), CB_OK);
    assert_int_equal(cb_method_param_set(&p, "--correction", "none", &err), CB_OK);
    assert_int_equal(cb_method_param_set(&p, "--resolution", "8", &err), CB_ERR_INVALID);
    assert_string_equal(err.message, "--resolution must be an integer in 16..256, not '8'");
    assert_int_equal(cb_method_param_set(&p, "--resolution", "32.5", &err), CB_ERR_INVALID);
    assert_int_equal(cb_method_param_set(&p, "--tolerance", "0.5", &err), CB_ERR_INVALID);
    assert_int_equal(cb_method_param_set(&p, "--tolerance", "1e-13", &err), CB_ERR_INVALID);
    assert_int_equal(cb_method_param_set(&p, "--tolerance", "1e-6x", &err), CB_ERR_INVALID);
    assert_int_equal(cb_method_param_set(&p, "--solver", "newton", &err), CB_ERR_INVALID);
    assert_string_equal(err.message, "--solver must be one of multigrid, cg, jacobi, not "
                                     "'newton'");
    assert_int_equal(cb_method_param_set(&p, "--distance", "edges", &err), CB_ERR_UNSUPPORTED);
    assert_string_equal(err.message, "--distance needs --method imvc");
    assert_int_equal(cb_method_param_set(&p, "--tol-rel", "1e-9", &err), CB_ERR_UNSUPPORTED);
    assert_string_equal(err.message, "--tol-rel needs --method mvc, green or qmvc");
    assert_int_equal(cb_method_param_set(&p, "--nope", "1", &err), CB_ERR_UNSUPPORTED);
    /* Flags give the same canonical form as the JSON of the same values. */
    char *c = cb_method_params_json(&p, CB_PARAMS_CANONICAL);
    assert_string_equal(c, pinned[7].canonical);
    free(c);
    c = cb_method_params_json(&p, CB_PARAMS_GIVEN);
    assert_string_equal(c, "{\"resolution\":32,\"tolerance\":1e-8,\"solver\":\"cg\","
                           "\"boundary\":\"hat\",\"correction\":\"none\"}");
    free(c);
    c = cb_method_params_json(&p, CB_PARAMS_SIDECAR);
    assert_string_equal(c, "{\"resolution\":32,\"tolerance\":1e-8,\"solver\":\"cg\","
                           "\"boundary\":\"hat\",\"correction\":\"none\"}");
    free(c);

    assert_int_equal(cb_method_params_init(&p, CB_METHOD_GREEN, &err), CB_OK);
    assert_int_equal(cb_method_param_set(&p, "--sparse", "0.1", &err), CB_ERR_UNSUPPORTED);
    assert_string_equal(err.message, "--sparse needs --method mvc, harmonic, imvc or qmvc");
    assert_int_equal(cb_method_params_init(&p, CB_METHOD_MVC, &err), CB_OK);
    assert_int_equal(cb_method_param_set(&p, "--sparse", "1.5", &err), CB_ERR_INVALID);
    assert_int_equal(cb_method_param_set(&p, "--sparse", "0", &err), CB_OK);
    assert_int_equal(cb_method_param_set(&p, "--tol-rel", "1", &err), CB_ERR_INVALID);
    assert_int_equal(cb_method_param_set(&p, "--tol-rel", "0", &err), CB_ERR_INVALID);
    /* Command-line-only parameters stay out of every JSON form. */
    c = cb_method_params_json(&p, CB_PARAMS_GIVEN);
    assert_string_equal(c, "{}");
    free(c);
    assert_int_equal(cb_method_params_init(&p, CB_METHOD_NONE, &err), CB_ERR_INVALID);
}

static void params_fill_the_option_structs(void **state)
{
    (void)state;
    cb_method_params p;
    cb_harmonic_options h;
    cb_imvc_options io;
    cb_bind_options b;
    memset(&h, 0, sizeof h);
    memset(&io, 0, sizeof io);
    memset(&b, 0, sizeof b);
    assert_int_equal(cb_method_params_from_json(&p, CB_METHOD_HARMONIC,
                                                "{\"resolution\":40,\"solver\":\"jacobi\","
                                                "\"boundary\":\"linear\","
                                                "\"correction\":\"exact\"}",
                                                0, NULL),
                     CB_OK);
    cb_method_params_apply(&p, &b, &h, &io);
    assert_int_equal(h.resolution, 40);
    assert_true(h.tolerance == 1e-6);
    assert_int_equal(h.solver, CB_SOLVER_JACOBI);
    assert_int_equal(h.boundary, CB_BOUNDARY_LINEAR);
    assert_int_equal(h.exact_correction, 1);
    assert_true(b.tol_rel == 0 && io.distance == 0);

    assert_int_equal(cb_method_params_from_json(&p, CB_METHOD_IMVC,
                                                "{\"distance\":\"surface\","
                                                "\"correction\":\"none\"}",
                                                0, NULL),
                     CB_OK);
    cb_method_params_apply(&p, NULL, NULL, &io);
    assert_int_equal(io.distance, CB_IMVC_SURFACE);
    assert_int_equal(io.correction, CB_IMVC_NONE);
    assert_int_equal(io.surface_subdiv, 0); /* the library's default */

    /* tol_rel not given leaves the library's default (zero) in place. */
    assert_int_equal(cb_method_params_from_json(&p, CB_METHOD_GREEN, "{}", 0, NULL), CB_OK);
    b.tol_rel = 0;
    cb_method_params_apply(&p, &b, NULL, NULL);
    assert_true(b.tol_rel == 0);
    assert_int_equal(
        cb_method_params_from_json(&p, CB_METHOD_GREEN, "{\"tol_rel\":1e-8}", 0, NULL), CB_OK);
    cb_method_params_apply(&p, &b, NULL, NULL);
    assert_true(b.tol_rel == 1e-8);
}

/* Every INT or NUMBER parameter: the registry refuses the values just
 * outside its range, and accepts its ends when they are closed. */
static void every_range_is_enforced_at_its_ends(void **state)
{
    (void)state;
    for (size_t m = 0; m < cb_method_count(); m++) {
        const cb_method_spec *ms = cb_method_spec_at(m);
        for (size_t i = 0; i < ms->nparams; i++) {
            const cb_param_spec *ps = cb_method_param(ms, i);
            if (ps->type == CB_PARAM_CHOICE) {
                assert_non_null(ps->choices[(int)ps->def]);
                continue;
            }
            double step = ps->type == CB_PARAM_INT ? 1 : 0;
            double below = step ? ps->lo - 1 : nextafter(ps->lo, -INFINITY);
            double above = step ? ps->hi + 1 : nextafter(ps->hi, INFINITY);
            char t[64];
            cb_method_params p;
            cb_method_params_init(&p, ms->method, NULL);
            snprintf(t, sizeof t, "%.17g", below);
            assert_int_equal(cb_method_param_set(&p, ps->flag, t, NULL), CB_ERR_INVALID);
            snprintf(t, sizeof t, "%.17g", above);
            assert_int_equal(cb_method_param_set(&p, ps->flag, t, NULL), CB_ERR_INVALID);
            snprintf(t, sizeof t, "%.17g", ps->lo);
            assert_int_equal(cb_method_param_set(&p, ps->flag, t, NULL),
                             ps->lo_open ? CB_ERR_INVALID : CB_OK);
            snprintf(t, sizeof t, "%.17g", ps->hi);
            assert_int_equal(cb_method_param_set(&p, ps->flag, t, NULL),
                             ps->hi_open ? CB_ERR_INVALID : CB_OK);
            if (!(ps->flags & CB_PARAM_CLI_ONLY)) {
                assert_true(ps->def >= ps->lo && ps->def <= ps->hi);
            }
        }
    }
}

/* The library checks the same ranges as the registry. */
static void the_library_refuses_what_the_registry_refuses(void **state)
{
    (void)state;
    cb_mesh cage;
    assert_int_equal(fx_cube(&cage, -1, 1), CB_OK);
    double pts[6] = {0.1, 0.2, 0.3, -0.4, 0.1, 0.2};
    cb_weights w;
    cb_error err;
    cb_harmonic_options h;
    memset(&h, 0, sizeof h);
    h.resolution = 16;
    double bad_tol[] = {0.5, nextafter(0.1, 1), 1e-13};
    for (size_t i = 0; i < 3; i++) {
        h.tolerance = bad_tol[i];
        assert_int_equal(cb_bind_harmonic(&cage, pts, 2, &h, &w, NULL, &err), CB_ERR_INVALID);
    }
    h.tolerance = 0.1;
    assert_int_equal(cb_bind_harmonic(&cage, pts, 2, &h, &w, NULL, &err), CB_OK);
    cb_weights_free(&w);
    h.tolerance = 0;
    h.resolution = 257;
    assert_int_equal(cb_bind_harmonic(&cage, pts, 2, &h, &w, NULL, &err), CB_ERR_INVALID);

    cb_bind_options b;
    memset(&b, 0, sizeof b);
    b.method = CB_METHOD_MVC;
    b.tol_rel = 1;
    assert_int_equal(cb_bind_cpu(&cage, pts, 2, &b, &w, &err), CB_ERR_INVALID);
    b.tol_rel = -1e-12;
    assert_int_equal(cb_bind_cpu(&cage, pts, 2, &b, &w, &err), CB_ERR_INVALID);
    cb_imvc_options io;
    memset(&io, 0, sizeof io);
    io.tol_rel = 1;
    assert_int_equal(cb_bind_imvc(&cage, pts, 2, &io, &w, NULL, &err), CB_ERR_INVALID);
    b.method = CB_METHOD_QMVC;
    b.tol_rel = 1;
    assert_int_equal(cb_bind_qmvc(&cage, pts, 2, &b, &w, &err), CB_ERR_INVALID);
    cb_mesh_free(&cage);
}

static void bind_method_gives_the_weights_of_each_method_s_own_function(void **state)
{
    (void)state;
    cb_mesh cage;
    assert_int_equal(fx_cube(&cage, -1, 1), CB_OK);
    double pts[9] = {0.1, 0.2, 0.3, -0.4, 0.1, 0.2, 0.9, -0.8, 0.5};
    cb_error err;
    for (size_t m = 0; m < cb_method_count(); m++) {
        const cb_method_spec *ms = cb_method_spec_at(m);
        cb_method_params p;
        const char *json = ms->method == CB_METHOD_HARMONIC ? "{\"resolution\":16}"
                           : ms->method == CB_METHOD_IMVC   ? "{\"correction\":\"thesis\"}"
                                                            : "{\"tol_rel\":1e-9}";
        assert_int_equal(cb_method_params_from_json(&p, ms->method, json, 0, &err), CB_OK);
        cb_weights a, b;
        cb_bind_reports rep;
        assert_int_equal(cb_bind_method(&cage, pts, 3, &p, NULL, &a, &rep, &err), CB_OK);
        assert_int_equal(rep.method, ms->method);
        cb_result r;
        if (ms->method == CB_METHOD_HARMONIC) {
            /* the registry's defaults: sub-cell boundary, exact correction */
            cb_harmonic_options o = {
                .resolution = 16, .boundary = CB_BOUNDARY_SUBCELL, .exact_correction = 1};
            cb_harmonic_report hr;
            r = cb_bind_harmonic(&cage, pts, 3, &o, &b, &hr, &err);
            assert_int_equal(hr.iterations, rep.harmonic.iterations);
        } else if (ms->method == CB_METHOD_IMVC) {
            cb_imvc_options o = {.correction = CB_IMVC_THESIS};
            r = cb_bind_imvc(&cage, pts, 3, &o, &b, NULL, &err);
        } else if (ms->method == CB_METHOD_QMVC) {
            cb_bind_options o = {.method = ms->method, .tol_rel = 1e-9};
            r = cb_bind_qmvc(&cage, pts, 3, &o, &b, &err);
        } else {
            cb_bind_options o = {.method = ms->method, .tol_rel = 1e-9};
            r = cb_bind_cpu(&cage, pts, 3, &o, &b, &err);
        }
        assert_int_equal(r, CB_OK);
        assert_int_equal(a.method, ms->method);
        assert_int_equal(a.ncols, b.ncols);
        assert_memory_equal(a.w, b.w, a.npoints * a.ncols * sizeof(double));
        cb_weights_free(&a);
        cb_weights_free(&b);
    }
    cb_method_params p;
    cb_weights w;
    memset(&p, 0, sizeof p);
    assert_int_equal(cb_bind_method(&cage, pts, 3, &p, NULL, &w, NULL, &err), CB_ERR_INVALID);
    cb_mesh_free(&cage);
}

static void the_report_json_has_every_field_and_nulls_for_nan(void **state)
{
    (void)state;
    cb_quality q;
    memset(&q, 0, sizeof q);
    q.npoints = 3;
    q.err_max = NAN;
    cb_bind_reports rep;
    memset(&rep, 0, sizeof rep);
    rep.method = CB_METHOD_HARMONIC;
    rep.harmonic.nx = 4;
    rep.harmonic.residual = INFINITY;
    rep.harmonic.thesis_stop_iteration = -1;
    rep.harmonic.threads = 2;
    cb_sparse_report s = {0.5, NAN, 1e-3, 2e-3, 0.01, 42};
    char *t = cb_bind_report_json(&q, &rep, &s);
    assert_non_null(t);
    json_t *o = json_loads(t, 0, NULL);
    free(t);
    assert_non_null(o);
    assert_int_equal(json_integer_value(json_object_get(o, "npoints")), 3);
    assert_true(json_is_null(json_object_get(o, "err_max")));
    json_t *h = json_object_get(o, "harmonic");
    assert_true(json_is_null(json_object_get(h, "residual")));
    assert_int_equal(json_integer_value(json_object_get(h, "thesis_stop_iteration")), -1);
    assert_int_equal(json_integer_value(json_object_get(h, "threads")), 2);
    assert_true(json_is_false(json_object_get(h, "on_device")));
    assert_non_null(json_object_get(json_object_get(h, "seconds"), "solve"));
    assert_int_equal(json_object_size(h), 19);
    assert_null(json_object_get(o, "imvc"));
    json_t *sp = json_object_get(o, "sparse");
    assert_true(json_real_value(json_object_get(sp, "kept_share")) == 0.5);
    assert_true(json_is_null(json_object_get(sp, "dropped_mass_max")));
    assert_true(json_real_value(json_object_get(sp, "threshold")) == 0.01);
    assert_int_equal(json_integer_value(json_object_get(sp, "nnz")), 42);
    json_decref(o);

    rep.method = CB_METHOD_IMVC;
    rep.imvc.surface_points = 7;
    rep.imvc.t_mvc = NAN;
    t = cb_bind_report_json(NULL, &rep, NULL);
    o = json_loads(t, 0, NULL);
    free(t);
    assert_int_equal(json_object_size(o), 1);
    json_t *im = json_object_get(o, "imvc");
    assert_int_equal(json_integer_value(json_object_get(im, "surface_points")), 7);
    assert_true(json_is_null(json_object_get(json_object_get(im, "seconds"), "mvc")));
    assert_int_equal(json_object_size(im), 13);
    json_decref(o);
}

/* surface_subdiv came after binding ids were handed out: absent, the
 * canonical form (and the id) is what it was; given, it is part of it. */
static void imvc_surface_subdiv_enters_the_canonical_form_only_when_given(void **state)
{
    (void)state;
    cb_method_params p;
    cb_error err;
    assert_int_equal(
        cb_method_params_from_json(&p, CB_METHOD_IMVC,
                                   "{\"distance\":\"surface\",\"surface_subdiv\":8}", 0, &err),
        CB_OK);
    char *c = cb_method_params_json(&p, CB_PARAMS_CANONICAL);
    assert_string_equal(c, "{\"correction\":\"exact\",\"distance\":\"surface\","
                           "\"surface_subdiv\":8}");
    free(c);
    cb_imvc_options io;
    memset(&io, 0, sizeof io);
    cb_method_params_apply(&p, NULL, NULL, &io);
    assert_int_equal(io.surface_subdiv, 8);
    assert_int_equal(
        cb_method_params_from_json(&p, CB_METHOD_IMVC, "{\"surface_subdiv\":0}", 0, &err),
        CB_ERR_INVALID);
    assert_string_equal(err.message, "params.surface_subdiv must be an integer in 1..64");
    assert_int_equal(
        cb_method_params_from_json(&p, CB_METHOD_IMVC, "{\"surface_subdiv\":65}", 0, &err),
        CB_ERR_INVALID);
    assert_int_equal(cb_method_params_init(&p, CB_METHOD_IMVC, &err), CB_OK);
    assert_int_equal(cb_method_param_set(&p, "--surface-subdiv", "2", &err), CB_OK);
    assert_int_equal(cb_method_param_set(&p, "--distance", "surface", &err), CB_OK);

    /* It changes the surface distances, so the weights. */
    cb_mesh cage;
    assert_int_equal(fx_cube(&cage, -1, 1), CB_OK);
    double pts[6] = {0.1, 0.2, 0.3, -0.4, 0.1, 0.2};
    cb_weights a, b;
    assert_int_equal(cb_bind_method(&cage, pts, 2, &p, NULL, &a, NULL, &err), CB_OK);
    assert_int_equal(cb_method_param_set(&p, "--surface-subdiv", "16", &err), CB_OK);
    assert_int_equal(cb_bind_method(&cage, pts, 2, &p, NULL, &b, NULL, &err), CB_OK);
    int differ = 0;
    for (size_t i = 0; i < a.npoints * a.ncols; i++) differ |= a.w[i] != b.w[i];
    assert_true(differ);
    cb_weights_free(&a);
    cb_weights_free(&b);
    cb_mesh_free(&cage);
}

/* ---------------------------------------------- docs/openapi.yaml check */

/* The value of key in a YAML flow map "{a: 1, b: [x, y]}" (copied to out
 * without brackets); 0 when absent. */
static int flow_get(const char *map, const char *key, char *out, size_t cap)
{
    const char *p = strchr(map, '{');
    if (!p) return 0;
    p++;
    size_t klen = strlen(key);
    while (*p && *p != '}') {
        while (*p == ' ' || *p == ',') p++;
        const char *k = p;
        while (*p && *p != ':') p++;
        int match = (size_t)(p - k) == klen && strncmp(k, key, klen) == 0;
        if (*p == ':') p++;
        while (*p == ' ') p++;
        const char *v = p;
        int depth = 0;
        while (*p && !(depth == 0 && (*p == ',' || *p == '}'))) {
            depth += *p == '[' ? 1 : *p == ']' ? -1 : 0;
            p++;
        }
        if (match) {
            size_t n = (size_t)(p - v);
            if (n && v[0] == '[') {
                v++;
                n -= 2;
            }
            if (n >= cap) n = cap - 1;
            memcpy(out, v, n);
            out[n] = 0;
            return 1;
        }
    }
    return 0;
}

static int number_is(const char *text, double v)
{
    char *end;
    double x = strtod(text, &end);
    return end != text && x == v;
}

#define MISMATCH(...)                    \
    do {                                 \
        snprintf(why, cap, __VA_ARGS__); \
        return 0;                        \
    } while (0)

/* One property line "name: {type: ..., ...}" against the registry. */
static int property_matches(const cb_param_spec *ps, const char *map, char *why, size_t cap)
{
    char v[256];
    static const char *const types[] = {"integer", "number", "string"};
    if (!flow_get(map, "type", v, sizeof v) || strcmp(v, types[ps->type]))
        MISMATCH("%s: type is not %s", ps->name, types[ps->type]);
    if (ps->type == CB_PARAM_CHOICE) {
        char want[256] = "";
        for (int c = 0; ps->choices[c]; c++)
            snprintf(want + strlen(want), sizeof want - strlen(want), "%s%s", c ? ", " : "",
                     ps->choices[c]);
        if (!flow_get(map, "enum", v, sizeof v) || strcmp(v, want))
            MISMATCH("%s: enum is not [%s]", ps->name, want);
        if (!flow_get(map, "default", v, sizeof v) || strcmp(v, ps->choices[(int)ps->def]))
            MISMATCH("%s: default is not %s", ps->name, ps->choices[(int)ps->def]);
        return 1;
    }
    const char *lo = ps->lo_open ? "exclusiveMinimum" : "minimum";
    const char *hi = ps->hi_open ? "exclusiveMaximum" : "maximum";
    if (!flow_get(map, lo, v, sizeof v) || !number_is(v, ps->lo))
        MISMATCH("%s: %s is not %g", ps->name, lo, ps->lo);
    if (!flow_get(map, hi, v, sizeof v) || !number_is(v, ps->hi))
        MISMATCH("%s: %s is not %g", ps->name, hi, ps->hi);
    if (flow_get(map, ps->lo_open ? "minimum" : "exclusiveMinimum", v, sizeof v) ||
        flow_get(map, ps->hi_open ? "maximum" : "exclusiveMaximum", v, sizeof v))
        MISMATCH("%s: a range end is open in one and closed in the other", ps->name);
    int has_def = flow_get(map, "default", v, sizeof v);
    /* A default filled into the canonical form is documented; one the
     * library applies only when absent may be. */
    if (!has_def && !(ps->flags & CB_PARAM_CANON_IF_GIVEN))
        MISMATCH("%s: no default (registry: %g)", ps->name, ps->def);
    if (has_def && !number_is(v, ps->def)) MISMATCH("%s: default is not %g", ps->name, ps->def);
    return 1;
}

/* The lines of the components/schemas entry "    name:" (4 spaces): *from
 * is set to its first line, the end returned; NULL when absent. */
static const char *schema_block(const char *yaml, const char *name, const char **from)
{
    char key[96];
    snprintf(key, sizeof key, "\n    %s:\n", name);
    const char *p = strstr(yaml, key);
    if (!p) return NULL;
    p += strlen(key);
    *from = p;
    while (*p && strncmp(p, "     ", 5) == 0) { /* deeper than the name */
        const char *nl = strchr(p, '\n');
        p = nl ? nl + 1 : p + strlen(p);
    }
    return p;
}

/* The value of "key: " on a line of [from, to) indented by indent spaces,
 * copied up to the end of the line; 0 when absent. */
static int block_get(const char *from, const char *to, size_t indent, const char *key,
                     char *out, size_t cap)
{
    size_t kl = strlen(key);
    for (const char *l = from; l < to;) {
        const char *le = memchr(l, '\n', (size_t)(to - l));
        if (!le) le = to;
        size_t ind = 0;
        while (l + ind < le && l[ind] == ' ') ind++;
        if (ind == indent && (size_t)(le - l) > ind + kl + 1 &&
            strncmp(l + ind, key, kl) == 0 && l[ind + kl] == ':' && l[ind + kl + 1] == ' ') {
            snprintf(out, cap, "%.*s", (int)(le - l - ind - kl - 2), l + ind + kl + 2);
            return 1;
        }
        l = le + 1;
    }
    return 0;
}

/* "#/components/schemas/Name" (quoted or not) -> Name. */
static int ref_name(const char *v, char *out, size_t cap)
{
    const char *p = strstr(v, "#/components/schemas/");
    if (!p) return 0;
    p += strlen("#/components/schemas/");
    size_t n = strcspn(p, "\"'} ");
    snprintf(out, cap, "%.*s", (int)n, p);
    return n > 0;
}

/* One method's request schema (the discriminator's target): method is its
 * const, and its params schema has the registry's parameters, no more, with
 * the same types, ranges, defaults and choices. */
static int method_schema_matches(const char *yaml, const cb_method_spec *ms, const char *target,
                                 char *why, size_t cap)
{
    const char *from, *to = schema_block(yaml, target, &from);
    char v[256], want[64], pname[96];
    if (!to) MISMATCH("%s: no schema %s", ms->name, target);
    snprintf(want, sizeof want, "{const: %s}", ms->name);
    if (!block_get(from, to, 8, "method", v, sizeof v) || strcmp(v, want))
        MISMATCH("%s: %s.method is not %s", ms->name, target, want);
    if (!block_get(from, to, 8, "params", v, sizeof v) || !ref_name(v, pname, sizeof pname))
        MISMATCH("%s: %s.params is no $ref", ms->name, target);
    to = schema_block(yaml, pname, &from);
    if (!to) MISMATCH("%s: no schema %s", ms->name, pname);
    if (!block_get(from, to, 6, "additionalProperties", v, sizeof v) || strcmp(v, "false"))
        MISMATCH("%s: %s allows unknown parameters", ms->name, pname);
    int nprops = 0;
    for (const char *l = from; l < to;) { /* property lines: 8 spaces */
        const char *le = memchr(l, '\n', (size_t)(to - l));
        if (!le) le = to;
        nprops += strncmp(l, "        ", 8) == 0 && l[8] != ' ';
        l = le + 1;
    }
    int api_params = 0;
    for (size_t i = 0; i < ms->nparams; i++) {
        const cb_param_spec *ps = cb_method_param(ms, i);
        if (ps->flags & CB_PARAM_CLI_ONLY) continue;
        api_params++;
        if (!block_get(from, to, 8, ps->name, v, sizeof v))
            MISMATCH("%s: no property %s", ms->name, ps->name);
        if (!property_matches(ps, v, why, cap)) return 0;
    }
    if (api_params != nprops)
        MISMATCH("%s: %d properties documented, %d in the registry", ms->name, nprops,
                 api_params);
    return 1;
}

/* Checks the bind request of docs/openapi.yaml against the registry: the
 * Method enum lists the registry's methods in its order; BindRequest's
 * discriminator maps each method (and nothing else) to a schema of its oneOf
 * whose params are that method's parameters (method_schema_matches). */
static int openapi_matches(const char *yaml, char *why, size_t cap)
{
    const char *from, *to = schema_block(yaml, "Method", &from);
    char v[256], want[256] = "", name[96];
    for (size_t m = 0; m < cb_method_count(); m++)
        snprintf(want + strlen(want), sizeof want - strlen(want), "%s%s", m ? ", " : "",
                 cb_method_spec_at(m)->name);
    if (!to || !block_get(from, to, 6, "enum", v, sizeof v) || strlen(v) < 2 ||
        strncmp(v + 1, want, strlen(want)) || strcmp(v + 1 + strlen(want), "]"))
        MISMATCH("Method enum is not [%s]", want);
    to = schema_block(yaml, "BindRequest", &from);
    if (!to) MISMATCH("no BindRequest schema");
    if (!block_get(from, to, 8, "propertyName", v, sizeof v) || strcmp(v, "method"))
        MISMATCH("BindRequest: the discriminator is not method");
    const char *mapping = strstr(from, "        mapping:\n");
    if (!mapping || mapping > to) MISMATCH("BindRequest: no discriminator mapping");
    mapping += strlen("        mapping:\n");
    int nmapped = 0;
    for (const char *l = mapping; l < to && strncmp(l, "          ", 10) == 0;) {
        nmapped++;
        l = strchr(l, '\n') + 1;
    }
    if ((size_t)nmapped != cb_method_count())
        MISMATCH("BindRequest: %d methods mapped, %zu in the registry", nmapped,
                 cb_method_count());
    for (size_t m = 0; m < cb_method_count(); m++) {
        const cb_method_spec *ms = cb_method_spec_at(m);
        if (!block_get(mapping, to, 10, ms->name, v, sizeof v) ||
            !ref_name(v, name, sizeof name))
            MISMATCH("BindRequest: %s is not mapped", ms->name);
        char ref[160];
        snprintf(ref, sizeof ref, "- $ref: \"#/components/schemas/%s\"\n", name);
        const char *in = strstr(from, ref);
        if (!in || in > to) MISMATCH("BindRequest: %s is not in its oneOf", name);
        if (!method_schema_matches(yaml, ms, name, why, cap)) return 0;
    }
    return 1;
}

static char *read_text(const char *path)
{
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    char *s = n >= 0 ? malloc((size_t)n + 1) : NULL;
    if (s && fread(s, 1, (size_t)n, f) != (size_t)n) {
        free(s);
        s = NULL;
    }
    if (s) s[n] = 0;
    fclose(f);
    return s;
}

static char *replace_once(const char *s, const char *from, const char *to)
{
    const char *at = strstr(s, from);
    assert_non_null(at);
    size_t n = strlen(s) - strlen(from) + strlen(to);
    char *r = malloc(n + 1);
    assert_non_null(r);
    snprintf(r, n + 1, "%.*s%s%s", (int)(at - s), s, to, at + strlen(from));
    return r;
}

static void openapi_param_schemas_match_the_registry(void **state)
{
    (void)state;
    const char *src = getenv("CB_SOURCE_DIR");
    char path[1024];
    snprintf(path, sizeof path, "%s/docs/openapi.yaml", src ? src : ".");
    char *yaml = read_text(path);
    assert_non_null(yaml);
    char why[256] = "";
    if (!openapi_matches(yaml, why, sizeof why))
        fail_msg("docs/openapi.yaml disagrees with the method registry: %s", why);
    /* The check can fail: a changed maximum, enum, default, or property. */
    static const char *const edits[][2] = {
        {"maximum: 256", "maximum: 255"},
        {"enum: [multigrid, cg, jacobi]", "enum: [multigrid, jacobi, cg]"},
        {"default: 1.0e-6", "default: 1.0e-5"},
        {"exclusiveMinimum: 0", "minimum: 0"},
        {"          harmonic: ", "          harmonics: "},
        {"method: {const: imvc}", "method: {const: mvc}"},
        {"params: {$ref: \"#/components/schemas/HarmonicParams\"}",
         "params: {$ref: \"#/components/schemas/ImvcParams\"}"},
        {"- $ref: \"#/components/schemas/BindGreen\"", "- $ref: "
                                                       "\"#/components/schemas/BindMvc\""},
        {"enum: [mvc, green, harmonic, imvc, qmvc]", "enum: [mvc, green, harmonic, imvc]"},
        {"propertyName: method", "propertyName: kind"},
        {"correction: {type: string, enum: [exact, thesis, none], default: exact}",
         "correction: {type: string, enum: [exact, thesis, none], default: exact}\n"
         "        extra: {type: integer, minimum: 0, maximum: 1, default: 0}"},
    };
    for (size_t i = 0; i < sizeof edits / sizeof edits[0]; i++) {
        char *bad = replace_once(yaml, edits[i][0], edits[i][1]);
        if (openapi_matches(bad, why, sizeof why))
            fail_msg("the check passes with '%s' made '%s'", edits[i][0], edits[i][1]);
        free(bad);
    }
    free(yaml);
}

/* Today's ids: geometry ids, method, precision, canonical params and the
 * weights' version, never the release (pinned: they are in stores). */
static void binding_ids_hash_geometry_and_the_weights_version(void **state)
{
    (void)state;
    char id[72];
    cb_binding_id(MESH_ID, CAGE_ID, "mvc", "fp64", "{}", id);
    assert_string_equal(id, "sha256:"
                            "460e6fe62af5cef71209e4d8cfc977e03ea49a7f60c6202326d62dccbd451aa1");
    cb_binding_id(MESH_ID, CAGE_ID, "green", "fp32", "{}", id);
    assert_string_equal(id, "sha256:"
                            "965d9392057102223262040d86a8928da2c93a7396a370108203cf22a0a4f60b");
    char v1[72];
    cb_binding_id_v1(MESH_ID, CAGE_ID, "green", "fp32", "{}", v1);
    assert_string_not_equal(id, v1);
}

static void geometry_ids_see_positions_and_polygons_not_the_file(void **state)
{
    (void)state;
    const char *quad = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nf 1/1 2/1 3/1 4/1\n";
    const char *commented = "# another exporter\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
                            "g sheet\nf 1 2 3 4\n";
    const char *ply = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\n"
                      "property float y\nproperty float z\nproperty uchar red\n"
                      "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
                      "0 0 0 9\n1 0 0 9\n1 1 0 9\n0 1 0 9\n4 0 1 2 3\n";
    const char *tris = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 3 4\n";
    const char *moved = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 1e-300\nf 1 2 3 4\n";
    const char *texts[5] = {quad, commented, ply, tris, moved};
    char pos[5][72], faces[5][72];
    for (int i = 0; i < 5; i++) {
        cb_mesh m;
        cb_error err;
        assert_int_equal(
            cb_mesh_read_memory(texts[i], strlen(texts[i]), CB_FMT_AUTO, "m", NULL, &m, &err),
            CB_OK);
        assert_int_equal(cb_mesh_geometry_id(&m, 0, pos[i], &err), CB_OK);
        assert_int_equal(cb_mesh_geometry_id(&m, 1, faces[i], &err), CB_OK);
        cb_mesh_free(&m);
    }
    for (int i = 1; i < 3; i++) {
        assert_string_equal(pos[i], pos[0]);
        assert_string_equal(faces[i], faces[0]);
    }
    assert_string_equal(pos[3], pos[0]);         /* same positions */
    assert_string_not_equal(faces[3], faces[0]); /* two triangles are not a quad */
    assert_string_not_equal(pos[4], pos[0]);     /* one coordinate moved */
    assert_string_not_equal(pos[0], faces[0]);
}

/* The geometry id's bytes, as docs/formats.md states them (pinned: the ids
 * are in stores), whatever the heap held before. */
static void geometry_ids_are_the_documented_hash(void **state)
{
    (void)state;
    const char *t = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
    cb_mesh m;
    cb_error err;
    assert_int_equal(cb_mesh_read_memory(t, strlen(t), CB_FMT_OBJ, "m", NULL, &m, &err), CB_OK);
    for (int round = 0; round < 3; round++) {
        unsigned char *dirt = malloc(1 << 17);
        assert_non_null(dirt);
        memset(dirt, 0xa5, 1 << 17);
        free(dirt);
        char a[72], b[72];
        assert_int_equal(cb_mesh_geometry_id(&m, 0, a, &err), CB_OK);
        assert_int_equal(cb_mesh_geometry_id(&m, 1, b, &err), CB_OK);
        assert_string_equal(
            a, "sha256:95964f4f38fc93028cf7ac0ce1ecb2e54f9ff76586327e0eb7a7258a1d21018b");
        assert_string_equal(
            b, "sha256:99b9aca7a5f74e4ac34011787fc699ebb35430e7bb0cd65b10c4e69ef881eb1d");
    }
    cb_mesh_free(&m);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(canonical_params_and_binding_ids_are_those_handed_out_before),
        cmocka_unit_test(binding_ids_hash_geometry_and_the_weights_version),
        cmocka_unit_test(geometry_ids_see_positions_and_polygons_not_the_file),
        cmocka_unit_test(geometry_ids_are_the_documented_hash),
        cmocka_unit_test(an_integer_given_for_a_number_is_canonically_a_real),
        cmocka_unit_test(json_params_are_strict_and_name_the_key),
        cmocka_unit_test(flags_parse_with_the_registry_ranges),
        cmocka_unit_test(params_fill_the_option_structs),
        cmocka_unit_test(every_range_is_enforced_at_its_ends),
        cmocka_unit_test(the_library_refuses_what_the_registry_refuses),
        cmocka_unit_test(bind_method_gives_the_weights_of_each_method_s_own_function),
        cmocka_unit_test(the_report_json_has_every_field_and_nulls_for_nan),
        cmocka_unit_test(imvc_surface_subdiv_enters_the_canonical_form_only_when_given),
        cmocka_unit_test(openapi_param_schemas_match_the_registry),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}

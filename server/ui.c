/* The web viewer's static files (server/ui/ and three.js from Debian's
 * libjs-three), embedded at build time and served from memory: the daemon
 * needs no file at run time, and only the names of the table are served,
 * so no path reaches the file system. Conventions: docs/ui.md. */
#include "cbd.h"

#include <microhttpd.h>
#include <stdlib.h>
#include <string.h>

/* The page loads nothing from elsewhere; inline styles are set by the
 * scripts' SVG plots. */
#define UI_CSP                                                                     \
    "default-src 'self'; style-src 'self' 'unsafe-inline'; img-src 'self' data:; " \
    "connect-src 'self'; object-src 'none'; frame-ancestors 'none'; base-uri 'none'"

static const cbd_static_file *find_file(const char *name)
{
    for (const cbd_static_file *f = cbd_static_files; f->name; f++)
        if (strcmp(f->name, name) == 0) return f;
    return NULL;
}

static void serve(cbd_request *rq, cbd_reply *rp, const cbd_static_file *f)
{
    char etag[40];
    snprintf(etag, sizeof etag, "ui-%s", f->etag);
    if (cbd_etag_matches(rq, etag)) {
        cbd_reply_body(rp, 304, "", NULL, 0);
    } else {
        char *body = malloc(f->size ? f->size : 1);
        if (!body) {
            cbd_reply_problem(rp, rq, 500, "internal", "out of memory");
            return;
        }
        memcpy(body, f->data, f->size);
        cbd_reply_body(rp, 200, f->ctype, body, f->size);
    }
    /* Revalidated on every load (a new daemon may serve new files), sent
     * again only when they changed. */
    cbd_reply_header(rp, MHD_HTTP_HEADER_ETAG, "\"%s\"", etag);
    cbd_reply_header(rp, MHD_HTTP_HEADER_CACHE_CONTROL, "no-cache");
    cbd_reply_header(rp, "X-Content-Type-Options", "nosniff");
    cbd_reply_header(rp, "Content-Security-Policy", "%s", UI_CSP);
}

void cbd_h_ui_redirect(cbd_request *rq, cbd_reply *rp, cbd_engine *eng)
{
    (void)eng;
    /* The page's relative URLs (app.js) need the trailing slash; the query
     * goes along, percent-encoded again. */
    char loc[200] = "/ui/";
    size_t l = strlen(loc);
    for (int i = 0; i < rq->nquery && l + 8 < sizeof loc; i++) {
        const char *k = rq->query[i].key, *v = rq->query[i].value;
        loc[l++] = i ? '&' : '?';
        for (int part = 0; part < 2; part++) {
            const char *s = part ? v : k;
            if (part && !v) break;
            if (part) loc[l++] = '=';
            for (; s && *s && l + 4 < sizeof loc; s++) {
                unsigned char c = (unsigned char)*s;
                if ((c >= '0' && c <= '9') || (c >= 'a' && c <= 'z') ||
                    (c >= 'A' && c <= 'Z') || strchr("-._~:,", c))
                    loc[l++] = (char)c;
                else
                    l += (size_t)snprintf(loc + l, sizeof loc - l, "%%%02X", c);
            }
        }
        loc[l] = 0;
    }
    loc[l] = 0;
    cbd_reply_body(rp, 308, "", NULL, 0);
    cbd_reply_header(rp, MHD_HTTP_HEADER_LOCATION, "%s", loc);
}

void cbd_h_ui_index(cbd_request *rq, cbd_reply *rp, cbd_engine *eng)
{
    (void)eng;
    const cbd_static_file *f = find_file("index.html");
    if (!f) {
        cbd_reply_problem(rp, rq, 500, "internal", "the viewer was built without index.html");
        return;
    }
    serve(rq, rp, f);
}

void cbd_h_ui_file(cbd_request *rq, cbd_reply *rp, cbd_engine *eng)
{
    (void)eng;
    const cbd_static_file *f = find_file(rq->params[0]);
    if (!f) {
        cbd_reply_problem(rp, rq, 404, "not-found",
                          "no file %s in the viewer (it serves index.html, app.js, style.css "
                          "and three.js)",
                          rq->params[0]);
        return;
    }
    serve(rq, rp, f);
}

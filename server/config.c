/* Daemon configuration: defaults, --flags and key=value config files.
 * A config file line is "key = value" with the flag's name as key; '#'
 * starts a comment. Flags given after --config override the file. */
#include "cbd.h"

#include <errno.h>
#include <limits.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

void cbd_config_defaults(cbd_config *c)
{
    memset(c, 0, sizeof *c);
    snprintf(c->listen_host, sizeof c->listen_host, "127.0.0.1");
    c->port = 8080;
    snprintf(c->data_dir, sizeof c->data_dir, "./cagebind-data");
    long n = sysconf(_SC_NPROCESSORS_ONLN);
    c->workers = n > 0 ? (int)n : 1;
    c->request_workers = 2;
    c->http_threads = 4;
    c->max_connections = 4096;
    c->max_connections_per_ip = 256;
    c->idle_timeout = 30;
    c->request_timeout = 60;
    c->upload_workers = 2;
    c->max_body = (size_t)256 << 20;
    c->max_vertices = 5000000;
    c->max_cage_vertices = 20000;
    c->max_queue = 64;
    c->max_deform = 20000000;
    c->weights_cache = (size_t)1 << 30;
    long pages = sysconf(_SC_PHYS_PAGES), page = sysconf(_SC_PAGESIZE);
    if (pages > 0 && page > 0) c->max_memory = (size_t)pages * (size_t)page / 2;
    if (c->max_memory == 0) c->max_memory = (size_t)2 << 30;
    c->log_level = CBD_LOG_INFO;
    snprintf(c->engine, sizeof c->engine, "auto");
    c->retain_jobs = 7 * 86400.0;
    c->retain_bindings = 0;
    c->collect_every = 600;
    c->reserve = (size_t)8 << 20;
}

int cbd_parse_duration(const char *v, double *out)
{
    char *end;
    errno = 0;
    if (!*v || *v == '-' || *v == '+' || *v == ' ') return -1;
    double x = strtod(v, &end);
    if (errno || end == v || !(x >= 0) || x > 1e12) return -1;
    double mul = 1;
    switch (*end) {
    case 0: break;
    case 's': mul = 1; break;
    case 'm': mul = 60; break;
    case 'h': mul = 3600; break;
    case 'd': mul = 86400; break;
    default: return -1;
    }
    if (*end && end[1]) return -1;
    *out = x * mul;
    return 0;
}

static int parse_size(const char *v, size_t *out)
{
    char *end;
    errno = 0;
    unsigned long long x = strtoull(v, &end, 10);
    if (errno || end == v || *v == '-') return -1;
    unsigned long long mul = 1;
    if (*end == 'k' || *end == 'K')
        mul = 1ull << 10, end++;
    else if (*end == 'm' || *end == 'M')
        mul = 1ull << 20, end++;
    else if (*end == 'g' || *end == 'G')
        mul = 1ull << 30, end++;
    if (*end) return -1;
    if (x > SIZE_MAX / mul) return -1;
    *out = (size_t)(x * mul);
    return 0;
}

static int parse_int(const char *v, int lo, int hi, int *out)
{
    char *end;
    errno = 0;
    long x = strtol(v, &end, 10);
    if (errno || end == v || *end || x < lo || x > hi) return -1;
    *out = (int)x;
    return 0;
}

int cbd_config_set(cbd_config *c, const char *key, const char *value, char *msg, size_t cap)
{
    size_t sz;
    if (strcmp(key, "listen") == 0) {
        /* HOST:PORT, or [V6ADDR]:PORT (the brackets keep the address's own
         * colons apart from the port's); the address is checked at start. */
        const char *host = value, *colon;
        size_t hl;
        int port;
        if (value[0] == '[') {
            const char *close = strchr(value, ']');
            host = value + 1;
            colon = close && close[1] == ':' ? close + 1 : NULL;
            hl = close ? (size_t)(close - host) : 0;
        } else {
            colon = strrchr(value, ':');
            hl = colon ? (size_t)(colon - value) : 0;
            if (colon && memchr(value, ':', hl))
                colon = NULL; /* a bare v6 address needs brackets */
        }
        if (!colon || hl == 0 || hl >= sizeof c->listen_host ||
            parse_int(colon + 1, 0, 65535, &port)) {
            snprintf(msg, cap,
                     "--listen: expected HOST:PORT (IPv4) or [ADDR]:PORT (IPv6), got '%s'",
                     value);
            return -1;
        }
        memcpy(c->listen_host, host, hl);
        c->listen_host[hl] = 0;
        c->port = port;
        return 0;
    }
    if (strcmp(key, "tokens") == 0) {
        if (!value[0] || strlen(value) >= sizeof c->tokens) {
            snprintf(msg, cap, "--tokens: expected a file name%s",
                     value[0] ? " shorter than 1024 bytes" : "");
            return -1;
        }
        snprintf(c->tokens, sizeof c->tokens, "%s", value);
        return 0;
    }
    if (strcmp(key, "tls-cert") == 0 || strcmp(key, "tls-key") == 0) {
        char *dst = key[4] == 'c' ? c->tls_cert : c->tls_key;
        if (strlen(value) >= sizeof c->tls_cert || !value[0]) {
            snprintf(msg, cap, "--%s: expected a file name, got '%s'", key, value);
            return -1;
        }
        snprintf(dst, sizeof c->tls_cert, "%s", value);
        return 0;
    }
    if (strcmp(key, "data-dir") == 0 || strcmp(key, "openapi") == 0 ||
        strcmp(key, "engine") == 0) {
        char *dst = key[0] == 'd' ? c->data_dir : key[0] == 'o' ? c->openapi : c->engine;
        size_t dcap = key[0] == 'd'   ? sizeof c->data_dir
                      : key[0] == 'o' ? sizeof c->openapi
                                      : sizeof c->engine;
        if (strlen(value) >= dcap) {
            snprintf(msg, cap, "--%s: value too long", key);
            return -1;
        }
        if (key[0] == 'e' && strcmp(value, "auto") && strcmp(value, "cpu") &&
            strcmp(value, "opencl")) {
            snprintf(msg, cap, "--engine: expected auto, cpu or opencl, got '%s'", value);
            return -1;
        }
        snprintf(dst, dcap, "%s", value);
        return 0;
    }
    struct {
        const char *name;
        int *dst;
        int lo, hi;
    } ints[] = {
        {"workers", &c->workers, 1, 256},
        {"request-workers", &c->request_workers, 1, 256},
        {"http-threads", &c->http_threads, 1, 256},
        {"max-connections", &c->max_connections, 1, 1000000},
        {"max-connections-per-ip", &c->max_connections_per_ip, 1, 1000000},
        {"idle-timeout", &c->idle_timeout, 1, 86400},
        {"request-timeout", &c->request_timeout, 1, 86400},
        {"upload-workers", &c->upload_workers, 1, 256},
    };
    for (size_t i = 0; i < sizeof ints / sizeof ints[0]; i++)
        if (strcmp(key, ints[i].name) == 0) {
            if (parse_int(value, ints[i].lo, ints[i].hi, ints[i].dst)) {
                snprintf(msg, cap, "--%s: expected an integer in [%d, %d], got '%s'", key,
                         ints[i].lo, ints[i].hi, value);
                return -1;
            }
            return 0;
        }
    struct {
        const char *name;
        size_t *dst;
    } sizes[] = {
        {"max-body", &c->max_body},
        {"max-vertices", &c->max_vertices},
        {"max-cage-vertices", &c->max_cage_vertices},
        {"max-queue", &c->max_queue},
        {"max-deform", &c->max_deform},
        {"max-weights", &c->max_weights},
        {"max-memory", &c->max_memory},
    };
    for (size_t i = 0; i < sizeof sizes / sizeof sizes[0]; i++)
        if (strcmp(key, sizes[i].name) == 0) {
            if (parse_size(value, &sz) || sz == 0) {
                snprintf(msg, cap,
                         "--%s: expected a positive count (suffix k, M, G allowed), got '%s'",
                         key, value);
                return -1;
            }
            *sizes[i].dst = sz;
            return 0;
        }
    struct {
        const char *name;
        double *dst;
        int zero_ok;
    } durations[] = {
        {"retain-jobs", &c->retain_jobs, 1},
        {"retain-bindings", &c->retain_bindings, 1},
        {"collect-every", &c->collect_every, 0},
    };
    for (size_t i = 0; i < sizeof durations / sizeof durations[0]; i++)
        if (strcmp(key, durations[i].name) == 0) {
            double d;
            if (cbd_parse_duration(value, &d) || (!durations[i].zero_ok && d < 0.1)) {
                snprintf(msg, cap,
                         "--%s: expected a duration such as 90s, 30m, 12h or 30d%s, got '%s'",
                         key, durations[i].zero_ok ? " (0: forever)" : " (at least 0.1s)",
                         value);
                return -1;
            }
            *durations[i].dst = d;
            return 0;
        }
    if (strcmp(key, "reserve") == 0) { /* 0 is allowed: no reserve */
        if (parse_size(value, &sz)) {
            snprintf(msg, cap,
                     "--reserve: expected a byte count (suffix k, M, G allowed), got '%s'",
                     value);
            return -1;
        }
        c->reserve = sz;
        return 0;
    }
    if (strcmp(key, "weights-cache") == 0) { /* 0 is allowed: no cache */
        if (parse_size(value, &sz)) {
            snprintf(msg, cap,
                     "--weights-cache: expected a byte count (suffix k, M, G allowed), "
                     "got '%s'",
                     value);
            return -1;
        }
        c->weights_cache = sz;
        return 0;
    }
    if (strcmp(key, "log-level") == 0) {
        int l = cbd_log_level_from_name(value);
        if (l < 0) {
            snprintf(msg, cap, "--log-level: expected error, warn, info or debug, got '%s'",
                     value);
            return -1;
        }
        c->log_level = l;
        return 0;
    }
    snprintf(msg, cap, "unknown option '%s' (see --help)", key);
    return -1;
}

static char *trim(char *s)
{
    while (*s == ' ' || *s == '\t') s++;
    size_t n = strlen(s);
    while (n && (s[n - 1] == ' ' || s[n - 1] == '\t' || s[n - 1] == '\n' || s[n - 1] == '\r'))
        s[--n] = 0;
    return s;
}

int cbd_config_load_file(cbd_config *c, const char *path, char *msg, size_t cap)
{
    FILE *f = fopen(path, "r");
    if (!f) {
        snprintf(msg, cap, "%s: %s", path, strerror(errno));
        return -1;
    }
    char line[2048], sub[512];
    long lineno = 0;
    int rc = 0;
    while (fgets(line, sizeof line, f)) {
        lineno++;
        char *hash = strchr(line, '#');
        if (hash) *hash = 0;
        char *s = trim(line);
        if (!*s) continue;
        char *eq = strchr(s, '=');
        if (!eq) {
            snprintf(msg, cap, "%s:%ld: expected key = value", path, lineno);
            rc = -1;
            break;
        }
        *eq = 0;
        char *k = trim(s), *v = trim(eq + 1);
        if (strcmp(k, "config") == 0 || cbd_config_set(c, k, v, sub, sizeof sub)) {
            snprintf(msg, cap, "%s:%ld: %s", path, lineno,
                     strcmp(k, "config") == 0 ? "config files do not nest" : sub);
            rc = -1;
            break;
        }
    }
    fclose(f);
    return rc;
}

void cbd_config_usage(FILE *f)
{
    fputs(
        "usage: cagebindd [options]\n"
        "\n"
        "cagebind precompute daemon: REST API v1 for cage-based deformation weights.\n"
        "\n"
        "  --listen HOST:PORT        address to listen on (IPv4, or [ADDR]:PORT for IPv6 such\n"
        "                            as [::1]:8080; default 127.0.0.1:8080;\n"
        "                            port 0 picks a free port and prints\n"
        "                            \"listening on http://HOST:PORT\" to stdout)\n"
        "  --data-dir DIR            blobs and SQLite database (default ./cagebind-data)\n"
        "  --workers N               bind job worker threads (default: CPU count)\n"
        "  --request-workers N       threads for deform requests (default 2)\n"
        "  --upload-workers N        threads for upload parsing and geometry, apart from\n"
        "                            deforms, so uploads never wait behind them (default 2)\n"
        "  --http-threads N          libmicrohttpd thread pool size (default 4)\n"
        "  --max-connections N       open connections of all clients together; more are\n"
        "                            closed at once (default 4096; needs as many file\n"
        "                            descriptors: the soft limit is raised to the hard one)\n"
        "  --max-connections-per-ip N  open connections of one client address\n"
        "                            (default 256)\n"
        "  --idle-timeout SECONDS    a connection silent this long is closed (default 30)\n"
        "  --request-timeout SECONDS  a request whose header and body have not all\n"
        "                            arrived this long after it began is cut, however\n"
        "                            steadily it trickles in (default 60)\n"
        "  --tls-cert FILE           serve HTTPS with this PEM certificate (chain);\n"
        "                            needs --tls-key\n"
        "  --tls-key FILE            the PEM private key of --tls-cert\n"
        "  --max-body BYTES          largest request body, suffix k/M/G (default 256M) -> 413\n"
        "  --max-vertices N          largest model mesh, vertices (default 5000000) -> 422\n"
        "  --max-cage-vertices N     largest cage, vertices (default 20000) -> 422\n"
        "  --max-queue N             queued bind jobs before 429 (default 64)\n"
        "  --max-deform N            points x frames of one deform request (default 20000000) "
        "-> 413\n"
        "  --max-weights BYTES       largest weights of one bind (points x columns x dtype\n"
        "                            size), checked at submission (default: half the data\n"
        "                            directory's free space then) -> 413; above the free\n"
        "                            space -> 507\n"
        "  --max-memory BYTES        largest working memory of one bind (harmonic's grid:\n"
        "                            cells x cage vertices x 4 bytes, plus its levels),\n"
        "                            checked at submission (default: half the machine's\n"
        "                            memory) -> 413\n"
        "  --weights-cache BYTES     loaded weights kept in memory for deform requests,\n"
        "                            least recently used evicted first (default 1G; 0: none)\n"
        "  --retain-jobs DURATION    finished jobs are forgotten this long after they end\n"
        "                            (90s, 30m, 12h, 30d; default 7d; 0: never)\n"
        "  --retain-bindings DURATION  bindings whose weights were not downloaded or\n"
        "                            deformed for this long are deleted (default 0: never)\n"
        "  --collect-every DURATION  how often the collector expires jobs and bindings and\n"
        "                            deletes blobs nothing uses (default 10m; also at start)\n"
        "  --reserve BYTES           room kept preallocated in DATA/reserve and released\n"
        "                            when the disk fills, so that DELETE always works\n"
        "                            (default 8M; 0: none)\n"
        "  --engine auto|cpu|opencl  compute engine (default auto: OpenCL when a device\n"
        "                            exists and the build has it, else the CPU reference)\n"
        "  --openapi FILE            OpenAPI document served at /v1/openapi.yaml (default:\n"
        "                            ../share/cagebind/openapi.yaml from the binary when\n"
        "                            installed, else docs/openapi.yaml of its source tree)\n"
        "  --tokens FILE             turn authentication on: requests need\n"
        "                            Authorization: Bearer TOKEN of a tenant in FILE\n"
        "                            (made by 'cagebindd token add'; read again on SIGHUP);\n"
        "                            each tenant sees only its own data (default: none)\n"
        "  --insecure-no-auth        without --tokens, listen on an address other than\n"
        "                            loopback anyway (refused otherwise); every client\n"
        "                            is admin, and /readyz says so\n"
        "  --log-level LEVEL         error | warn | info | debug (default info)\n"
        "  --config FILE             key = value lines with the option names above\n"
        "  --quiet                   do not print the listening line\n"
        "  --help                    this text\n"
        "\n"
        "Logs go to stderr, one key=value line per request. SIGINT/SIGTERM stop\n"
        "gracefully; running jobs are requeued and finish after the next start.\n"
        "SIGHUP reads the --tokens file again.\n"
        "\n"
        "usage: cagebindd token add|revoke|list --tokens FILE ...  (cagebindd token --help)\n",
        f);
}

int cbd_config_parse_args(cbd_config *c, int argc, char **argv, char *msg, size_t cap)
{
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (strcmp(a, "--help") == 0 || strcmp(a, "-h") == 0) {
            cbd_config_usage(stdout);
            return 1;
        }
        if (strcmp(a, "--quiet") == 0) {
            c->quiet = 1;
            continue;
        }
        if (strcmp(a, "--insecure-no-auth") == 0) {
            c->insecure_no_auth = 1;
            continue;
        }
        if (strncmp(a, "--", 2) != 0) {
            snprintf(msg, cap, "unexpected argument '%s' (see --help)", a);
            return -1;
        }
        char key[64];
        const char *val;
        const char *eq = strchr(a, '=');
        if (eq) {
            size_t kl = (size_t)(eq - a - 2);
            if (kl >= sizeof key) {
                snprintf(msg, cap, "unknown option '%s'", a);
                return -1;
            }
            memcpy(key, a + 2, kl);
            key[kl] = 0;
            val = eq + 1;
        } else {
            snprintf(key, sizeof key, "%s", a + 2);
            if (i + 1 >= argc) {
                snprintf(msg, cap, "%s: missing value", a);
                return -1;
            }
            val = argv[++i];
        }
        int rc = strcmp(key, "config") == 0 ? cbd_config_load_file(c, val, msg, cap)
                                            : cbd_config_set(c, key, val, msg, cap);
        if (rc) return -1;
    }
    return 0;
}

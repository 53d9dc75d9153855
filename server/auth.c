/* API tokens: the token file, its lookup, and `cagebindd token`.
 *
 * The file holds one tenant a line, "NAME ROLE QUOTA_BYTES QUOTA_JOBS
 * sha256:HEX" ('#' starts a comment; a quota of 0 is no limit), where HEX
 * is the SHA-256 of the token text: the token itself is printed once, when
 * it is made, and never stored or logged. The file is replaced atomically
 * (a temp file in its directory, fsync'ed, renamed) with mode 0600. A
 * presented token is hashed and compared with every entry by CRYPTO_memcmp,
 * so the time taken does not depend on where, or whether, it matches. */
#include "cbd.h"

#include <errno.h>
#include <fcntl.h>
#include <openssl/crypto.h>
#include <openssl/evp.h>
#include <openssl/rand.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

typedef struct token_entry {
    cbd_tenant t;
    unsigned char hash[32];
} token_entry;

struct cbd_tokens {
    token_entry *e;
    size_t n;
};

void cbd_tenant_admin(cbd_tenant *t)
{
    memset(t, 0, sizeof *t);
    snprintf(t->name, sizeof t->name, "%s", CBD_ADMIN_TENANT);
    t->admin = 1;
}

int cbd_tenant_name_ok(const char *name)
{
    size_t n = strlen(name);
    if (n == 0 || n >= sizeof((cbd_tenant *)0)->name) return 0;
    for (const char *p = name; *p; p++)
        if (!((*p >= 'a' && *p <= 'z') || (*p >= 'A' && *p <= 'Z') ||
              (*p >= '0' && *p <= '9') || *p == '-' || *p == '_' || *p == '.'))
            return 0;
    return 1;
}

static void sha256(const char *text, unsigned char out[32])
{
    unsigned len = 0;
    if (EVP_Digest(text, strlen(text), out, &len, EVP_sha256(), NULL) != 1 || len != 32)
        memset(out, 0, 32);
}

static int hex_decode(const char *hex, unsigned char out[32])
{
    if (strlen(hex) != 64) return -1;
    for (int i = 0; i < 32; i++) {
        unsigned v = 0;
        for (int k = 0; k < 2; k++) {
            char c = hex[2 * i + k];
            v <<= 4;
            if (c >= '0' && c <= '9')
                v |= (unsigned)(c - '0');
            else if (c >= 'a' && c <= 'f')
                v |= (unsigned)(c - 'a' + 10);
            else
                return -1;
        }
        out[i] = (unsigned char)v;
    }
    return 0;
}

void cbd_tokens_free(cbd_tokens *t)
{
    if (!t) return;
    free(t->e);
    free(t);
}

int cbd_tokens_load(const char *path, cbd_tokens **out, char *msg, size_t cap)
{
    *out = NULL;
    FILE *f = fopen(path, "r");
    if (!f) {
        snprintf(msg, cap, "%s: %s", path, strerror(errno));
        return -1;
    }
    cbd_tokens *t = calloc(1, sizeof *t);
    size_t tcap = 0;
    char line[512];
    long lineno = 0;
    int rc = t ? 0 : -1;
    if (!t) snprintf(msg, cap, "out of memory");
    while (rc == 0 && fgets(line, sizeof line, f)) {
        lineno++;
        char *hash = strchr(line, '#');
        if (hash) *hash = 0;
        char name[80], role[16], digest[80];
        long long qb, qj;
        char extra;
        int k = sscanf(line, "%79s %15s %lld %lld %79s %c", name, role, &qb, &qj, digest,
                       &extra);
        if (k <= 0) continue; /* blank */
        unsigned char h[32];
        const char *why = NULL;
        if (k != 5)
            why = "expected NAME ROLE QUOTA_BYTES QUOTA_JOBS sha256:HEX";
        else if (!cbd_tenant_name_ok(name))
            why = "the name must be 1 to 63 of A-Z a-z 0-9 - _ .";
        else if (strcmp(role, "admin") && strcmp(role, "user"))
            why = "the role must be admin or user";
        else if (qb < 0 || qj < 0)
            why = "quotas are counts >= 0 (0: no limit)";
        else if (strncmp(digest, "sha256:", 7) || hex_decode(digest + 7, h))
            why = "the hash must be sha256: and 64 lowercase hex digits";
        for (size_t i = 0; !why && i < t->n; i++)
            if (strcmp(t->e[i].t.name, name) == 0)
                why = "this name is already on an earlier line";
        if (why) {
            snprintf(msg, cap, "%s:%ld: %s", path, lineno, why);
            rc = -1;
            break;
        }
        if (t->n == tcap) {
            size_t nc = tcap ? 2 * tcap : 8;
            token_entry *e = realloc(t->e, nc * sizeof *e);
            if (!e) {
                snprintf(msg, cap, "out of memory");
                rc = -1;
                break;
            }
            t->e = e;
            tcap = nc;
        }
        token_entry *e = &t->e[t->n++];
        memset(e, 0, sizeof *e);
        snprintf(e->t.name, sizeof e->t.name, "%.63s", name);
        e->t.admin = strcmp(role, "admin") == 0;
        e->t.quota_bytes = qb;
        e->t.quota_jobs = qj;
        memcpy(e->hash, h, 32);
    }
    if (rc == 0 && ferror(f)) {
        snprintf(msg, cap, "%s: read error", path);
        rc = -1;
    }
    fclose(f);
    if (rc) {
        cbd_tokens_free(t);
        return -1;
    }
    *out = t;
    return 0;
}

size_t cbd_tokens_count(const cbd_tokens *t)
{
    return t ? t->n : 0;
}

const cbd_tenant *cbd_tokens_at(const cbd_tokens *t, size_t i)
{
    return t && i < t->n ? &t->e[i].t : NULL;
}

int cbd_tokens_lookup(const cbd_tokens *t, const char *token, cbd_tenant *out)
{
    unsigned char h[32];
    sha256(token, h);
    size_t found = SIZE_MAX;
    /* Every entry is compared: no early exit reveals a position. */
    for (size_t i = 0; t && i < t->n; i++)
        if (CRYPTO_memcmp(h, t->e[i].hash, 32) == 0) found = i;
    if (found == SIZE_MAX) return 0;
    *out = t->e[found].t;
    return 1;
}

/* ------------------------------------------------------ the file, written */

static int write_file(const char *path, const cbd_tokens *t, char *msg, size_t cap)
{
    char tmp[1100];
    snprintf(tmp, sizeof tmp, "%s.tmp-XXXXXX", path);
    int fd = mkstemp(tmp);
    if (fd < 0) {
        snprintf(msg, cap, "%s: %s", tmp, strerror(errno));
        return -1;
    }
    FILE *f = fchmod(fd, 0600) == 0 ? fdopen(fd, "w") : NULL;
    if (!f) {
        snprintf(msg, cap, "%s: %s", tmp, strerror(errno));
        close(fd);
        unlink(tmp);
        return -1;
    }
    fprintf(f, "# cagebindd tokens: NAME ROLE QUOTA_BYTES QUOTA_JOBS sha256:HEX "
               "(written by cagebindd token)\n");
    for (size_t i = 0; i < t->n; i++) {
        const token_entry *e = &t->e[i];
        fprintf(f, "%s %s %lld %lld sha256:", e->t.name, e->t.admin ? "admin" : "user",
                e->t.quota_bytes, e->t.quota_jobs);
        for (int k = 0; k < 32; k++) fprintf(f, "%02x", e->hash[k]);
        fputc('\n', f);
    }
    int bad = fflush(f) != 0 || fsync(fileno(f)) != 0;
    if (fclose(f) != 0) bad = 1;
    if (bad || rename(tmp, path) != 0) {
        snprintf(msg, cap, "%s: %s", path, strerror(errno));
        unlink(tmp);
        return -1;
    }
    /* The rename itself is durable once the directory is. */
    char dir[1100];
    snprintf(dir, sizeof dir, "%s", path);
    char *slash = strrchr(dir, '/');
    if (slash)
        *(slash == dir ? slash + 1 : slash) = 0;
    else
        snprintf(dir, sizeof dir, ".");
    int dfd = open(dir, O_RDONLY | O_DIRECTORY);
    if (dfd >= 0) {
        fsync(dfd);
        close(dfd);
    }
    return 0;
}

/* "cb_" and 43 base64url characters: 256 random bits. */
static int new_token(char out[48])
{
    static const char alphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz"
                                   "0123456789-_";
    unsigned char r[32];
    if (RAND_bytes(r, sizeof r) != 1) return -1;
    int n = snprintf(out, 48, "cb_");
    unsigned acc = 0;
    int bits = 0;
    for (int i = 0; i < 32; i++) {
        acc = (acc << 8) | r[i];
        bits += 8;
        while (bits >= 6) {
            out[n++] = alphabet[(acc >> (bits - 6)) & 63];
            bits -= 6;
        }
    }
    if (bits > 0) out[n++] = alphabet[(acc << (6 - bits)) & 63];
    out[n] = 0;
    OPENSSL_cleanse(r, sizeof r);
    return 0;
}

int cbd_tokens_add(const char *path, const cbd_tenant *who, char token[48], char *msg,
                   size_t cap)
{
    cbd_tokens *t = NULL;
    struct stat sb;
    if (!cbd_tenant_name_ok(who->name)) {
        snprintf(msg, cap, "'%s': a name is 1 to 63 of A-Z a-z 0-9 - _ .", who->name);
        return -1;
    }
    if (stat(path, &sb) == 0) {
        if (cbd_tokens_load(path, &t, msg, cap)) return -1;
    } else if (errno == ENOENT) {
        t = calloc(1, sizeof *t);
    } else {
        snprintf(msg, cap, "%s: %s", path, strerror(errno));
        return -1;
    }
    int rc = -1;
    token_entry *e = NULL;
    if (!t) {
        snprintf(msg, cap, "out of memory");
        goto done;
    }
    for (size_t i = 0; i < t->n; i++)
        if (strcmp(t->e[i].t.name, who->name) == 0) {
            snprintf(msg, cap, "%s: '%s' already has a token; revoke it first", path,
                     who->name);
            goto done;
        }
    e = realloc(t->e, (t->n + 1) * sizeof *e);
    if (!e || new_token(token)) {
        snprintf(msg, cap, e ? "no random bytes for the token" : "out of memory");
        if (e) t->e = e;
        goto done;
    }
    t->e = e;
    e = &t->e[t->n++];
    memset(e, 0, sizeof *e);
    e->t = *who;
    sha256(token, e->hash);
    rc = write_file(path, t, msg, cap);
    if (rc) OPENSSL_cleanse(token, 48);
done:
    cbd_tokens_free(t);
    return rc;
}

int cbd_tokens_revoke(const char *path, const char *name, char *msg, size_t cap)
{
    cbd_tokens *t = NULL;
    if (cbd_tokens_load(path, &t, msg, cap)) return -1;
    size_t k = t->n;
    for (size_t i = 0; i < t->n; i++)
        if (strcmp(t->e[i].t.name, name) == 0) k = i;
    int rc = -1;
    if (k == t->n) {
        snprintf(msg, cap, "%s: no token named '%s'", path, name);
    } else {
        memmove(&t->e[k], &t->e[k + 1], (t->n - k - 1) * sizeof t->e[0]);
        t->n--;
        rc = write_file(path, t, msg, cap);
    }
    cbd_tokens_free(t);
    return rc;
}

/* ------------------------------------------------------ cagebindd token */

static const char token_usage[] =
    "usage: cagebindd token add --tokens FILE NAME [--role admin|user]\n"
    "                           [--quota-bytes N] [--quota-jobs N]\n"
    "       cagebindd token revoke --tokens FILE NAME\n"
    "       cagebindd token list --tokens FILE\n"
    "\n"
    "  add     makes a random token for tenant NAME and prints it once; FILE keeps\n"
    "          only its SHA-256 (created with mode 0600 when it does not exist)\n"
    "  revoke  removes NAME's token\n"
    "  list    prints NAME ROLE QUOTA_BYTES QUOTA_JOBS, one tenant a line\n"
    "  --role admin|user   an admin sees every tenant's data, /metrics and all of\n"
    "                      /v1/usage (default user)\n"
    "  --quota-bytes N     bytes the tenant's meshes, cages and weights may take,\n"
    "                      suffix k/M/G (default 0: no limit) -> 507\n"
    "  --quota-jobs N      queued plus running bind jobs (default 0: no limit) -> 429\n"
    "A running cagebindd reads FILE again on SIGHUP.\n";

static int parse_count(const char *v, long long *out)
{
    char *end;
    errno = 0;
    long long x = strtoll(v, &end, 10);
    long long mul = 1;
    if (*end == 'k' || *end == 'K')
        mul = 1ll << 10, end++;
    else if (*end == 'm' || *end == 'M')
        mul = 1ll << 20, end++;
    else if (*end == 'g' || *end == 'G')
        mul = 1ll << 30, end++;
    if (errno || end == v || *end || x < 0 || x > (1ll << 62) / mul) return -1;
    *out = x * mul;
    return 0;
}

int cbd_token_main(int argc, char **argv)
{
    /* argv[0] is "token". */
    if (argc < 2 || strcmp(argv[1], "--help") == 0 || strcmp(argv[1], "-h") == 0) {
        fputs(token_usage, argc < 2 ? stderr : stdout);
        return argc < 2 ? 2 : 0;
    }
    const char *cmd = argv[1], *file = NULL, *name = NULL;
    cbd_tenant who;
    memset(&who, 0, sizeof who);
    int is_add = strcmp(cmd, "add") == 0, is_revoke = strcmp(cmd, "revoke") == 0,
        is_list = strcmp(cmd, "list") == 0;
    if (!is_add && !is_revoke && !is_list) {
        fprintf(stderr, "cagebindd token: unknown subcommand '%s' (add, revoke, list)\n", cmd);
        return 2;
    }
    for (int i = 2; i < argc; i++) {
        const char *a = argv[i];
        if (strcmp(a, "--help") == 0) {
            fputs(token_usage, stdout);
            return 0;
        }
        int takes = strcmp(a, "--tokens") == 0 ||
                    (is_add && (strcmp(a, "--role") == 0 || strcmp(a, "--quota-bytes") == 0 ||
                                strcmp(a, "--quota-jobs") == 0));
        if (takes) {
            if (i + 1 >= argc) {
                fprintf(stderr, "cagebindd token %s: %s: missing value\n", cmd, a);
                return 2;
            }
            const char *v = argv[++i];
            if (strcmp(a, "--tokens") == 0) {
                file = v;
            } else if (strcmp(a, "--role") == 0) {
                if (strcmp(v, "admin") && strcmp(v, "user")) {
                    fprintf(stderr,
                            "cagebindd token add: --role: expected admin or user, got "
                            "'%s'\n",
                            v);
                    return 2;
                }
                who.admin = strcmp(v, "admin") == 0;
            } else {
                long long *dst = strcmp(a, "--quota-bytes") == 0 ? &who.quota_bytes
                                                                 : &who.quota_jobs;
                if (parse_count(v, dst) || (dst == &who.quota_jobs && strpbrk(v, "kKmMgG"))) {
                    fprintf(stderr,
                            "cagebindd token add: %s: expected a count >= 0%s, got '%s'\n", a,
                            dst == &who.quota_bytes ? " (suffix k, M, G allowed)" : "", v);
                    return 2;
                }
            }
            continue;
        }
        if (a[0] == '-' || name || is_list) {
            fprintf(stderr, "cagebindd token %s: unexpected argument '%s' (see --help)\n", cmd,
                    a);
            return 2;
        }
        name = a;
    }
    if (!file || (!is_list && !name)) {
        fprintf(stderr, "cagebindd token %s: needs --tokens FILE%s (see --help)\n", cmd,
                is_list ? "" : " and NAME");
        return 2;
    }
    char msg[1200];
    if (is_list) {
        cbd_tokens *t;
        if (cbd_tokens_load(file, &t, msg, sizeof msg)) {
            fprintf(stderr, "cagebindd token list: %s\n", msg);
            return 1;
        }
        for (size_t i = 0; i < t->n; i++)
            printf("%s %s %lld %lld\n", t->e[i].t.name, t->e[i].t.admin ? "admin" : "user",
                   t->e[i].t.quota_bytes, t->e[i].t.quota_jobs);
        cbd_tokens_free(t);
        return 0;
    }
    if (is_revoke) {
        if (cbd_tokens_revoke(file, name, msg, sizeof msg)) {
            fprintf(stderr, "cagebindd token revoke: %s\n", msg);
            return 1;
        }
        fprintf(stderr, "revoked the token of '%s' (a running cagebindd: send it SIGHUP)\n",
                name);
        return 0;
    }
    if (!cbd_tenant_name_ok(name)) {
        fprintf(stderr, "cagebindd token add: '%s': a name is 1 to 63 of A-Z a-z 0-9 - _ .\n",
                name);
        return 2;
    }
    snprintf(who.name, sizeof who.name, "%s", name);
    char token[48];
    if (cbd_tokens_add(file, &who, token, msg, sizeof msg)) {
        fprintf(stderr, "cagebindd token add: %s\n", msg);
        return 1;
    }
    printf("%s\n", token);
    fflush(stdout);
    OPENSSL_cleanse(token, sizeof token);
    fprintf(stderr,
            "token of '%s' (%s) printed above; it is shown only now: %s keeps its hash\n", name,
            who.admin ? "admin" : "user", file);
    return 0;
}

cbd_tokens *cbd_tokens_dup(const cbd_tokens *t)
{
    cbd_tokens *d = t ? calloc(1, sizeof *d) : NULL;
    if (!d) return NULL;
    if (t->n) {
        d->e = malloc(t->n * sizeof *d->e);
        if (!d->e) {
            free(d);
            return NULL;
        }
        memcpy(d->e, t->e, t->n * sizeof *d->e);
    }
    d->n = t->n;
    return d;
}

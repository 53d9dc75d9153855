/* The collector: storage life in one background thread. Each pass expires
 * finished jobs past --retain-jobs, evicts bindings unused past
 * --retain-bindings, deletes the blobs nothing names any more and puts the
 * disk reserve back when space has returned. A pass runs at start (before
 * the first request) and every --collect-every seconds. */
#include "cbd.h"

#include <errno.h>
#include <stdlib.h>
#include <string.h>

struct cbd_collector {
    cbd_store *store;
    cbd_wcache *wcache;
    cbd_config cfg;
    pthread_mutex_t mu;
    pthread_cond_t cv;
    int stopping;
    pthread_t thread;
};

/* Bindings evicted per batch: each is one delete under the store lock, so
 * requests interleave with a long eviction. */
#define EVICT_BATCH 64

void cbd_collect_once(cbd_store *s, cbd_wcache *wc, const cbd_config *cfg)
{
    double now = cbd_now(), t0 = cbd_mono();
    long long expired = 0, evicted = 0;
    if (cfg->retain_jobs > 0) expired = cbd_store_expire_jobs(s, now - cfg->retain_jobs);
    if (cfg->retain_bindings > 0) {
        char(*ids)[72] = NULL;
        int n = 0;
        do {
            free(ids);
            ids = NULL;
            if (cbd_store_bindings_unused(s, now - cfg->retain_bindings, EVICT_BATCH, &ids, &n))
                break;
            for (int i = 0; i < n; i++)
                if (cbd_store_binding_delete(s, ids[i]) == 0) {
                    if (wc) cbd_wcache_drop(wc, ids[i]);
                    evicted++;
                    cbd_log(CBD_LOG_INFO, "msg=\"binding evicted\" binding=%s retain_s=%.0f",
                            ids[i], cfg->retain_bindings);
                }
        } while (n == EVICT_BATCH);
        free(ids);
    }
    cbd_collect_stats st;
    int rc = cbd_store_collect(s, &st);
    cbd_store_space_check(s);
    if (rc || expired < 0)
        cbd_log(CBD_LOG_WARN, "msg=\"collector pass failed\" expired_ok=%d blobs_ok=%d",
                expired >= 0, rc == 0);
    int level = expired > 0 || evicted || st.removed || st.rows_removed ? CBD_LOG_INFO
                                                                        : CBD_LOG_DEBUG;
    cbd_log(level,
            "msg=\"collected\" jobs_expired=%lld bindings_evicted=%lld blobs=%lld "
            "blobs_removed=%lld bytes_freed=%lld rows_removed=%lld seconds=%.3f",
            expired > 0 ? expired : 0, evicted, st.blobs, st.removed, st.bytes_freed,
            st.rows_removed, cbd_mono() - t0);
}

static void *collector_main(void *arg)
{
    cbd_collector *c = arg;
    pthread_mutex_lock(&c->mu);
    while (!c->stopping) {
        struct timespec ts;
        clock_gettime(CLOCK_REALTIME, &ts);
        double when = (double)ts.tv_sec + ts.tv_nsec * 1e-9 + c->cfg.collect_every;
        ts.tv_sec = (time_t)when;
        ts.tv_nsec = (long)((when - (double)ts.tv_sec) * 1e9);
        while (!c->stopping && pthread_cond_timedwait(&c->cv, &c->mu, &ts) != ETIMEDOUT) {
        }
        if (c->stopping) break;
        pthread_mutex_unlock(&c->mu);
        cbd_collect_once(c->store, c->wcache, &c->cfg);
        pthread_mutex_lock(&c->mu);
    }
    pthread_mutex_unlock(&c->mu);
    return NULL;
}

cbd_collector *cbd_collector_start(cbd_store *s, cbd_wcache *wc, const cbd_config *cfg)
{
    cbd_collector *c = calloc(1, sizeof *c);
    if (!c) return NULL;
    c->store = s;
    c->wcache = wc;
    c->cfg = *cfg;
    pthread_mutex_init(&c->mu, NULL);
    pthread_cond_init(&c->cv, NULL);
    if (pthread_create(&c->thread, NULL, collector_main, c)) {
        pthread_cond_destroy(&c->cv);
        pthread_mutex_destroy(&c->mu);
        free(c);
        return NULL;
    }
    return c;
}

void cbd_collector_stop(cbd_collector *c)
{
    if (!c) return;
    pthread_mutex_lock(&c->mu);
    c->stopping = 1;
    pthread_cond_broadcast(&c->cv);
    pthread_mutex_unlock(&c->mu);
    pthread_join(c->thread, NULL);
    pthread_cond_destroy(&c->cv);
    pthread_mutex_destroy(&c->mu);
    free(c);
}

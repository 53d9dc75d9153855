/* A small thread pool for request work that must not run in a
 * libmicrohttpd callback (parsing uploads, deforming). Each thread owns an
 * engine. Tasks are FIFO; destroy drains the queue before joining. */
#include "cbd.h"

#include <stdlib.h>

typedef struct task {
    cbd_task_fn fn;
    void *arg;
    struct task *next;
} task;

struct cbd_pool {
    pthread_mutex_t mu;
    pthread_cond_t cv;
    task *head, *tail;
    int stopping;
    size_t queued, running;
    int nthreads;
    pthread_t *threads;
    char engine[16];
};

static void *pool_main(void *arg)
{
    cbd_pool *p = arg;
    cbd_engine *eng = cbd_engine_create("cpu", NULL); /* deform and parse: CPU */
    for (;;) {
        pthread_mutex_lock(&p->mu);
        while (!p->head && !p->stopping) pthread_cond_wait(&p->cv, &p->mu);
        task *t = p->head;
        if (t) {
            p->head = t->next;
            if (!p->head) p->tail = NULL;
            p->queued--;
            p->running++;
        }
        pthread_mutex_unlock(&p->mu);
        if (!t) break; /* stopping and drained */
        t->fn(t->arg, eng);
        free(t);
        pthread_mutex_lock(&p->mu);
        p->running--;
        pthread_mutex_unlock(&p->mu);
    }
    cbd_engine_free(eng);
    return NULL;
}

cbd_pool *cbd_pool_create(int nthreads, const char *engine_pref)
{
    cbd_pool *p = calloc(1, sizeof *p);
    if (!p) return NULL;
    pthread_mutex_init(&p->mu, NULL);
    pthread_cond_init(&p->cv, NULL);
    snprintf(p->engine, sizeof p->engine, "%s", engine_pref ? engine_pref : "auto");
    p->threads = calloc((size_t)nthreads, sizeof *p->threads);
    if (!p->threads) {
        cbd_pool_destroy(p);
        return NULL;
    }
    for (int i = 0; i < nthreads; i++) {
        if (pthread_create(&p->threads[i], NULL, pool_main, p)) break;
        p->nthreads++;
    }
    if (p->nthreads == 0) {
        cbd_pool_destroy(p);
        return NULL;
    }
    return p;
}

int cbd_pool_submit(cbd_pool *p, cbd_task_fn fn, void *arg)
{
    task *t = malloc(sizeof *t);
    if (!t) return -1;
    t->fn = fn;
    t->arg = arg;
    t->next = NULL;
    pthread_mutex_lock(&p->mu);
    int rc = 0;
    if (p->stopping) {
        rc = -1;
        free(t);
    } else {
        if (p->tail)
            p->tail->next = t;
        else
            p->head = t;
        p->tail = t;
        p->queued++;
        pthread_cond_signal(&p->cv);
    }
    pthread_mutex_unlock(&p->mu);
    return rc;
}

void cbd_pool_destroy(cbd_pool *p)
{
    if (!p) return;
    pthread_mutex_lock(&p->mu);
    p->stopping = 1;
    pthread_cond_broadcast(&p->cv);
    pthread_mutex_unlock(&p->mu);
    for (int i = 0; i < p->nthreads; i++) pthread_join(p->threads[i], NULL);
    free(p->threads);
    pthread_cond_destroy(&p->cv);
    pthread_mutex_destroy(&p->mu);
    free(p);
}

void cbd_pool_load(cbd_pool *p, size_t *queued, size_t *running)
{
    *queued = *running = 0;
    if (!p) return;
    pthread_mutex_lock(&p->mu);
    *queued = p->queued;
    *running = p->running;
    pthread_mutex_unlock(&p->mu);
}

/* What jobs report, as HTTP: jobs record a failure kind, the engine's
 * result code and a message; here they become a status code and an
 * RFC 9457 problem document when a job is rendered. */
#include "cbd.h"

#include <stdlib.h>
#include <string.h>

/* The problem type of each failure ("urn:cagebind:problem:<slug>"). */
static const char *failure_slug(cbd_job_failure f)
{
    switch (f) {
    case CBD_JOB_MESH_UNREADABLE: return "mesh-unreadable";
    case CBD_JOB_CAGE_UNREADABLE: return "cage-unreadable";
    case CBD_JOB_BIND_FAILED: return "bind-failed";
    case CBD_JOB_STORE_FAILED: return "store-failed";
    case CBD_JOB_INTERRUPTED: return "interrupted";
    case CBD_JOB_NO_SPACE: return "insufficient-storage";
    case CBD_JOB_OK: break;
    }
    return "job-failed";
}

int cbd_job_failure_status(cbd_job_failure f, cb_result r)
{
    switch (f) {
    case CBD_JOB_MESH_UNREADABLE:
    case CBD_JOB_CAGE_UNREADABLE: return 422;
    case CBD_JOB_BIND_FAILED:
        /* Inputs the method refuses (a harmonic grid too coarse for the
         * cage, over its memory limit) are the client's to change. */
        if (r == CB_ERR_NOMEM) return 507;
        return r == CB_ERR_INVALID || r == CB_ERR_LIMIT || r == CB_ERR_CAGE ? 422 : 500;
    case CBD_JOB_NO_SPACE: return 507;
    case CBD_JOB_STORE_FAILED:
    case CBD_JOB_INTERRUPTED:
    case CBD_JOB_OK: break;
    }
    return 500;
}

char *cbd_job_problem_text(const cbd_job_row *j)
{
    if (j->failure == CBD_JOB_OK) return NULL;
    char inst[80];
    snprintf(inst, sizeof inst, "/v1/jobs/%s", j->id);
    return cbd_problem_text(cbd_job_failure_status(j->failure, j->result),
                            failure_slug(j->failure), j->message ? j->message : "", inst);
}

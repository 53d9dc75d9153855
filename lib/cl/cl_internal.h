/* OpenCL engine internals shared by the lib/cl_ sources. Not installed. */
#ifndef CB_CL_INTERNAL_H
#define CB_CL_INTERNAL_H

#include "core/internal.h"

#define CL_USE_DEPRECATED_OPENCL_1_2_APIS
#include <CL/cl.h>

#ifndef CL_PLATFORM_NOT_FOUND_KHR
#define CL_PLATFORM_NOT_FOUND_KHR -1001
#endif

/* Generated at build time from the kernels directory (lib/tools/embed.c). */
typedef struct {
    const char *name;
    const char *text;
} cbi_embedded_kernel;
extern const cbi_embedded_kernel cbi_embedded_kernels[];

/* Records the failing call and its line in *err, sets rc and jumps to the
 * function's `cleanup` label. Needs `cb_result rc` and `cb_error *err` in
 * scope. */
#define CB_CL(call)                                                                           \
    do {                                                                                      \
        cl_int cbi_cl_st_ = (call);                                                           \
        if (cbi_cl_st_ != CL_SUCCESS) {                                                       \
            rc = cbi_fail(err, CB_ERR_OPENCL, __FILE__, __LINE__, -1, "%.*s failed: %s (%d)", \
                          cbi_cl_name_len(#call), #call, cbi_cl_status_name(cbi_cl_st_),      \
                          (int)cbi_cl_st_);                                                   \
            goto cleanup;                                                                     \
        }                                                                                     \
    } while (0)

/* For calls that return an object and report through their last argument:
 * `x = clCreateBuffer(..., &st); CB_CL_ST(st, "clCreateBuffer");` */
#define CB_CL_ST(st, name)                                                                  \
    do {                                                                                    \
        if ((st) != CL_SUCCESS) {                                                           \
            rc = cbi_fail(err, CB_ERR_OPENCL, __FILE__, __LINE__, -1, "%s failed: %s (%d)", \
                          name, cbi_cl_status_name(st), (int)(st));                         \
            goto cleanup;                                                                   \
        }                                                                                   \
    } while (0)

const char *cbi_cl_status_name(cl_int st);
/* Length of the function name in a call's text ("clFoo(a, b)" -> 5). */
int cbi_cl_name_len(const char *call_text);

/* Point vectors per work-item of the bind kernels on CPU devices (CB_NB in
 * their source; 1 on GPUs). */
#ifndef CB_BIND_NB
#define CB_BIND_NB 4
#endif

/* CB_K_MVC / CB_K_GREEN keep their scratch in local memory, the _G
 * variants in a global buffer (see compose_source in cl_runtime.c). */
enum {
    CB_K_MVC,
    CB_K_GREEN,
    CB_K_DEFORM,
    CB_K_FMA,
    CB_K_COPY,
    CB_K_MVC_G,
    CB_K_GREEN_G,
    CB_K_COUNT
};

typedef struct cbi_cl_program {
    cl_program prog;
    cl_kernel k[CB_K_COUNT];
    unsigned vw; /* points per vector (explicit vector width) */
    unsigned nb; /* vectors per bind work-item (CB_NB) */
} cbi_cl_program;

struct cb_cl_engine {
    cb_cl_device_info info;
    cl_platform_id platform;
    cl_device_id device;
    cl_context ctx;
    cl_command_queue queue;
    cbi_cl_program prog[2]; /* by cb_precision (FP64, FP32); prog == NULL until built */
    cl_program harmonic;    /* the harmonic solver's; NULL until built */
    char cache_dir[1024];
    char kernel_dir[1024]; /* "" = embedded sources */
    int is_pocl;
    cl_ulong local_mem; /* CL_DEVICE_LOCAL_MEM_SIZE */
    /* Tuning hooks for benches (bench/bench_bind.c): extra build options
     * per precision (set before the program is built) and the seconds spent
     * in bind kernels alone and the points handed to the host (fp64
     * reference or Green's exterior extension), accumulated by cb_bind_cl. */
    char extra_opts[2][256]; /* by cb_precision, as prog */
    unsigned vw_override[2]; /* by cb_precision; 0: the default vector width */
    /* Tests: run the bind kernels' global-scratch variants (what GPUs and
     * cages too large for local memory use) on any device. */
    int force_global_scratch;
    double kernel_s;
    size_t host_pts;
};

/* Builds (or loads from cache) the program of precision p. */
cb_result cbi_cl_program_get(cb_cl_engine *e, cb_precision p, cbi_cl_program **out,
                             cb_error *err);
/* The harmonic solver's program (kernels/harmonic.cl), built on first use
 * like the others; *out stays owned by the engine (create kernels from it,
 * do not release it). A kernel file edited in kernel_dir is not reread by
 * an engine that has built it. */
cb_result cbi_cl_harmonic_program(cb_cl_engine *e, cl_program *out, cb_error *err);

/* cb_deform_cl with the engine's choice made explicit: use_kernel = 0
 * delegates to cb_deform (OpenBLAS; what CPU devices do), 1 runs the device
 * kernel (what GPUs do; tests run it on any device). */
cb_result cbi_cl_deform_select(cb_cl_engine *e, const cb_weights *w, const cb_mesh *rest_cage,
                               const double *deformed, size_t nframes, const double *rest_pts,
                               const cb_deform_options *opt, cb_precision prec, int use_kernel,
                               double *out, cb_error *err);

/* Unnormalized MVC weights of npts points (npts x nv, row-major, in the
 * kernel's scale: w_i = m . X_i / (2 det), proportional to the normalized
 * row), computed on the device in precision prec; flag[i] = 1 marks a point
 * the kernel hands back (near a vertex or face, sliver, zero or non-finite
 * sum; its row is zero): the caller computes those itself. For
 * interior-distance MVC (lib/cl/cl_imvc.c hands it to lib/coords/imvc.c),
 * which rescales the weights per vertex before normalizing. */
cb_result cbi_cl_mvc_unnormalized(cb_cl_engine *e, const cb_mesh *cage, const double *pts,
                                  size_t npts, double tol_rel, cb_precision prec, double *w,
                                  unsigned char *flag, cb_error *err);

/* cb_bind_imvc with the product's engine made explicit: product_kernel = 1
 * computes Lambda D2 with the device kernel (what GPUs do), 0 with OpenBLAS
 * over the buffers' host memory (CPU devices; tests and benches run both). */
cb_result cbi_cl_bind_imvc_select(const cb_mesh *cage, const double *pts, size_t npts,
                                  const cb_imvc_options *opt, int product_kernel,
                                  cb_weights *out, cb_imvc_report *rep, cb_error *err);

/* Quad mean value coordinates on the device (kernels/qmvc.cl), as
 * cb_bind_qmvc computes them (cb_bind_method's qmvc with an engine): rows
 * normalized on the host, flagged points by the fp64 reference; a cage
 * without quads is MVC's device bind. */
cb_result cbi_cl_bind_qmvc(cb_cl_engine *e, const cb_mesh *cage, const double *pts, size_t npts,
                           const cb_bind_options *opt, cb_precision prec, cb_weights *out,
                           cb_error *err);

/* Kernel names, for benches and tests that time the raw kernels. */
extern const char *const cbi_cl_kernel_names[CB_K_COUNT];

/* Wall clock in seconds (CLOCK_MONOTONIC). */
double cbi_cl_now(void);

#endif

/* nmpc_mex.c - part of the nmpcgen solver sources (bindings/), copied verbatim by nmpcgen generate --mex.
 *
 * The MEX function of one generated solver, for Octave (mkoctfile --mex) and MATLAB (mex): one solver and
 * one observer live in the MEX file's static memory between calls (`clear <name>_nmpc` drops them);
 * the first argument names the command. docs/bindings.md lists the commands.
 *
 * Compiled through a generated <name>_mex.c, which includes <name>_solver.h, defines NMPC_PREFIXED /
 * NMPC_PREFIXED_UPPER, includes nmpc_names.h and defines NMPC_MEX_NAME (the function's name, a string)
 * and the spec's names (NMPC_BINDING_INPUT_NAMES, _OUTPUT_NAMES, _ROW_NAMES: comma-separated string
 * literals) before it includes this file. Vectors are taken as any real double vector of the right
 * length and returned as columns; indices of outputs, inputs and rows are 1-based (rows also by name),
 * stages are 0..N as in the C API.
 */
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include "mex.h"

#if !defined(NMPC_N) || !defined(NMPC_MEX_NAME) || !defined(NMPC_BINDING_ROW_NAMES)
#error "nmpc_mex.c is compiled through a generated <name>_mex.c, which defines the names"
#endif

static const char *const mex_input_names[] = {NMPC_BINDING_INPUT_NAMES};
static const char *const mex_output_names[] = {NMPC_BINDING_OUTPUT_NAMES};
static const char *const mex_row_names[] = {NMPC_BINDING_ROW_NAMES};

static nmpc_solver mex_solver; /* static storage: the persistent state (large for the stack) */
static nmpc_model mex_observer;
static int mex_ready = 0;
static char mex_command[48];

static void mex_init(void)
{
    nmpc_solver_init(&mex_solver);
    NMPC_PREFIXED(model_init)(&mex_observer);
    mex_ready = 1;
}

static void mex_fail(const char *id, const char *text)
{
    char ident[96], msg[600];
    sprintf(ident, "%.40s:%.40s", NMPC_MEX_NAME, id);
    /* Octave puts "<name>: " before the message, MATLAB names the function in its "Error using" line */
    sprintf(msg, "'%.47s': %.500s", mex_command, text);
    mexErrMsgIdAndTxt(ident, "%s", msg);
}

static void mex_nargs(int nrhs, int lo, int hi, const char *usage)
{
    char msg[300];
    if (nrhs - 1 < lo || nrhs - 1 > hi) {
        if (lo == hi)
            sprintf(msg, "expected %d argument%s after the command, got %d; usage: %.200s", lo, lo == 1 ? "" : "s",
                    nrhs - 1, usage);
        else
            sprintf(msg, "expected %d to %d arguments after the command, got %d; usage: %.200s", lo, hi, nrhs - 1, usage);
        mex_fail("nargin", msg);
    }
}

/* "3x1 double", "1x2 char", ... for a message */
static void mex_describe(const mxArray *a, char *out)
{
    sprintf(out, "%lux%lu %.20s", (unsigned long)mxGetM(a), (unsigned long)mxGetN(a), mxGetClassName(a));
}

static void mex_check_real(const mxArray *a, const char *name)
{
    char got[64], msg[200];
    if (!mxIsDouble(a) || mxIsComplex(a) || mxIsSparse(a)) {
        mex_describe(a, got);
        sprintf(msg, "%.40s must be a real, full double array, got %s", name, got);
        mex_fail("argument", msg);
    }
}

/* a vector of n elements (row or column) into out */
static void mex_vector(const mxArray *a, const char *name, int n, nmpc_real *out)
{
    char got[64], msg[200];
    const double *p;
    int i;
    mex_check_real(a, name);
    if ((size_t)mxGetNumberOfElements(a) != (size_t)n || (mxGetM(a) != 1 && mxGetN(a) != 1)) {
        mex_describe(a, got);
        sprintf(msg, "%.40s must be a vector of %d elements, got %s", name, n, got);
        mex_fail("shape", msg);
    }
    p = mxGetPr(a);
    for (i = 0; i < n; ++i)
        out[i] = (nmpc_real)p[i];
}

/* a rows x cols matrix (MATLAB's column-major layout) into row-major out */
static void mex_matrix(const mxArray *a, const char *name, int rows, int cols, nmpc_real *out)
{
    char got[64], msg[200];
    const double *p;
    int i, j;
    mex_check_real(a, name);
    if (mxGetNumberOfDimensions(a) != 2 || mxGetM(a) != (size_t)rows || mxGetN(a) != (size_t)cols) {
        mex_describe(a, got);
        sprintf(msg, "%.40s must be %dx%d, got %s", name, rows, cols, got);
        mex_fail("shape", msg);
    }
    p = mxGetPr(a);
    for (i = 0; i < rows; ++i)
        for (j = 0; j < cols; ++j)
            out[i * cols + j] = (nmpc_real)p[j * rows + i];
}

static double mex_scalar(const mxArray *a, const char *name)
{
    char got[64], msg[200];
    mex_check_real(a, name);
    if (mxGetNumberOfElements(a) != 1) {
        mex_describe(a, got);
        sprintf(msg, "%.40s must be a scalar, got %s", name, got);
        mex_fail("shape", msg);
    }
    return mxGetScalar(a);
}

/* a 1-based index 1..n, or (when names is not NULL) one of names; returns 0-based */
static int mex_index(const mxArray *a, const char *name, int n, const char *const *names)
{
    char text[64], msg[300];
    double v;
    int i;
    if (names != NULL && mxIsChar(a)) {
        mxGetString(a, text, sizeof text);
        for (i = 0; i < n; ++i)
            if (strcmp(text, names[i]) == 0)
                return i;
        sprintf(msg, "%.40s: unknown name '%.60s'", name, text);
        mex_fail("index", msg);
    }
    v = mex_scalar(a, name);
    if (!(v >= 1 && v <= n && v == (double)(int)v)) {
        sprintf(msg, "%.40s must be an integer in 1..%d%s, got %g", name, n, names != NULL ? " or a name" : "", v);
        mex_fail("index", msg);
    }
    return (int)v - 1;
}

static mxArray *mex_column(const nmpc_real *v, int n)
{
    mxArray *a = mxCreateDoubleMatrix((size_t)n, 1, mxREAL);
    double *p = mxGetPr(a);
    int i;
    for (i = 0; i < n; ++i)
        p[i] = (double)v[i];
    return a;
}

/* row-major rows x cols into a MATLAB matrix */
static mxArray *mex_rows(const nmpc_real *v, int rows, int cols)
{
    mxArray *a = mxCreateDoubleMatrix((size_t)rows, (size_t)cols, mxREAL);
    double *p = mxGetPr(a);
    int i, j;
    for (i = 0; i < rows; ++i)
        for (j = 0; j < cols; ++j)
            p[j * rows + i] = (double)v[i * cols + j];
    return a;
}

static mxArray *mex_cellstr(const char *const *names, int n)
{
    mxArray *c = mxCreateCellMatrix(1, (size_t)n);
    int i;
    for (i = 0; i < n; ++i)
        mxSetCell(c, (size_t)i, mxCreateString(names[i]));
    return c;
}

static mxArray *mex_struct(int n, const char **fields, mxArray **values)
{
    mxArray *s = mxCreateStructMatrix(1, 1, n, fields);
    int i;
    for (i = 0; i < n; ++i)
        mxSetFieldByNumber(s, 0, i, values[i]);
    return s;
}

/* ---- options: the fields of nmpc_options by name ---- */
typedef struct {
    const char *name;
    size_t offset;  /* of the field in nmpc_options */
    int is_int;     /* 1: an int field, 0: an nmpc_real field */
} mex_option_field;
#define MEX_INT_OPTION(f) {#f, offsetof(nmpc_options, f), 1}
#define MEX_REAL_OPTION(f) {#f, offsetof(nmpc_options, f), 0}
#define MEX_OPTION_COUNT 15
static const mex_option_field mex_option_fields[MEX_OPTION_COUNT] = {
    MEX_INT_OPTION(rti), MEX_INT_OPTION(max_sqp_iterations), MEX_REAL_OPTION(tol_stationarity),
    MEX_REAL_OPTION(tol_constraint), MEX_INT_OPTION(line_search), MEX_INT_OPTION(max_line_search_steps),
    MEX_REAL_OPTION(regularization), MEX_INT_OPTION(qp_max_iterations), MEX_REAL_OPTION(qp_tolerance),
    MEX_REAL_OPTION(qp_complementarity_tolerance), MEX_INT_OPTION(qp_warm_start), MEX_INT_OPTION(warm_start),
    MEX_REAL_OPTION(rti_input_step_limit), MEX_INT_OPTION(jacobian_cache), MEX_INT_OPTION(rti_preparation_iterations)};

/* option k's field in the solver's options: *ip for an int field, *rp for an nmpc_real one, the other NULL */
static void mex_option_slot(int k, int **ip, nmpc_real **rp)
{
    char *field = (char *)&mex_solver.opt + mex_option_fields[k].offset;
    *ip = mex_option_fields[k].is_int ? (int *)(void *)field : NULL;
    *rp = mex_option_fields[k].is_int ? NULL : (nmpc_real *)(void *)field;
}

static mxArray *mex_options(void)
{
    mxArray *values[MEX_OPTION_COUNT];
    const char *names[MEX_OPTION_COUNT];
    int k, *ip;
    nmpc_real *rp;
    for (k = 0; k < MEX_OPTION_COUNT; ++k) {
        mex_option_slot(k, &ip, &rp);
        values[k] = mxCreateDoubleScalar(ip != NULL ? (double)*ip : (double)*rp);
        names[k] = mex_option_fields[k].name;
    }
    return mex_struct(MEX_OPTION_COUNT, names, values);
}

static void mex_set_option(const mxArray *name_arg, const mxArray *value_arg)
{
    char name[64], msg[300];
    int k, *ip;
    nmpc_real *rp;
    double v;
    if (!mxIsChar(name_arg))
        mex_fail("argument", "name must be a string (an option of the 'problem' command's options struct)");
    mxGetString(name_arg, name, sizeof name);
    v = mex_scalar(value_arg, "value");
    for (k = 0; k < MEX_OPTION_COUNT; ++k)
        if (strcmp(name, mex_option_fields[k].name) == 0)
            break;
    if (k == MEX_OPTION_COUNT) {
        sprintf(msg, "name: unknown option '%.60s'", name);
        mex_fail("option", msg);
    }
    mex_option_slot(k, &ip, &rp);
    if (ip != NULL) {
        if (v != (double)(int)v) {
            sprintf(msg, "value: option %.40s takes an integer, got %g", name, v);
            mex_fail("option", msg);
        }
        *ip = (int)v;
    } else {
        *rp = (nmpc_real)v;
    }
}

static mxArray *mex_stats(void)
{
    static const char *fields[] = {"status", "status_string", "sqp_iterations", "qp_iterations", "qp_iterations_max",
                                   "line_search_steps", "qp_status", "kkt_stationarity", "kkt_constraint", "defect",
                                   "cost", "time_total", "time_linearize", "time_qp", "time_line_search",
                                   "time_feedback"};
    const nmpc_stats *st = nmpc_solver_get_stats(&mex_solver);
    mxArray *v[16];
    v[0] = mxCreateDoubleScalar(st->status);
    v[1] = mxCreateString(nmpc_status_string(st->status));
    v[2] = mxCreateDoubleScalar(st->sqp_iterations);
    v[3] = mxCreateDoubleScalar(st->qp_iterations);
    v[4] = mxCreateDoubleScalar(st->qp_iterations_max);
    v[5] = mxCreateDoubleScalar(st->line_search_steps);
    v[6] = mxCreateDoubleScalar(st->qp_status);
    v[7] = mxCreateDoubleScalar((double)st->kkt_stationarity);
    v[8] = mxCreateDoubleScalar((double)st->kkt_constraint);
    v[9] = mxCreateDoubleScalar((double)st->defect);
    v[10] = mxCreateDoubleScalar((double)st->cost);
    v[11] = mxCreateDoubleScalar(st->time_total);
    v[12] = mxCreateDoubleScalar(st->time_linearize);
    v[13] = mxCreateDoubleScalar(st->time_qp);
    v[14] = mxCreateDoubleScalar(st->time_line_search);
    v[15] = mxCreateDoubleScalar(st->time_feedback);
    return mex_struct(16, fields, v);
}

static mxArray *mex_info(void)
{
    static const char *fields[] = {"name", "spec_hash", "qp_method", "real", "N", "NX", "NU", "NY", "NV", "NG",
                                   "input_names", "output_names", "row_names"};
    mxArray *v[13];
    v[0] = mxCreateString(NMPC_MEX_NAME);
    v[1] = mxCreateString(NMPC_PREFIXED_UPPER(SPEC_HASH));
    v[2] = mxCreateString(NMPC_PREFIXED_UPPER(QP_METHOD_NAME));
    v[3] = mxCreateString(NMPC_REAL_IS_FLOAT ? "single" : "double");
    v[4] = mxCreateDoubleScalar(NMPC_N);
    v[5] = mxCreateDoubleScalar(NMPC_NX);
    v[6] = mxCreateDoubleScalar(NMPC_NU);
    v[7] = mxCreateDoubleScalar(NMPC_NY);
    v[8] = mxCreateDoubleScalar(NMPC_NV);
    v[9] = mxCreateDoubleScalar(NMPC_NG);
    v[10] = mex_cellstr(mex_input_names, NMPC_NU);
    v[11] = mex_cellstr(mex_output_names, NMPC_NY);
    v[12] = mex_cellstr(mex_row_names, NMPC_NG);
    return mex_struct(13, fields, v);
}

static mxArray *mex_problem(void)
{
    static const char *fields[] = {"y_ref", "u_ref", "w_y", "w_u", "w_du", "terminal_weight", "g_lower", "g_upper",
                                   "options"};
    mxArray *v[9];
    v[0] = mex_rows(&mex_solver.y_ref[0][0], NMPC_N + 1, NMPC_NY);
    v[1] = mex_column(mex_solver.u_ref, NMPC_NU);
    v[2] = mex_column(mex_solver.w_y, NMPC_NY);
    v[3] = mex_column(mex_solver.w_u, NMPC_NU);
    v[4] = mex_column(mex_solver.w_du, NMPC_NU);
    v[5] = mxCreateDoubleScalar((double)mex_solver.terminal_weight);
    v[6] = mex_column(mex_solver.g_lower, NMPC_NG);
    v[7] = mex_column(mex_solver.g_upper, NMPC_NG);
    v[8] = mex_options();
    return mex_struct(9, fields, v);
}

static void mex_set_state(const mxArray *const *a)
{
    nmpc_real x[NMPC_NX], y_prev[NMPC_NY], u_prev[NMPC_NU];
    mex_vector(a[0], "x", NMPC_NX, x);
    mex_vector(a[1], "y_prev", NMPC_NY, y_prev);
    mex_vector(a[2], "u_prev", NMPC_NU, u_prev);
    nmpc_solver_set_initial_state(&mex_solver, x, y_prev, u_prev);
}

/* a vector of NY: every stage; an (N+1) x NY matrix: stage by stage (row k = stage k) */
static void mex_set_reference(const mxArray *a)
{
    nmpc_real y[(NMPC_N + 1) * NMPC_NY];
    int k;
    if (mxGetNumberOfElements(a) == (size_t)NMPC_NY && (mxGetM(a) == 1 || mxGetN(a) == 1)) {
        mex_vector(a, "y_ref", NMPC_NY, y);
        nmpc_solver_set_reference_all(&mex_solver, y);
        return;
    }
    if (mxGetM(a) != (size_t)(NMPC_N + 1)) {
        char got[64], msg[200];
        mex_check_real(a, "y_ref");
        mex_describe(a, got);
        sprintf(msg, "y_ref must be a vector of %d elements or a %dx%d matrix, got %s", NMPC_NY, NMPC_N + 1, NMPC_NY, got);
        mex_fail("shape", msg);
    }
    mex_matrix(a, "y_ref", NMPC_N + 1, NMPC_NY, y);
    for (k = 0; k <= NMPC_N; ++k)
        nmpc_solver_set_reference(&mex_solver, k, y + k * NMPC_NY);
}

/* [u, status, stats] of a solve or feedback */
static void mex_results(int nlhs, mxArray *plhs[], int status)
{
    nmpc_real u[NMPC_NU];
    nmpc_solver_get_control(&mex_solver, u);
    plhs[0] = mex_column(u, NMPC_NU);
    if (nlhs > 1)
        plhs[1] = mxCreateString(nmpc_status_string(status));
    if (nlhs > 2)
        plhs[2] = mex_stats();
}

static void mex_outputs(int nlhs, int most)
{
    char msg[120];
    if (nlhs > most) {
        sprintf(msg, "at most %d output%s, %d requested", most, most == 1 ? "" : "s", nlhs);
        mex_fail("nargout", msg);
    }
}

void mexFunction(int nlhs, mxArray *plhs[], int nrhs, const mxArray *prhs[])
{
    const mxArray *const *a = prhs + 1; /* the arguments after the command */
    strcpy(mex_command, "?");
    if (nrhs < 1 || !mxIsChar(prhs[0]))
        mex_fail("command", "the first argument must be a command: 'solve', 'feedback', 'prepare', 'control', "
                            "'plan', 'stats', 'info', 'problem', 'init', 'set_*', 'observe', 'step', ...");
    mxGetString(prhs[0], mex_command, sizeof mex_command);
    if (!mex_ready)
        mex_init();

    if (strcmp(mex_command, "init") == 0 || strcmp(mex_command, "reset") == 0) {
        mex_nargs(nrhs, 0, 0, "init");
        mex_outputs(nlhs, 0);
        mex_init();
    } else if (strcmp(mex_command, "info") == 0) {
        mex_nargs(nrhs, 0, 0, "info = f('info')");
        mex_outputs(nlhs, 1);
        plhs[0] = mex_info();
    } else if (strcmp(mex_command, "problem") == 0) {
        mex_nargs(nrhs, 0, 0, "p = f('problem')");
        mex_outputs(nlhs, 1);
        plhs[0] = mex_problem();
    } else if (strcmp(mex_command, "solve") == 0 || strcmp(mex_command, "feedback") == 0) {
        const int solve = mex_command[0] == 's';
        mex_nargs(nrhs, 0, solve ? 4 : 3, solve ? "[u, status, stats] = f('solve'[, x, y_prev, u_prev, y_ref])"
                                                : "[u, status, stats] = f('feedback'[, x, y_prev, u_prev])");
        if (nrhs - 1 != 0 && nrhs - 1 != (solve ? 4 : 3))
            mex_fail("nargin", solve ? "takes no arguments (the state and references set before) or x, y_prev, u_prev, y_ref"
                                     : "takes no arguments (the state set before) or x, y_prev, u_prev");
        mex_outputs(nlhs, 3);
        if (nrhs - 1 >= 3)
            mex_set_state(a);
        if (nrhs - 1 == 4)
            mex_set_reference(a[3]);
        mex_results(nlhs, plhs, solve ? nmpc_solver_solve(&mex_solver) : nmpc_solver_feedback(&mex_solver));
    } else if (strcmp(mex_command, "prepare") == 0) {
        mex_nargs(nrhs, 0, 0, "status = f('prepare')");
        mex_outputs(nlhs, 1);
        plhs[0] = mxCreateString(nmpc_status_string(nmpc_solver_prepare(&mex_solver)));
    } else if (strcmp(mex_command, "control") == 0) {
        nmpc_real u[NMPC_NU];
        mex_nargs(nrhs, 0, 0, "u = f('control')");
        mex_outputs(nlhs, 1);
        nmpc_solver_get_control(&mex_solver, u);
        plhs[0] = mex_column(u, NMPC_NU);
    } else if (strcmp(mex_command, "plan") == 0) {
        nmpc_real u[NMPC_N][NMPC_NU], y[NMPC_N][NMPC_NY], x[NMPC_N + 1][NMPC_NX];
        mex_nargs(nrhs, 0, 0, "[u, y, x] = f('plan')");
        mex_outputs(nlhs, 3);
        nmpc_solver_get_plan(&mex_solver, u, nlhs > 1 ? y : NULL, nlhs > 2 ? x : NULL);
        plhs[0] = mex_rows(&u[0][0], NMPC_N, NMPC_NU);
        if (nlhs > 1)
            plhs[1] = mex_rows(&y[0][0], NMPC_N, NMPC_NY);
        if (nlhs > 2)
            plhs[2] = mex_rows(&x[0][0], NMPC_N + 1, NMPC_NX);
    } else if (strcmp(mex_command, "stats") == 0) {
        mex_nargs(nrhs, 0, 0, "s = f('stats')");
        mex_outputs(nlhs, 1);
        plhs[0] = mex_stats();
    } else if (strcmp(mex_command, "set_initial_state") == 0) {
        mex_nargs(nrhs, 3, 3, "f('set_initial_state', x, y_prev, u_prev)");
        mex_outputs(nlhs, 0);
        mex_set_state(a);
    } else if (strcmp(mex_command, "set_reference") == 0) {
        mex_nargs(nrhs, 1, 2, "f('set_reference', y_ref[, stage 0..N])");
        mex_outputs(nlhs, 0);
        if (nrhs - 1 == 2) {
            nmpc_real y[NMPC_NY];
            const double k = mex_scalar(a[1], "stage");
            if (!(k >= 0 && k <= NMPC_N && k == (double)(int)k)) {
                char msg[120];
                sprintf(msg, "stage must be an integer in 0..%d, got %g", NMPC_N, k);
                mex_fail("index", msg);
            }
            mex_vector(a[0], "y_ref", NMPC_NY, y);
            nmpc_solver_set_reference(&mex_solver, (int)k, y);
        } else {
            mex_set_reference(a[0]);
        }
    } else if (strcmp(mex_command, "set_input_reference") == 0) {
        nmpc_real u[NMPC_NU];
        mex_nargs(nrhs, 1, 1, "f('set_input_reference', u_ref)");
        mex_outputs(nlhs, 0);
        mex_vector(a[0], "u_ref", NMPC_NU, u);
        nmpc_solver_set_input_reference(&mex_solver, u);
    } else if (strcmp(mex_command, "set_output_weight") == 0) {
        int i;
        double w;
        mex_nargs(nrhs, 2, 2, "f('set_output_weight', output 1..NY or name, w)");
        mex_outputs(nlhs, 0);
        i = mex_index(a[0], "output", NMPC_NY, mex_output_names);
        w = mex_scalar(a[1], "w");
        if (nmpc_solver_set_output_weight(&mex_solver, i, (nmpc_real)w) != 0)
            mex_fail("value", "w: the solver refused the weight");
    } else if (strcmp(mex_command, "set_input_weight") == 0) {
        int j;
        double w, w_rate;
        mex_nargs(nrhs, 3, 3, "f('set_input_weight', input 1..NU or name, w, w_rate)");
        mex_outputs(nlhs, 0);
        j = mex_index(a[0], "input", NMPC_NU, mex_input_names);
        w = mex_scalar(a[1], "w");
        w_rate = mex_scalar(a[2], "w_rate");
        if (nmpc_solver_set_input_weight(&mex_solver, j, (nmpc_real)w, (nmpc_real)w_rate) != 0)
            mex_fail("value", "w, w_rate: the solver refused the weights");
    } else if (strcmp(mex_command, "set_row_bounds") == 0) {
        int g;
        double lo, hi;
        mex_nargs(nrhs, 3, 3, "f('set_row_bounds', row 1..NG or name, lower, upper)");
        mex_outputs(nlhs, 0);
        g = mex_index(a[0], "row", NMPC_NG, mex_row_names);
        lo = mex_scalar(a[1], "lower");
        hi = mex_scalar(a[2], "upper");
        if (nmpc_solver_set_row_bounds(&mex_solver, g, (nmpc_real)lo, (nmpc_real)hi) != 0) {
            char msg[160]; /* the row is valid: the solver refuses only lower > upper (or a NaN) */
            sprintf(msg, "lower, upper: lower %g > upper %g", lo, hi);
            mex_fail("value", msg);
        }
    } else if (strcmp(mex_command, "set_option") == 0) {
        mex_nargs(nrhs, 2, 2, "f('set_option', name, value)");
        mex_outputs(nlhs, 0);
        mex_set_option(a[0], a[1]);
    } else if (strcmp(mex_command, "observer_init") == 0) {
        mex_nargs(nrhs, 0, 0, "f('observer_init')");
        mex_outputs(nlhs, 0);
        NMPC_PREFIXED(model_init)(&mex_observer);
    } else if (strcmp(mex_command, "observe") == 0) {
        nmpc_real u[NMPC_NU], y[NMPC_NY], y_pred[NMPC_NY];
        mex_nargs(nrhs, 2, 2, "y_predicted = f('observe', u_applied, y_measured)");
        mex_outputs(nlhs, 1);
        mex_vector(a[0], "u_applied", NMPC_NU, u);
        mex_vector(a[1], "y_measured", NMPC_NY, y);
        NMPC_PREFIXED(model_observe)(&mex_observer, u, y, y_pred);
        plhs[0] = mex_column(y_pred, NMPC_NY);
    } else if (strcmp(mex_command, "observer_state") == 0) {
        mex_nargs(nrhs, 0, 0, "[x, y_prev] = f('observer_state')");
        mex_outputs(nlhs, 2);
        plhs[0] = mex_column(mex_observer.x, NMPC_NX);
        if (nlhs > 1)
            plhs[1] = mex_column(mex_observer.y_prev, NMPC_NY);
    } else if (strcmp(mex_command, "network_input") == 0) {
        nmpc_real u[NMPC_NU], y[NMPC_NY], v[NMPC_NV];
        mex_nargs(nrhs, 2, 2, "v = f('network_input', u, y_prev)");
        mex_outputs(nlhs, 1);
        mex_vector(a[0], "u", NMPC_NU, u);
        mex_vector(a[1], "y_prev", NMPC_NY, y);
        NMPC_PREFIXED(model_network_input)(u, y, v);
        plhs[0] = mex_column(v, NMPC_NV);
    } else if (strcmp(mex_command, "step") == 0 || strcmp(mex_command, "step_jac") == 0) {
        nmpc_real x[NMPC_NX], v[NMPC_NV], xn[NMPC_NX], y[NMPC_NY];
        nmpc_real A[NMPC_NX][NMPC_NX], B[NMPC_NX][NMPC_NV], C[NMPC_NY][NMPC_NX], D[NMPC_NY][NMPC_NV];
        const int jac = mex_command[4] == '_';
        mex_nargs(nrhs, 2, 2, jac ? "[x_next, y, A, B, C, D] = f('step_jac', x, v)" : "[x_next, y] = f('step', x, v)");
        mex_outputs(nlhs, jac ? 6 : 2);
        mex_vector(a[0], "x", NMPC_NX, x);
        mex_vector(a[1], "v", NMPC_NV, v);
        if (jac)
            NMPC_PREFIXED(model_step_jac)(x, v, xn, y, A, B, C, D);
        else
            NMPC_PREFIXED(model_step)(x, v, xn, y);
        plhs[0] = mex_column(xn, NMPC_NX);
        if (nlhs > 1)
            plhs[1] = mex_column(y, NMPC_NY);
        if (jac && nlhs > 2) {
            plhs[2] = mex_rows(&A[0][0], NMPC_NX, NMPC_NX);
            if (nlhs > 3)
                plhs[3] = mex_rows(&B[0][0], NMPC_NX, NMPC_NV);
            if (nlhs > 4)
                plhs[4] = mex_rows(&C[0][0], NMPC_NY, NMPC_NX);
            if (nlhs > 5)
                plhs[5] = mex_rows(&D[0][0], NMPC_NY, NMPC_NV);
        }
    } else {
        mex_fail("command", "unknown command; valid: init, info, problem, solve, prepare, feedback, control, plan, stats, "
                            "set_initial_state, set_reference, set_input_reference, set_output_weight, set_input_weight, "
                            "set_row_bounds, set_option, observer_init, observe, observer_state, network_input, step, step_jac");
    }
}

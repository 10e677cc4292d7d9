/*
 * _ccdyn_fast: the thin Python entry to the C library for the hot calls.
 *
 * A CPython extension (vectorcall, the NumPy C API, GIL released around batch calls) that
 * takes float64 C-contiguous arrays that already have the robot's shape and calls ccdyn.h.
 * It never raises for bad input: it returns None when it cannot take the arguments as they
 * are (lists, other dtypes, broadcasting shapes, ...), when the C code rejects the state, or
 * when the result needs a conditioning check (paper chart, theta < 1e-3); the Python caller
 * then takes its full path, which validates, explains and warns. On the good path the call
 * costs a few hundred nanoseconds on top of the C time.
 *
 *   Kernels(n_segments, p[, actuation_map[, tensions]]): the calls of one robot (p: its
 *   parameter array, kept alive). actuation_map (optional): the robot's map from its
 *   actuation (m values: a section's three actuator forces, or tendon tensions) to the
 *   arcs' actuator forces, a float64 C-contiguous (3 n_segments, m) matrix, tau_arc =
 *   actuation_map @ tau, summed over its nonzero entries in column order (an entry 1 copies
 *   the value exactly: 1 x v = v); tensions true: the actuation must be >= 0 (tendons only
 *   pull). Robot's per-call path of sections of several arcs and of tendons.
 *     .generalized_forces(q, qd, qdd)      -> ndarray (shape of q) or None
 *     .inverse_dynamics(q, qd, qdd)        -> ndarray (shape of q) or None
 *     .forward_dynamics(q, qd, tau, method) -> ndarray (shape of q) or None; method "direct",
 *                                              "paper", "aba" or "cholesky"; with an
 *                                              actuation_map tau is (..., m), mapped in C
 *     .actuation(tau)                      -> the arcs' forces (..., 3 n_segments) of tau
 *                                             (..., m) through actuation_map, or None (no
 *                                             map, or tau not finite or, with tensions,
 *                                             below 0)
 *     .mass_matrix(q)                      -> ndarray (shape of q + (n,)) or None
 *     .inverse_dynamics_derivatives(q, qd, qdd[, ext, want_wrench])
 *                                          -> (..., 3, n, n): d tau_load / d(q, qd, qdd), or
 *                                             None; ext None or the loads (..., 15) of
 *                                             ccdyn.h; want_wrench: a pair, with
 *                                             d tau_load / d w (..., n, 6)
 *     .forward_dynamics_derivatives(q, qd, tau[, ext, want_wrench])
 *                                          -> (..., 3, n, n): d qdd / d(q, qd, tau_arc), or
 *                                             None; with an actuation map tau is (..., m),
 *                                             mapped in C, and the last block is by the
 *                                             arcs' forces (the caller maps it back)
 *     .pose(q, s)                          -> (position (..., 3), rotation (..., 3, 3)) or
 *                                             None; s a float (numpy.float64 too) or an
 *                                             int in [0, total rest length], the station
 *                                             as core/stations.py locates it
 *     .jacobian(q, s)                      -> ndarray (..., 6, n) or None
 */
#define PY_SSIZE_T_CLEAN
#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#include <Python.h>
#include <numpy/arrayobject.h>
#include <math.h>
#include <stdlib.h>
#include "ccdyn.h"
#include "ccdyn_derivatives.h"

#define STACK_WORK 4096
#define NEAR_STRAIGHT 1e-3
#define RELEASE_GIL_SEGMENTS 16   /* segments x states */

/* a float64, aligned, native-order, C-contiguous ndarray, or NULL */
static PyArrayObject *take(PyObject *obj)
{
    if (!PyArray_Check(obj)) return NULL;
    PyArrayObject *a = (PyArrayObject *)obj;
    if (PyArray_TYPE(a) != NPY_DOUBLE || !PyArray_IS_C_CONTIGUOUS(a) || !PyArray_ISALIGNED(a)
        || !PyArray_ISNOTSWAPPED(a))
        return NULL;
    return a;
}

static int same_shape(PyArrayObject *a, PyArrayObject *b)
{
    const int nd = PyArray_NDIM(a);
    if (nd != PyArray_NDIM(b)) return 0;
    const npy_intp *da = PyArray_DIMS(a), *db = PyArray_DIMS(b);
    for (int k = 0; k < nd; ++k)
        if (da[k] != db[k]) return 0;
    return 1;
}

static int near_straight(const double *p, const double *q, npy_intp count)
{
    if (p[CCDYN_P_CHART] != CCDYN_CHART_PAPER) return 0;
    for (npy_intp k = 0; k < count; k += 3)
        if (q[k] < NEAR_STRAIGHT) return 1;
    return 0;
}

enum { GENERALIZED_FORCES, INVERSE_DYNAMICS, FORWARD_DYNAMICS, MASS_MATRIX };

typedef struct {
    PyObject_HEAD
    int n_segments;
    PyArrayObject *p;   /* owned reference; float64, C-contiguous, ccdyn_param_size doubles */
    /* the actuation map, by rows, its nonzero entries only (n_inputs 0: none): row i of
       tau_arc is the sum over k in [start[i], start[i + 1]) of weight[k] tau[column[k]] */
    int n_inputs, tensions;
    int *start, *column;   /* PyMem; start has 3 n_segments + 1 entries */
    double *weight;
} Kernels;

#define STACK_ACTUATION 1024

/* tau_arc (n_batch x n) of tau (n_batch x n_inputs) through the map; 0 when an input is not
   finite, or below 0 with tensions (the caller's full path then explains it) */
static int map_actuation(const Kernels *self, npy_intp n_batch, const double *tau,
                         double *tau_arc)
{
    const int m = self->n_inputs, n = 3 * self->n_segments;
    for (npy_intp k = 0; k < n_batch * m; ++k)
        if (!isfinite(tau[k]) || (self->tensions && !(tau[k] >= 0.0))) return 0;
    for (npy_intp b = 0; b < n_batch; ++b) {
        const double *in = tau + b * m;
        double *out = tau_arc + b * n;
        for (int i = 0; i < n; ++i) {
            double sum = 0.0;
            int k = self->start[i];
            if (k < self->start[i + 1]) {   /* from the first term (keeps a -0 of 1 x -0) */
                sum = self->weight[k] * in[self->column[k]];
                for (++k; k < self->start[i + 1]; ++k) sum += self->weight[k] * in[self->column[k]];
            }
            out[i] = sum;
        }
    }
    return 1;
}

/* the actuation argument: (..., n_inputs) with q's batch shape, or NULL */
static PyArrayObject *take_actuation(const Kernels *self, PyObject *obj, PyArrayObject *q)
{
    PyArrayObject *a = take(obj);
    if (!a) return NULL;
    const int nd = PyArray_NDIM(a);
    if (nd < 1 || PyArray_DIMS(a)[nd - 1] != self->n_inputs) return NULL;
    if (q) {
        if (nd != PyArray_NDIM(q)) return NULL;
        for (int k = 0; k < nd - 1; ++k)
            if (PyArray_DIMS(a)[k] != PyArray_DIMS(q)[k]) return NULL;
    }
    return a;
}

/* the n_arrays state arrays of a call into a (each (..., n), one shape), the last one the
   robot's actuation (..., m) through the map instead where mapped; 0 when they cannot be
   taken as they are */
static int take_states(const Kernels *self, PyObject *const *args, int n_arrays, int mapped,
                       PyArrayObject **a)
{
    const npy_intp n = 3 * (npy_intp)self->n_segments;
    for (int k = 0; k < n_arrays - mapped; ++k) {
        a[k] = take(args[k]);
        if (!a[k] || PyArray_NDIM(a[k]) < 1 || PyArray_DIMS(a[k])[PyArray_NDIM(a[k]) - 1] != n
            || !same_shape(a[0], a[k]))
            return 0;
    }
    return !mapped || (a[n_arrays - 1] = take_actuation(self, args[n_arrays - 1], a[0]));
}

static int method_code(PyObject *method)
{
    if (!PyUnicode_Check(method)) return -1;
    if (PyUnicode_CompareWithASCIIString(method, "direct") == 0) return CCDYN_FD_DIRECT;
    if (PyUnicode_CompareWithASCIIString(method, "paper") == 0) return CCDYN_FD_PAPER;
    if (PyUnicode_CompareWithASCIIString(method, "aba") == 0) return CCDYN_FD_ABA;
    if (PyUnicode_CompareWithASCIIString(method, "cholesky") == 0) return CCDYN_FD_CHOLESKY;
    return -1;
}

/* args: the arrays [, method for forward dynamics] */
static PyObject *dispatch(Kernels *self, int which, PyObject *const *args, Py_ssize_t nargs)
{
    const int n_arrays = which == MASS_MATRIX ? 1 : 3;
    if (nargs != n_arrays + (which == FORWARD_DYNAMICS)) Py_RETURN_NONE;
    int method = 0;
    if (which == FORWARD_DYNAMICS && (method = method_code(args[3])) < 0) Py_RETURN_NONE;
    const npy_intp n = 3 * (npy_intp)self->n_segments;
    /* with an actuation map, forward dynamics' tau is the robot's actuation (..., m) */
    const int mapped = which == FORWARD_DYNAMICS && self->n_inputs > 0;
    PyArrayObject *a[3] = {NULL, NULL, NULL};
    if (!take_states(self, args, n_arrays, mapped, a)) Py_RETURN_NONE;
    const npy_intp count = PyArray_SIZE(a[0]), n_batch = count / n;
    const int nd = PyArray_NDIM(a[0]);
    if (n_batch > 2147483647 || nd > NPY_MAXDIMS - 1) Py_RETURN_NONE;
    npy_intp dims[NPY_MAXDIMS];
    for (int k = 0; k < nd; ++k) dims[k] = PyArray_DIMS(a[0])[k];
    dims[nd] = n;
    PyObject *out = PyArray_SimpleNew(nd + (which == MASS_MATRIX), dims, NPY_DOUBLE);
    if (!out) return NULL;
    const double *pp = PyArray_DATA(self->p), *q = PyArray_DATA(a[0]);
    const double *x1 = a[1] ? PyArray_DATA(a[1]) : NULL, *x2 = a[2] ? PyArray_DATA(a[2]) : NULL;
    double *dst = PyArray_DATA((PyArrayObject *)out);
    const int N = self->n_segments, B = (int)n_batch;
    int status, size = ccdyn_work_size(N);
    double stack[STACK_WORK], *work = size <= STACK_WORK ? stack : malloc(sizeof(double) * size);
    double tau_stack[STACK_ACTUATION], *tau_arc = NULL;
    if (work && mapped)
        tau_arc = count <= STACK_ACTUATION ? tau_stack : malloc(sizeof(double) * count);
    if (!work || (mapped && !tau_arc)) {
        if (work != stack) free(work);
        Py_DECREF(out);
        return PyErr_NoMemory();
    }
    if (mapped) {
        if (!map_actuation(self, n_batch, x2, tau_arc)) {
            if (work != stack) free(work);
            if (tau_arc != tau_stack) free(tau_arc);
            Py_DECREF(out);
            Py_RETURN_NONE;
        }
        x2 = tau_arc;
    }
    /* the GIL is released only when the call is long enough for another thread to use it
       (releasing and taking it back costs about as much as one state's dynamics) */
    PyThreadState *released = (npy_intp)N * B >= RELEASE_GIL_SEGMENTS ? PyEval_SaveThread() : NULL;
    switch (which) {
    case GENERALIZED_FORCES: status = ccdyn_generalized_forces(N, B, q, x1, x2, pp, work, dst); break;
    case INVERSE_DYNAMICS: status = ccdyn_inverse_dynamics(N, B, q, x1, x2, pp, work, dst); break;
    case FORWARD_DYNAMICS:
        status = ccdyn_forward_dynamics(N, B, method, q, x1, x2, pp, work, dst);
        break;
    default: status = ccdyn_mass_matrix(N, B, q, pp, work, dst); break;
    }
    if (released) PyEval_RestoreThread(released);
    if (work != stack) free(work);
    if (tau_arc && tau_arc != tau_stack) free(tau_arc);
    if (status != CCDYN_OK
        || ((which == INVERSE_DYNAMICS || which == FORWARD_DYNAMICS) && near_straight(pp, q, count))) {
        Py_DECREF(out);
        Py_RETURN_NONE;
    }
    return out;
}

static PyObject *generalized_forces(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    return dispatch((Kernels *)self, GENERALIZED_FORCES, args, nargs);
}

static PyObject *inverse_dynamics(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    return dispatch((Kernels *)self, INVERSE_DYNAMICS, args, nargs);
}

static PyObject *forward_dynamics(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    return dispatch((Kernels *)self, FORWARD_DYNAMICS, args, nargs);
}

static PyObject *mass_matrix(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    return dispatch((Kernels *)self, MASS_MATRIX, args, nargs);
}

static PyObject *actuation(PyObject *obj, PyObject *const *args, Py_ssize_t nargs)
{
    Kernels *self = (Kernels *)obj;
    PyArrayObject *a;
    if (nargs != 1 || self->n_inputs == 0 || !(a = take_actuation(self, args[0], NULL)))
        Py_RETURN_NONE;
    const int nd = PyArray_NDIM(a);
    npy_intp dims[NPY_MAXDIMS];
    for (int k = 0; k < nd - 1; ++k) dims[k] = PyArray_DIMS(a)[k];
    dims[nd - 1] = 3 * (npy_intp)self->n_segments;
    PyObject *out = PyArray_SimpleNew(nd, dims, NPY_DOUBLE);
    if (!out) return NULL;
    if (!map_actuation(self, PyArray_SIZE(a) / self->n_inputs, PyArray_DATA(a),
                       PyArray_DATA((PyArrayObject *)out))) {
        Py_DECREF(out);
        Py_RETURN_NONE;
    }
    return out;
}

/* ---- the analytic derivatives (ccdyn_derivatives.h) ------------------------------------ */

/* (..., 3, n, n) of inverse (forward = 0: d tau_load / d(q, qd, qdd) at (q, qd, qdd)) or
   forward dynamics derivatives (forward = 1: d qdd / d(q, qd, tau_arc) at (q, qd, tau), tau
   the robot's actuation through the map where there is one; the last block is then by the
   arcs' forces, which the caller maps back), or None as dispatch declines (and for the
   forward ones near straight in the paper chart, where the caller checks H's conditioning).
   Two more arguments, ext and want_wrench: ext None or the loads (..., 15) of ccdyn.h (the
   base motion, the tip wrench) with q's batch shape; want_wrench true: the result is
   ((..., 3, n, n), (..., n, 6)), the second the derivatives by the tip wrench. The GIL is
   held: the work buffer is this call's own. */
static PyObject *derivatives(Kernels *self, int forward, PyObject *const *args,
                             Py_ssize_t nargs)
{
    if (nargs != 3 && nargs != 5) Py_RETURN_NONE;
    const npy_intp n = 3 * (npy_intp)self->n_segments;
    const int mapped = forward && self->n_inputs > 0;
    PyArrayObject *a[3] = {NULL, NULL, NULL}, *ext = NULL;
    if (!take_states(self, args, 3, mapped, a)) Py_RETURN_NONE;
    const npy_intp count = PyArray_SIZE(a[0]), n_batch = count / n;
    const int nd = PyArray_NDIM(a[0]);
    if (n_batch > 2147483647 || nd > NPY_MAXDIMS - 2) Py_RETURN_NONE;
    int want_wrench = 0;
    if (nargs == 5) {
        if (args[3] != Py_None) {   /* (..., 15) with q's batch shape */
            ext = take(args[3]);
            if (!ext || PyArray_NDIM(ext) != nd || PyArray_DIMS(ext)[nd - 1] != CCDYN_EXT_SIZE)
                Py_RETURN_NONE;
            for (int k = 0; k < nd - 1; ++k)
                if (PyArray_DIMS(ext)[k] != PyArray_DIMS(a[0])[k]) Py_RETURN_NONE;
        }
        if ((want_wrench = PyObject_IsTrue(args[4])) < 0) return NULL;
    }
    const double *pp = PyArray_DATA(self->p), *q = PyArray_DATA(a[0]);
    if (forward && near_straight(pp, q, count)) Py_RETURN_NONE;
    npy_intp dims[NPY_MAXDIMS];
    for (int k = 0; k < nd - 1; ++k) dims[k] = PyArray_DIMS(a[0])[k];
    dims[nd - 1] = 3;
    dims[nd] = dims[nd + 1] = n;
    PyObject *out = PyArray_SimpleNew(nd + 2, dims, NPY_DOUBLE), *dw = NULL;
    if (!out) return NULL;
    if (want_wrench) {
        dims[nd - 1] = n;
        dims[nd] = 6;
        if (!(dw = PyArray_SimpleNew(nd + 1, dims, NPY_DOUBLE))) {
            Py_DECREF(out);
            return NULL;
        }
    }
    const int N = self->n_segments, B = (int)n_batch;
    const int size = ccdyn_derivatives_work_size(N);
    double *work = malloc(sizeof(double) * (size + (mapped ? count : 0)));
    if (!work) {
        Py_DECREF(out);
        Py_XDECREF(dw);
        return PyErr_NoMemory();
    }
    const double *x1 = PyArray_DATA(a[1]), *x2 = PyArray_DATA(a[2]);
    if (mapped) {
        double *tau_arc = work + size;
        if (!map_actuation(self, n_batch, x2, tau_arc)) {
            free(work);
            Py_DECREF(out);
            Py_XDECREF(dw);
            Py_RETURN_NONE;
        }
        x2 = tau_arc;
    }
    double *dst = PyArray_DATA((PyArrayObject *)out);
    const double *e = ext ? PyArray_DATA(ext) : NULL;
    double *dwp = dw ? PyArray_DATA((PyArrayObject *)dw) : NULL;
    const int status = forward
        ? ccdyn_forward_dynamics_derivatives_ext(N, B, q, x1, x2, e, pp, work, dst, NULL, dwp)
        : ccdyn_inverse_dynamics_derivatives_ext(N, B, q, x1, x2, e, pp, work, dst, dwp);
    free(work);
    if (status != CCDYN_OK) {
        Py_DECREF(out);
        Py_XDECREF(dw);
        Py_RETURN_NONE;
    }
    if (!dw) return out;
    PyObject *both = PyTuple_Pack(2, out, dw);
    Py_DECREF(out);
    Py_DECREF(dw);
    return both;
}

static PyObject *inverse_dynamics_derivatives(PyObject *self, PyObject *const *args,
                                              Py_ssize_t nargs)
{
    return derivatives((Kernels *)self, 0, args, nargs);
}

static PyObject *forward_dynamics_derivatives(PyObject *self, PyObject *const *args,
                                              Py_ssize_t nargs)
{
    return derivatives((Kernels *)self, 1, args, nargs);
}

/* ---- stations (ccdyn_kinematics.c) for one rest arc length s ---------------------------- */

/* segment index and slice x of the station s, exactly as core/stations.py's locate (ends by a
   running sum, the first end >= s, x = (s - start) / L0 clipped to [0, 1]); 0 when s is not
   a number in [0, total] (the caller's full path then decides) */
static int locate(int N, const double *p, PyObject *obj, int *index, double *x)
{
    double s;
    if (PyFloat_Check(obj)) s = PyFloat_AS_DOUBLE(obj);   /* numpy.float64 too */
    else if (PyLong_CheckExact(obj)) {
        s = PyLong_AsDouble(obj);
        if (s == -1.0 && PyErr_Occurred()) {
            PyErr_Clear();
            return 0;
        }
    } else return 0;
    if (!(s >= 0.0)) return 0;
    double end = 0.0;
    for (int i = 0; i < N; ++i) {
        const double length = p[CCDYN_GLOBAL_PARAMS + CCDYN_SEGMENT_PARAMS * i + 1];
        end += length;
        if (end >= s || i == N - 1) {
            if (s > end) return 0;   /* beyond the tip */
            double xi = (s - (end - length)) / length;
            *index = i;
            *x = xi < 0.0 ? 0.0 : (xi > 1.0 ? 1.0 : xi);
            return 1;
        }
    }
    return 0;
}

static PyObject *station(Kernels *self, int with_jacobian, PyObject *const *args,
                         Py_ssize_t nargs)
{
    if (nargs != 2) Py_RETURN_NONE;
    const int N = self->n_segments;
    const npy_intp n = 3 * (npy_intp)N;
    const double *pp = PyArray_DATA(self->p);
    PyArrayObject *a = take(args[0]);
    int index;
    double x;
    if (!a || PyArray_NDIM(a) < 1 || PyArray_DIMS(a)[PyArray_NDIM(a) - 1] != n
        || !locate(N, pp, args[1], &index, &x))
        Py_RETURN_NONE;
    const npy_intp count = PyArray_SIZE(a), n_batch = count / n;
    const int nd = PyArray_NDIM(a);
    if (n_batch > 2147483647 || nd > NPY_MAXDIMS - 1) Py_RETURN_NONE;
    npy_intp dims[NPY_MAXDIMS];
    for (int k = 0; k < nd - 1; ++k) dims[k] = PyArray_DIMS(a)[k];
    PyObject *first = NULL, *second = NULL;
    if (with_jacobian) {
        dims[nd - 1] = 6;
        dims[nd] = n;
        first = PyArray_SimpleNew(nd + 1, dims, NPY_DOUBLE);
    } else {
        dims[nd - 1] = 3;
        first = PyArray_SimpleNew(nd, dims, NPY_DOUBLE);
        dims[nd] = 3;
        second = first ? PyArray_SimpleNew(nd + 1, dims, NPY_DOUBLE) : NULL;
    }
    if (!first || (!with_jacobian && !second)) {
        Py_XDECREF(first);
        return NULL;
    }
    const int size = ccdyn_stations_work_size(N), B = (int)n_batch;
    /* the Jacobian's call needs position and rotation outputs too: scratch after the work */
    const int extra = with_jacobian ? 12 * B : 0;
    double stack[STACK_WORK], *work = size + extra <= STACK_WORK
                                          ? stack : malloc(sizeof(double) * (size + extra));
    if (!work) {
        Py_DECREF(first);
        Py_XDECREF(second);
        return PyErr_NoMemory();
    }
    double *out1 = PyArray_DATA((PyArrayObject *)first);
    PyThreadState *released = (npy_intp)N * B >= RELEASE_GIL_SEGMENTS ? PyEval_SaveThread() : NULL;
    const int status = with_jacobian
        ? ccdyn_stations(N, B, 1, PyArray_DATA(a), &index, &x, pp, work + size,
                         work + size + 3 * B, out1, work)
        : ccdyn_stations(N, B, 1, PyArray_DATA(a), &index, &x, pp, out1,
                         PyArray_DATA((PyArrayObject *)second), NULL, work);
    if (released) PyEval_RestoreThread(released);
    if (work != stack) free(work);
    if (status != CCDYN_OK) {
        Py_DECREF(first);
        Py_XDECREF(second);
        Py_RETURN_NONE;
    }
    if (with_jacobian) return first;
    PyObject *pair = PyTuple_Pack(2, first, second);
    Py_DECREF(first);
    Py_DECREF(second);
    return pair;
}

static PyObject *pose(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    return station((Kernels *)self, 0, args, nargs);
}

static PyObject *jacobian(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    return station((Kernels *)self, 1, args, nargs);
}

static PyMethodDef kernels_methods[] = {
    {"generalized_forces", (PyCFunction)(void (*)(void))generalized_forces, METH_FASTCALL,
     "generalized_forces(q, qd, qdd) -> ndarray or None"},
    {"inverse_dynamics", (PyCFunction)(void (*)(void))inverse_dynamics, METH_FASTCALL,
     "inverse_dynamics(q, qd, qdd) -> ndarray or None"},
    {"forward_dynamics", (PyCFunction)(void (*)(void))forward_dynamics, METH_FASTCALL,
     "forward_dynamics(q, qd, tau, method) -> ndarray or None"},
    {"mass_matrix", (PyCFunction)(void (*)(void))mass_matrix, METH_FASTCALL,
     "mass_matrix(q) -> ndarray or None"},
    {"actuation", (PyCFunction)(void (*)(void))actuation, METH_FASTCALL,
     "actuation(tau) -> the arcs' actuator forces or None"},
    {"inverse_dynamics_derivatives", (PyCFunction)(void (*)(void))inverse_dynamics_derivatives,
     METH_FASTCALL, "inverse_dynamics_derivatives(q, qd, qdd[, ext, want_wrench]) -> (..., 3, n, n) or None"},
    {"forward_dynamics_derivatives", (PyCFunction)(void (*)(void))forward_dynamics_derivatives,
     METH_FASTCALL, "forward_dynamics_derivatives(q, qd, tau[, ext, want_wrench]) -> (..., 3, n, n) or None"},
    {"pose", (PyCFunction)(void (*)(void))pose, METH_FASTCALL,
     "pose(q, s) -> (position, rotation) or None"},
    {"jacobian", (PyCFunction)(void (*)(void))jacobian, METH_FASTCALL,
     "jacobian(q, s) -> ndarray or None"},
    {NULL, NULL, 0, NULL},
};

/* the actuation map's nonzero entries by rows into self (n_inputs > 0), or -1 with an
   exception (a matrix of the wrong type or shape, entries not finite, out of memory) */
static int set_actuation_map(Kernels *self, PyObject *map_obj, int tensions)
{
    PyArrayObject *map = take(map_obj);
    const npy_intp n = 3 * (npy_intp)self->n_segments;
    if (!map || PyArray_NDIM(map) != 2 || PyArray_DIMS(map)[0] != n
        || PyArray_DIMS(map)[1] < 1 || PyArray_DIMS(map)[1] > 100000) {
        PyErr_SetString(PyExc_ValueError, "Kernels: actuation_map must be a float64 "
                        "C-contiguous matrix of 3 n_segments rows and 1 to 100000 columns");
        return -1;
    }
    const int m = (int)PyArray_DIMS(map)[1];
    const double *M = PyArray_DATA(map);
    npy_intp nonzero = 0;
    for (npy_intp k = 0; k < n * m; ++k) {
        if (!isfinite(M[k])) {
            PyErr_SetString(PyExc_ValueError, "Kernels: actuation_map must be finite");
            return -1;
        }
        nonzero += M[k] != 0.0;
    }
    self->start = PyMem_Malloc(sizeof(int) * (n + 1));
    self->column = PyMem_Malloc(sizeof(int) * (nonzero ? nonzero : 1));
    self->weight = PyMem_Malloc(sizeof(double) * (nonzero ? nonzero : 1));
    if (!self->start || !self->column || !self->weight) {
        PyErr_NoMemory();
        return -1;
    }
    int k = 0;
    for (npy_intp i = 0; i < n; ++i) {
        self->start[i] = k;
        for (int j = 0; j < m; ++j)
            if (M[i * m + j] != 0.0) {
                self->column[k] = j;
                self->weight[k++] = M[i * m + j];
            }
    }
    self->start[n] = k;
    self->n_inputs = m;
    self->tensions = tensions != 0;
    return 0;
}

static void kernels_dealloc(PyObject *obj);

/* Kernels(n_segments, p[, actuation_map[, tensions]]): raises (TypeError/ValueError) only
   here, at construction */
static PyObject *kernels_new(PyTypeObject *type, PyObject *args, PyObject *kwargs)
{
    int n_segments, tensions = 0;
    PyObject *p_obj, *map_obj = Py_None;
    if (kwargs && PyDict_Size(kwargs) != 0) {
        PyErr_SetString(PyExc_TypeError, "Kernels(n_segments, p[, actuation_map[, tensions]]) "
                        "takes no keyword arguments");
        return NULL;
    }
    if (!PyArg_ParseTuple(args, "iO|Op:Kernels", &n_segments, &p_obj, &map_obj, &tensions))
        return NULL;
    PyArrayObject *p = take(p_obj);
    if (n_segments < 1 || n_segments > 100000 || !p || PyArray_NDIM(p) != 1
        || PyArray_SIZE(p) != ccdyn_param_size(n_segments)) {
        PyErr_SetString(PyExc_ValueError, "Kernels: n_segments must be >= 1 and p a float64 "
                        "C-contiguous vector of ccdyn_param_size(n_segments) doubles");
        return NULL;
    }
    Kernels *self = (Kernels *)type->tp_alloc(type, 0);   /* zeroed: no map */
    if (!self) return NULL;
    self->n_segments = n_segments;
    Py_INCREF(p);
    self->p = p;
    if (map_obj != Py_None && set_actuation_map(self, map_obj, tensions) < 0) {
        kernels_dealloc((PyObject *)self);
        return NULL;
    }
    return (PyObject *)self;
}

static void kernels_dealloc(PyObject *obj)
{
    Kernels *self = (Kernels *)obj;
    Py_XDECREF(self->p);
    PyMem_Free(self->start);
    PyMem_Free(self->column);
    PyMem_Free(self->weight);
    Py_TYPE(obj)->tp_free(obj);
}

static PyTypeObject KernelsType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "_ccdyn_fast.Kernels",
    .tp_basicsize = sizeof(Kernels),
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Kernels(n_segments, p[, actuation_map[, tensions]]): the thin C calls "
              "of one robot",
    .tp_methods = kernels_methods,
    .tp_new = kernels_new,
    .tp_dealloc = kernels_dealloc,
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_ccdyn_fast", NULL, -1, NULL,
                                    NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__ccdyn_fast(void)
{
    import_array();
    if (PyType_Ready(&KernelsType) < 0) return NULL;
    PyObject *m = PyModule_Create(&module);
    if (!m) return NULL;
    Py_INCREF(&KernelsType);
    if (PyModule_AddObject(m, "Kernels", (PyObject *)&KernelsType) < 0) {
        Py_DECREF(&KernelsType);
        Py_DECREF(m);
        return NULL;
    }
    return m;
}

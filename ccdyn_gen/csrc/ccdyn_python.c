/*
 * _ccdyn_fast: the thin Python entry to the C library for the hot calls.
 *
 * A CPython extension (vectorcall, buffer protocol, GIL released around the C call) that
 * takes float64 C-contiguous arrays that already have the robot's shape and calls ccdyn.h.
 * It never raises for bad input: it returns None when it cannot take the arguments as they
 * are (lists, other dtypes, broadcasting shapes, ...), a negative ccdyn status when the C
 * code rejects the state, or +1 when the result needs a conditioning check (paper chart,
 * theta < 1e-3); the Python caller then takes its full path, which validates, explains and
 * warns. On the good path the call costs a few hundred nanoseconds on top of the C time.
 *
 *   generalized_forces(n_segments, p, q, qd, qdd)       -> ndarray (shape of q)
 *   inverse_dynamics(n_segments, p, q, qd, qdd)         -> ndarray (shape of q)
 *   forward_dynamics(n_segments, p, method, q, qd, tau) -> ndarray (shape of q)
 *   mass_matrix(n_segments, p, q)                       -> ndarray (shape of q + (n,))
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdlib.h>
#include "ccdyn.h"

#define STACK_WORK 4096
#define NEAR_STRAIGHT 1e-3

static PyObject *numpy_empty;   /* numpy.empty, set by bind() */

typedef struct {
    Py_buffer view;
    int held;
} buffer_t;

static void release(buffer_t *b, int count)
{
    for (int k = 0; k < count; ++k)
        if (b[k].held) PyBuffer_Release(&b[k].view);
}

/* a read-only (or writable) float64 C-contiguous buffer, or 0 (no exception left set) */
static int take(PyObject *obj, buffer_t *b, int writable)
{
    b->held = 0;
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, &b->view, flags) != 0) {
        PyErr_Clear();
        return 0;
    }
    b->held = 1;
    const char *f = b->view.format;
    if (b->view.itemsize != 8 || !f || !((f[0] == 'd' && f[1] == 0)
                                         || ((f[0] == '<' || f[0] == '=' || f[0] == '@')
                                             && f[1] == 'd' && f[2] == 0)))
        return 0;
    return 1;
}

static int same_shape(const Py_buffer *a, const Py_buffer *b)
{
    if (a->ndim != b->ndim) return 0;
    for (int k = 0; k < a->ndim; ++k)
        if (a->shape[k] != b->shape[k]) return 0;
    return 1;
}

/* new array of q's shape, plus `extra` trailing axis if extra > 0 */
static PyObject *empty_like(const Py_buffer *q, Py_ssize_t extra)
{
    PyObject *shape = PyTuple_New(q->ndim + (extra > 0));
    if (!shape) return NULL;
    for (int k = 0; k < q->ndim; ++k) PyTuple_SET_ITEM(shape, k, PyLong_FromSsize_t(q->shape[k]));
    if (extra > 0) PyTuple_SET_ITEM(shape, q->ndim, PyLong_FromSsize_t(extra));
    PyObject *out = PyObject_CallOneArg(numpy_empty, shape);
    Py_DECREF(shape);
    return out;
}

static int near_straight(int n_segments, const double *p, const double *q, Py_ssize_t count)
{
    if (p[CCDYN_P_CHART] != CCDYN_CHART_PAPER) return 0;
    for (Py_ssize_t k = 0; k < count; k += 3)
        if (q[k] < NEAR_STRAIGHT) return 1;
    (void)n_segments;
    return 0;
}

enum { GENERALIZED_FORCES, INVERSE_DYNAMICS, FORWARD_DYNAMICS, MASS_MATRIX };

/* args: n_segments, p, [method,] arrays... */
static PyObject *dispatch(int which, PyObject *const *args, Py_ssize_t nargs)
{
    const int n_arrays = which == MASS_MATRIX ? 1 : 3;
    const int head = which == FORWARD_DYNAMICS ? 3 : 2;
    if (nargs != head + n_arrays || !numpy_empty) Py_RETURN_NONE;
    long n_segments = PyLong_AsLong(args[0]);
    long method = which == FORWARD_DYNAMICS ? PyLong_AsLong(args[2]) : 0;
    if (PyErr_Occurred() || n_segments < 1 || n_segments > 100000) {
        PyErr_Clear();
        Py_RETURN_NONE;
    }
    const Py_ssize_t n = 3 * n_segments;
    buffer_t b[4];
    int held = 0, ok = take(args[1], &b[held++], 0);
    ok = ok && b[0].view.len == (Py_ssize_t)sizeof(double) * ccdyn_param_size((int)n_segments);
    for (int k = 0; ok && k < n_arrays; ++k) {
        ok = take(args[head + k], &b[held++], 0);
        ok = ok && b[held - 1].view.ndim >= 1 && b[held - 1].view.shape[b[held - 1].view.ndim - 1] == n
             && same_shape(&b[1].view, &b[held - 1].view);
    }
    if (!ok) {
        release(b, held);
        Py_RETURN_NONE;
    }
    const Py_ssize_t count = b[1].view.len / (Py_ssize_t)sizeof(double);
    const Py_ssize_t n_batch = count / n;
    if (n_batch > 2147483647) {
        release(b, held);
        Py_RETURN_NONE;
    }
    PyObject *out = empty_like(&b[1].view, which == MASS_MATRIX ? n : 0);
    buffer_t o = {.held = 0};
    if (!out || !take(out, &o, 1)) {
        Py_XDECREF(out);
        release(b, held);
        if (o.held) PyBuffer_Release(&o.view);
        return NULL;
    }
    const double *p = b[0].view.buf, *q = b[1].view.buf;
    const double *x1 = n_arrays > 1 ? b[2].view.buf : NULL, *x2 = n_arrays > 1 ? b[3].view.buf : NULL;
    double *dst = o.view.buf;
    const int N = (int)n_segments, B = (int)n_batch;
    int status, size = ccdyn_work_size(N);
    double stack[STACK_WORK], *work = size <= STACK_WORK ? stack : malloc(sizeof(double) * size);
    if (!work) {
        PyBuffer_Release(&o.view);
        Py_DECREF(out);
        release(b, held);
        return PyErr_NoMemory();
    }
    Py_BEGIN_ALLOW_THREADS
    switch (which) {
    case GENERALIZED_FORCES: status = ccdyn_generalized_forces(N, B, q, x1, x2, p, work, dst); break;
    case INVERSE_DYNAMICS: status = ccdyn_inverse_dynamics(N, B, q, x1, x2, p, work, dst); break;
    case FORWARD_DYNAMICS:
        status = ccdyn_forward_dynamics(N, B, (int)method, q, x1, x2, p, work, dst);
        break;
    default: status = ccdyn_mass_matrix(N, B, q, p, work, dst); break;
    }
    Py_END_ALLOW_THREADS
    if (work != stack) free(work);
    if (status == CCDYN_OK && (which == INVERSE_DYNAMICS || which == FORWARD_DYNAMICS)
        && near_straight(N, p, q, count))
        status = 1;
    PyBuffer_Release(&o.view);
    release(b, held);
    if (status != CCDYN_OK) {
        Py_DECREF(out);
        return PyLong_FromLong(status);
    }
    return out;
}

static PyObject *generalized_forces(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    return dispatch(GENERALIZED_FORCES, args, nargs);
}

static PyObject *inverse_dynamics(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    return dispatch(INVERSE_DYNAMICS, args, nargs);
}

static PyObject *forward_dynamics(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    return dispatch(FORWARD_DYNAMICS, args, nargs);
}

static PyObject *mass_matrix(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    (void)self;
    return dispatch(MASS_MATRIX, args, nargs);
}

static PyObject *bind(PyObject *self, PyObject *empty)
{
    (void)self;
    Py_XDECREF(numpy_empty);
    Py_INCREF(empty);
    numpy_empty = empty;
    Py_RETURN_NONE;
}

static PyMethodDef methods[] = {
    {"generalized_forces", (PyCFunction)(void (*)(void))generalized_forces, METH_FASTCALL,
     "generalized_forces(n_segments, p, q, qd, qdd)"},
    {"inverse_dynamics", (PyCFunction)(void (*)(void))inverse_dynamics, METH_FASTCALL,
     "inverse_dynamics(n_segments, p, q, qd, qdd)"},
    {"forward_dynamics", (PyCFunction)(void (*)(void))forward_dynamics, METH_FASTCALL,
     "forward_dynamics(n_segments, p, method, q, qd, tau)"},
    {"mass_matrix", (PyCFunction)(void (*)(void))mass_matrix, METH_FASTCALL,
     "mass_matrix(n_segments, p, q)"},
    {"bind", bind, METH_O, "bind(numpy.empty): the allocator of the results"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_ccdyn_fast", NULL, -1, methods,
                                    NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__ccdyn_fast(void) { return PyModule_Create(&module); }

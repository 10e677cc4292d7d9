/*
 * _ccdyn_fast: the thin Python entry to the C library for the hot calls.
 *
 * A CPython extension (vectorcall, the NumPy C API, GIL released around the C call) that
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
#define NPY_NO_DEPRECATED_API NPY_1_7_API_VERSION
#include <Python.h>
#include <numpy/arrayobject.h>
#include <stdlib.h>
#include "ccdyn.h"

#define STACK_WORK 4096
#define NEAR_STRAIGHT 1e-3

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

/* args: n_segments, p, [method,] arrays... */
static PyObject *dispatch(int which, PyObject *const *args, Py_ssize_t nargs)
{
    const int n_arrays = which == MASS_MATRIX ? 1 : 3;
    const int head = which == FORWARD_DYNAMICS ? 3 : 2;
    if (nargs != head + n_arrays) Py_RETURN_NONE;
    long n_segments = PyLong_AsLong(args[0]);
    long method = which == FORWARD_DYNAMICS ? PyLong_AsLong(args[2]) : 0;
    if (PyErr_Occurred() || n_segments < 1 || n_segments > 100000) {
        PyErr_Clear();
        Py_RETURN_NONE;
    }
    const npy_intp n = 3 * n_segments;
    PyArrayObject *p = take(args[1]), *a[3] = {NULL, NULL, NULL};
    if (!p || PyArray_SIZE(p) != ccdyn_param_size((int)n_segments)) Py_RETURN_NONE;
    for (int k = 0; k < n_arrays; ++k) {
        a[k] = take(args[head + k]);
        if (!a[k] || PyArray_NDIM(a[k]) < 1 || PyArray_DIMS(a[k])[PyArray_NDIM(a[k]) - 1] != n
            || !same_shape(a[0], a[k]))
            Py_RETURN_NONE;
    }
    const npy_intp count = PyArray_SIZE(a[0]), n_batch = count / n;
    const int nd = PyArray_NDIM(a[0]);
    if (n_batch > 2147483647 || nd > NPY_MAXDIMS - 1) Py_RETURN_NONE;
    npy_intp dims[NPY_MAXDIMS];
    for (int k = 0; k < nd; ++k) dims[k] = PyArray_DIMS(a[0])[k];
    dims[nd] = n;
    PyObject *out = PyArray_SimpleNew(nd + (which == MASS_MATRIX), dims, NPY_DOUBLE);
    if (!out) return NULL;
    const double *pp = PyArray_DATA(p), *q = PyArray_DATA(a[0]);
    const double *x1 = a[1] ? PyArray_DATA(a[1]) : NULL, *x2 = a[2] ? PyArray_DATA(a[2]) : NULL;
    double *dst = PyArray_DATA((PyArrayObject *)out);
    const int N = (int)n_segments, B = (int)n_batch;
    int status, size = ccdyn_work_size(N);
    double stack[STACK_WORK], *work = size <= STACK_WORK ? stack : malloc(sizeof(double) * size);
    if (!work) {
        Py_DECREF(out);
        return PyErr_NoMemory();
    }
    Py_BEGIN_ALLOW_THREADS
    switch (which) {
    case GENERALIZED_FORCES: status = ccdyn_generalized_forces(N, B, q, x1, x2, pp, work, dst); break;
    case INVERSE_DYNAMICS: status = ccdyn_inverse_dynamics(N, B, q, x1, x2, pp, work, dst); break;
    case FORWARD_DYNAMICS:
        status = ccdyn_forward_dynamics(N, B, (int)method, q, x1, x2, pp, work, dst);
        break;
    default: status = ccdyn_mass_matrix(N, B, q, pp, work, dst); break;
    }
    Py_END_ALLOW_THREADS
    if (work != stack) free(work);
    if (status == CCDYN_OK && (which == INVERSE_DYNAMICS || which == FORWARD_DYNAMICS)
        && near_straight(pp, q, count))
        status = 1;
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

static PyMethodDef methods[] = {
    {"generalized_forces", (PyCFunction)(void (*)(void))generalized_forces, METH_FASTCALL,
     "generalized_forces(n_segments, p, q, qd, qdd)"},
    {"inverse_dynamics", (PyCFunction)(void (*)(void))inverse_dynamics, METH_FASTCALL,
     "inverse_dynamics(n_segments, p, q, qd, qdd)"},
    {"forward_dynamics", (PyCFunction)(void (*)(void))forward_dynamics, METH_FASTCALL,
     "forward_dynamics(n_segments, p, method, q, qd, tau)"},
    {"mass_matrix", (PyCFunction)(void (*)(void))mass_matrix, METH_FASTCALL,
     "mass_matrix(n_segments, p, q)"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {PyModuleDef_HEAD_INIT, "_ccdyn_fast", NULL, -1, methods,
                                    NULL, NULL, NULL, NULL};

PyMODINIT_FUNC PyInit__ccdyn_fast(void)
{
    import_array();
    return PyModule_Create(&module);
}

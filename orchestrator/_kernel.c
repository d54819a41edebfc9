/* quadfdi.orchestrator._kernel: one Jacobi communication step of FMU slaves, in C.
 *
 * The master's Jacobi step over FMU slaves is a fixed sequence of FMI calls: fmi2DoStep of every
 * slave, fmi2GetReal / fmi2GetInteger of every slave's outputs, fmi2SetReal / fmi2SetInteger of
 * every destination's connected inputs (orchestrator/master.py, orchestrator/slaves/fmu.py). In
 * Python each call goes through ctypes and each value through a Python list; here the same
 * calls, in the same order, with the same value references and values, are made directly
 * through the FMUs' function pointers, and the values move between C arrays. Only the outputs'
 * lists the observers read are built as Python objects. The FMUs cannot tell the two apart, so
 * the results are the same (tests/test_kernel.py compares whole runs).
 *
 * jacobi(slaves, transfers) -> capsule; slaves: per slave (component, fmi2DoStep, fmi2GetReal,
 * fmi2GetInteger, fmi2SetReal, fmi2SetInteger, error-count address (addresses as ints),
 * real output vrs, integer output vrs, where), "where" giving for each output in output order
 * its position among the real outputs (k) or the integer ones (n_real + k); transfers: per
 * destination (slave index, real input vrs, real sources, integer input vrs, integer sources),
 * a source being (source slave, position among its real or integer outputs), flattened.
 *
 * step(kernel, t, h, outs) -> None, or where it stopped: (0, slave, status, errors before) for
 * an fmi2DoStep that returned more than fmi2Warning (the slaves before it have stepped, nothing
 * after it was called), (1, slave, family, status) for a get, (2, slave, family, status) for a
 * set (family 0 Real, 1 Integer). On success outs[i] is a new list of slave i's outputs.
 *
 * Built by setuptools (pyproject.toml, ext-modules) against the limited API; optional: without
 * it the master makes the same calls through ctypes.
 */
#define Py_LIMITED_API 0x03080000
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <stdlib.h>

typedef void *fmi2Component;
typedef unsigned int fmi2VR;
typedef int (*do_step_f)(fmi2Component, double, double, int);
typedef int (*get_real_f)(fmi2Component, const fmi2VR *, size_t, double *);
typedef int (*get_int_f)(fmi2Component, const fmi2VR *, size_t, int *);
typedef int (*set_real_f)(fmi2Component, const fmi2VR *, size_t, const double *);
typedef int (*set_int_f)(fmi2Component, const fmi2VR *, size_t, const int *);

typedef struct {
    fmi2Component c;
    do_step_f do_step;
    get_real_f get_real;
    get_int_f get_int;
    set_real_f set_real;
    set_int_f set_int;
    const long *errors;  /* the slave's count of error and fatal messages (a ctypes c_long) */
    size_t n_real, n_int;
    fmi2VR *real_vr, *int_vr;
    double *real;
    int *integer;
    Py_ssize_t n_out;
    Py_ssize_t *where;
} Slave;

typedef struct {
    Py_ssize_t dst;
    size_t n_real, n_int;
    fmi2VR *real_vr, *int_vr;
    double *real;
    int *integer;
    Py_ssize_t *real_src, *int_src;  /* (slave, position) pairs */
} Transfer;

typedef struct {
    Py_ssize_t n_slaves, n_transfers;
    Slave *slaves;
    Transfer *transfers;
} Kernel;

static const char *CAPSULE = "quadfdi.orchestrator._kernel.Kernel";

static void *alloc(size_t n, size_t size)
{
    void *p = calloc(n ? n : 1, size);
    if (p == NULL) PyErr_NoMemory();
    return p;
}

static void free_kernel(Kernel *k)
{
    if (k == NULL) return;
    for (Py_ssize_t i = 0; i < k->n_slaves && k->slaves; i++) {
        Slave *s = &k->slaves[i];
        free(s->real_vr); free(s->int_vr); free(s->real); free(s->integer); free(s->where);
    }
    for (Py_ssize_t i = 0; i < k->n_transfers && k->transfers; i++) {
        Transfer *x = &k->transfers[i];
        free(x->real_vr); free(x->int_vr); free(x->real); free(x->integer);
        free(x->real_src); free(x->int_src);
    }
    free(k->slaves); free(k->transfers); free(k);
}

static void destroy(PyObject *capsule)
{
    free_kernel((Kernel *)PyCapsule_GetPointer(capsule, CAPSULE));
}

static void *address(PyObject *seq, Py_ssize_t i)
{
    PyObject *v = PySequence_GetItem(seq, i);
    if (v == NULL) return NULL;
    void *p = PyLong_AsVoidPtr(v);
    Py_DECREF(v);
    return p;
}

/* a sequence of ints as a new C array of n items (n set from its length) */
static int ints(PyObject *seq, Py_ssize_t i, size_t *n, fmi2VR **vr, Py_ssize_t **sz)
{
    PyObject *v = PySequence_GetItem(seq, i);
    if (v == NULL) return -1;
    Py_ssize_t m = PySequence_Size(v);
    if (m < 0) { Py_DECREF(v); return -1; }
    if (vr) *vr = alloc((size_t)m, sizeof(fmi2VR));
    if (sz) *sz = alloc((size_t)m, sizeof(Py_ssize_t));
    if ((vr && *vr == NULL) || (sz && *sz == NULL)) { Py_DECREF(v); return -1; }
    for (Py_ssize_t j = 0; j < m; j++) {
        PyObject *e = PySequence_GetItem(v, j);
        if (e == NULL) { Py_DECREF(v); return -1; }
        long x = PyLong_AsLong(e);
        Py_DECREF(e);
        if (x == -1 && PyErr_Occurred()) { Py_DECREF(v); return -1; }
        if (vr) (*vr)[j] = (fmi2VR)x;
        if (sz) (*sz)[j] = (Py_ssize_t)x;
    }
    Py_DECREF(v);
    *n = (size_t)m;
    return 0;
}

static int read_slave(PyObject *spec, Slave *s)
{
    s->c = address(spec, 0);
    s->do_step = (do_step_f)address(spec, 1);
    s->get_real = (get_real_f)address(spec, 2);
    s->get_int = (get_int_f)address(spec, 3);
    s->set_real = (set_real_f)address(spec, 4);
    s->set_int = (set_int_f)address(spec, 5);
    s->errors = (const long *)address(spec, 6);
    if (PyErr_Occurred()) return -1;
    size_t n_out;
    if (ints(spec, 7, &s->n_real, &s->real_vr, NULL) || ints(spec, 8, &s->n_int, &s->int_vr, NULL)
        || ints(spec, 9, &n_out, NULL, &s->where))
        return -1;
    s->n_out = (Py_ssize_t)n_out;
    s->real = alloc(s->n_real, sizeof(double));
    s->integer = alloc(s->n_int, sizeof(int));
    if (s->real == NULL || s->integer == NULL) return -1;
    for (Py_ssize_t j = 0; j < s->n_out; j++)
        if (s->where[j] < 0 || (size_t)s->where[j] >= s->n_real + s->n_int) {
            PyErr_SetString(PyExc_ValueError, "an output's position is out of range");
            return -1;
        }
    return 0;
}

static int check_sources(const Kernel *k, const Py_ssize_t *src, size_t n, int integer)
{
    for (size_t j = 0; j < n; j++) {
        Py_ssize_t s = src[2 * j], p = src[2 * j + 1];
        if (s < 0 || s >= k->n_slaves || p < 0
            || (size_t)p >= (integer ? k->slaves[s].n_int : k->slaves[s].n_real)) {
            PyErr_SetString(PyExc_ValueError, "a connection's source is out of range");
            return -1;
        }
    }
    return 0;
}

static int read_transfer(const Kernel *k, PyObject *spec, Transfer *x)
{
    PyObject *d = PySequence_GetItem(spec, 0);
    if (d == NULL) return -1;
    x->dst = PyLong_AsSsize_t(d);
    Py_DECREF(d);
    if (PyErr_Occurred()) return -1;
    if (x->dst < 0 || x->dst >= k->n_slaves) {
        PyErr_SetString(PyExc_ValueError, "a destination is out of range");
        return -1;
    }
    size_t n_rs, n_is;
    if (ints(spec, 1, &x->n_real, &x->real_vr, NULL) || ints(spec, 2, &n_rs, NULL, &x->real_src)
        || ints(spec, 3, &x->n_int, &x->int_vr, NULL) || ints(spec, 4, &n_is, NULL, &x->int_src))
        return -1;
    if (n_rs != 2 * x->n_real || n_is != 2 * x->n_int) {
        PyErr_SetString(PyExc_ValueError, "one source (slave, position) per input");
        return -1;
    }
    x->real = alloc(x->n_real, sizeof(double));
    x->integer = alloc(x->n_int, sizeof(int));
    if (x->real == NULL || x->integer == NULL) return -1;
    return check_sources(k, x->real_src, x->n_real, 0)
        || check_sources(k, x->int_src, x->n_int, 1);
}

static PyObject *jacobi(PyObject *self, PyObject *args)
{
    PyObject *slaves, *transfers;
    if (!PyArg_ParseTuple(args, "OO", &slaves, &transfers)) return NULL;
    Kernel *k = alloc(1, sizeof(Kernel));
    if (k == NULL) return NULL;
    k->n_slaves = PySequence_Size(slaves);
    k->n_transfers = PySequence_Size(transfers);
    if (k->n_slaves < 0 || k->n_transfers < 0) { free_kernel(k); return NULL; }
    k->slaves = alloc((size_t)k->n_slaves, sizeof(Slave));
    k->transfers = alloc((size_t)k->n_transfers, sizeof(Transfer));
    if (k->slaves == NULL || k->transfers == NULL) { free_kernel(k); return NULL; }
    for (Py_ssize_t i = 0; i < k->n_slaves; i++) {
        PyObject *spec = PySequence_GetItem(slaves, i);
        int bad = spec == NULL || read_slave(spec, &k->slaves[i]);
        Py_XDECREF(spec);
        if (bad) { free_kernel(k); return NULL; }
    }
    for (Py_ssize_t i = 0; i < k->n_transfers; i++) {
        PyObject *spec = PySequence_GetItem(transfers, i);
        int bad = spec == NULL || read_transfer(k, spec, &k->transfers[i]);
        Py_XDECREF(spec);
        if (bad) { free_kernel(k); return NULL; }
    }
    PyObject *capsule = PyCapsule_New(k, CAPSULE, destroy);
    if (capsule == NULL) free_kernel(k);
    return capsule;
}

static PyObject *outputs(const Slave *s)
{
    PyObject *list = PyList_New(s->n_out);
    if (list == NULL) return NULL;
    for (Py_ssize_t j = 0; j < s->n_out; j++) {
        size_t w = (size_t)s->where[j];
        PyObject *v = w < s->n_real ? PyFloat_FromDouble(s->real[w])
                                    : PyLong_FromLong(s->integer[w - s->n_real]);
        if (v == NULL) { Py_DECREF(list); return NULL; }
        PyList_SetItem(list, j, v);
    }
    return list;
}

static PyObject *step(PyObject *self, PyObject *args)
{
    PyObject *capsule, *outs;
    double t, h;
    if (!PyArg_ParseTuple(args, "OddO", &capsule, &t, &h, &outs)) return NULL;
    Kernel *k = PyCapsule_GetPointer(capsule, CAPSULE);
    if (k == NULL) return NULL;
    if (!PyList_Check(outs) || PyList_Size(outs) != k->n_slaves) {
        PyErr_SetString(PyExc_TypeError, "outs must be a list with one item per slave");
        return NULL;
    }
    for (Py_ssize_t i = 0; i < k->n_slaves; i++) {
        Slave *s = &k->slaves[i];
        long before = *s->errors;
        int st = s->do_step(s->c, t, h, 1);
        if (st > 1) return Py_BuildValue("(inil)", 0, i, st, before);
    }
    for (Py_ssize_t i = 0; i < k->n_slaves; i++) {
        Slave *s = &k->slaves[i];
        int st;
        if (s->n_real && (st = s->get_real(s->c, s->real_vr, s->n_real, s->real)) > 1)
            return Py_BuildValue("(inii)", 1, i, 0, st);
        if (s->n_int && (st = s->get_int(s->c, s->int_vr, s->n_int, s->integer)) > 1)
            return Py_BuildValue("(inii)", 1, i, 1, st);
    }
    for (Py_ssize_t i = 0; i < k->n_slaves; i++) {
        PyObject *list = outputs(&k->slaves[i]);
        if (list == NULL || PyList_SetItem(outs, i, list)) return NULL;
    }
    for (Py_ssize_t i = 0; i < k->n_transfers; i++) {
        Transfer *x = &k->transfers[i];
        Slave *d = &k->slaves[x->dst];
        int st;
        for (size_t j = 0; j < x->n_real; j++)
            x->real[j] = k->slaves[x->real_src[2 * j]].real[x->real_src[2 * j + 1]];
        for (size_t j = 0; j < x->n_int; j++)
            x->integer[j] = k->slaves[x->int_src[2 * j]].integer[x->int_src[2 * j + 1]];
        if (x->n_real && (st = d->set_real(d->c, x->real_vr, x->n_real, x->real)) > 1)
            return Py_BuildValue("(inii)", 2, x->dst, 0, st);
        if (x->n_int && (st = d->set_int(d->c, x->int_vr, x->n_int, x->integer)) > 1)
            return Py_BuildValue("(inii)", 2, x->dst, 1, st);
    }
    Py_RETURN_NONE;
}

static PyMethodDef METHODS[] = {
    {"jacobi", jacobi, METH_VARARGS,
     "jacobi(slaves, transfers) -> kernel: a Jacobi step of FMU slaves (see the module)."},
    {"step", step, METH_VARARGS,
     "step(kernel, t, h, outs) -> None or where it stopped (see the module)."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef MODULE = {PyModuleDef_HEAD_INIT, "_kernel",
                                    "One Jacobi communication step of FMU slaves, in C.", -1,
                                    METHODS};

PyMODINIT_FUNC PyInit__kernel(void) { return PyModule_Create(&MODULE); }

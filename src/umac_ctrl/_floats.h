/* Python floats in and out of C doubles, for the compiled kernels (_dynamics.c, _iftstsmc.c). */
#ifndef UMAC_CTRL_FLOATS_H
#define UMAC_CTRL_FLOATS_H

#define PY_SSIZE_T_CLEAN
#include <Python.h>

/* n floats of a sequence into v; -1 with an exception set if it is not one */
static int floats(PyObject *seq, double *v, Py_ssize_t n, const char *what) {
    PyObject *fast = PySequence_Fast(seq, what);
    if (fast == NULL) return -1;
    if (PySequence_Fast_GET_SIZE(fast) != n) {
        PyErr_Format(PyExc_ValueError, "%s: expected %zd values", what, n);
        Py_DECREF(fast);
        return -1;
    }
    PyObject **items = PySequence_Fast_ITEMS(fast);
    for (Py_ssize_t i = 0; i < n; i++) {
        v[i] = PyFloat_AsDouble(items[i]);
        if (v[i] == -1.0 && PyErr_Occurred()) {
            Py_DECREF(fast);
            return -1;
        }
    }
    Py_DECREF(fast);
    return 0;
}

/* A new list of the n doubles of x, or NULL with an exception set */
static PyObject *float_list(const double *x, Py_ssize_t n) {
    PyObject *list = PyList_New(n);
    if (list == NULL) return NULL;
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *f = PyFloat_FromDouble(x[i]);
        if (f == NULL) {
            Py_DECREF(list);
            return NULL;
        }
        PyList_SET_ITEM(list, i, f);
    }
    return list;
}

#endif

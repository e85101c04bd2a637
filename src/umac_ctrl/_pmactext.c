/* A number as the emulated PMAC prints it, compiled: hil_sim.framing.python_format_value's
 * text for every float, made by the same CPython conversions (PyOS_double_to_string) that
 * format() and str(int) use, so the two agree character for character
 * (tests/emulator/test_format_kernel.py). The cycle line's reply prints 14 numbers; in Python
 * they took 9-15 % of its handling. */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

/* text (from PyOS_double_to_string, freed here) as a str, with trailing zeros and then a
 * trailing point cut off when strip: .rstrip("0").rstrip(".") */
static PyObject *taken(char *text, int strip) {
    Py_ssize_t n = (Py_ssize_t)strlen(text);
    if (strip) {
        while (n > 0 && text[n - 1] == '0') n--;
        if (n > 0 && text[n - 1] == '.') n--;
    }
    PyObject *out = PyUnicode_FromStringAndSize(text, n);
    PyMem_Free(text);
    return out;
}

static PyObject *format_value(PyObject *self, PyObject *arg) {
    (void)self;
    double v = PyFloat_AsDouble(arg);
    if (v == -1.0 && PyErr_Occurred()) return NULL;
    if (-1e15 < v && v < 1e15) {
        double whole = trunc(v);
        if (whole == v) { /* str(int(v)): exact below 1e15; 0 for -0.0 */
            char digits[24];
            int n = snprintf(digits, sizeof digits, "%lld", (long long)whole);
            return PyUnicode_FromStringAndSize(digits, n);
        }
    } else if (isnan(v)) {
        return PyUnicode_FromString("nan");
    } else if (isinf(v)) {
        return PyUnicode_FromString(v > 0 ? "inf" : "-inf");
    }
    char *text = PyOS_double_to_string(v, 'g', 12, 0, NULL); /* format(v, ".12g") */
    if (text == NULL) return NULL;
    if (strchr(text, 'e') == NULL || fabs(v) >= 1.0) return taken(text, 0);
    PyMem_Free(text); /* small values in fixed point: f"{v:.12f}", stripped */
    text = PyOS_double_to_string(v, 'f', 12, 0, NULL);
    return text == NULL ? NULL : taken(text, 1);
}

static PyMethodDef methods[] = {
    {"format_value", format_value, METH_O,
     "format_value(value) -> the number as the emulated PMAC prints it"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_pmactext",
    "The emulated PMAC's number printing, compiled: character for character the Python text.",
    -1, methods,
};

PyMODINIT_FUNC PyInit__pmactext(void) { return PyModule_Create(&module); }

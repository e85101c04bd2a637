/* umac_ctrl._iftstsmc: one IFTSTSMC step on floats, compiled.
 *
 * In the running loop the controller's step was half of each cycle's computation, and most of
 * it the RBF networks (30 exp, 60 products a step) and the law's flat loop, all Python float
 * operations. This is the same arithmetic, operation for operation and in the same order, as
 * umac_ctrl.control.rbf.RbfJoints.activate, umac_ctrl.control.iftstsmc.iftstsmc_floats and
 * RbfJoints.adapt, with libm's pow, exp, sqrt and copysign, as Python's ** and math use. Built
 * without floating-point contraction (-ffp-contract=off, setup.py), IEEE doubles then give bit
 * for bit the Python results (tests/control/test_iftstsmc_kernel.py); the Python code stays
 * the reference, the fallback and the batch path. Where Python raises (a pow that overflows,
 * 0 to a negative power, a division by zero), this returns None and the caller runs the Python
 * code, which raises with its own message.
 *
 * step(q, dq, e, de, ddq, w, weights, rows, centres, joints, dt, uniform, paper, leak, w_max)
 *   -> (v, s, a_eq, w_next, fhat, weights_next, norms), or None
 *   q … w, w_max: lists of n floats; weights: n lists of m floats (Ŵ); leak: n floats or None;
 *   rows: n × (k1, k2, k3, k4, alpha, beta, eps, rate) and centres: m × (c0, c1) and joints:
 *   n × (q̄, Δq, v̄, −2b²), each packed as doubles; uniform, paper: the law's two switches.
 */
#include "_floats.h"
#include <math.h>

#define MAX_JOINTS 32
#define MAX_CENTRES 256
#define ROW 8
#define JOINT 4

/* x ** y as Python's float_pow computes it for the finite bases here; *err where it raises. */
static double power(double x, double y, int *err) {
    if (x == 0.0 && y < 0.0) {
        *err = 1; /* ZeroDivisionError */
        return 0.0;
    }
    double r = pow(x, y);
    if (isinf(r) && isfinite(x) && isfinite(y)) *err = 1; /* OverflowError */
    return r;
}

static double sign(double x) {
    if (x != x) return x;
    return (double)((x > 0.0) - (x < 0.0));
}

static const double *packed(PyObject *obj, Py_ssize_t count, const char *name) {
    if (!PyBytes_Check(obj) || PyBytes_GET_SIZE(obj) != count * (Py_ssize_t)sizeof(double)) {
        PyErr_Format(PyExc_TypeError, "%s: expected %zd packed doubles", name, count);
        return NULL;
    }
    return (const double *)PyBytes_AS_STRING(obj);
}

static PyObject *py_step(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    (void)self;
    if (nargs != 15) {
        PyErr_SetString(PyExc_TypeError, "step(q, dq, e, de, ddq, w, weights, rows, centres, "
                                         "joints, dt, uniform, paper, leak, w_max)");
        return NULL;
    }
    if (!PyList_Check(args[0])) {
        PyErr_SetString(PyExc_TypeError, "q: expected a list");
        return NULL;
    }
    Py_ssize_t n = PyList_GET_SIZE(args[0]);
    if (!PyBytes_Check(args[8])) {
        PyErr_SetString(PyExc_TypeError, "centres: expected packed doubles");
        return NULL;
    }
    Py_ssize_t m = PyBytes_GET_SIZE(args[8]) / (Py_ssize_t)(2 * sizeof(double));
    if (n < 1 || n > MAX_JOINTS || m < 1 || m > MAX_CENTRES) {
        PyErr_SetString(PyExc_ValueError, "step: 1..32 joints and 1..256 centres");
        return NULL;
    }
    double q[MAX_JOINTS], dq[MAX_JOINTS], e[MAX_JOINTS], de[MAX_JOINTS], ddq[MAX_JOINTS];
    double w[MAX_JOINTS], w_max[MAX_JOINTS], leak[MAX_JOINTS];
    if (floats(args[0], q, n, "q") || floats(args[1], dq, n, "dq") || floats(args[2], e, n, "e")
        || floats(args[3], de, n, "de") || floats(args[4], ddq, n, "ddq")
        || floats(args[5], w, n, "w") || floats(args[14], w_max, n, "w_max"))
        return NULL;
    int leaky = args[13] != Py_None;
    if (leaky && floats(args[13], leak, n, "leak")) return NULL;
    const double *rows = packed(args[7], n * ROW, "rows");
    const double *centres = packed(args[8], m * 2, "centres");
    const double *joints = packed(args[9], n * JOINT, "joints");
    if (rows == NULL || centres == NULL || joints == NULL) return NULL;
    double dt = PyFloat_AsDouble(args[10]);
    if (dt == -1.0 && PyErr_Occurred()) return NULL;
    int uniform = PyObject_IsTrue(args[11]), paper = PyObject_IsTrue(args[12]);
    if (uniform < 0 || paper < 0) return NULL;
    PyObject *weights = args[6];
    if (!PyList_Check(weights) || PyList_GET_SIZE(weights) != n) {
        PyErr_SetString(PyExc_TypeError, "weights: expected n lists");
        return NULL;
    }

    double v[MAX_JOINTS], s_k[MAX_JOINTS], a_k[MAX_JOINTS], w_next[MAX_JOINTS];
    double fhat[MAX_JOINTS], norms[MAX_JOINTS];
    static double wt[MAX_JOINTS][MAX_CENTRES];
    double h[MAX_CENTRES];
    int err = 0;
    for (Py_ssize_t i = 0; i < n && !err; i++) {
        if (floats(PyList_GET_ITEM(weights, i), wt[i], m, "weights row")) return NULL;
        const double *jt = joints + JOINT * i, *r = rows + ROW * i;
        /* RbfJoints.activate */
        if (jt[1] == 0.0 || jt[2] == 0.0 || jt[3] == 0.0) {
            err = 1;
            break;
        }
        double z0 = (q[i] - jt[0]) / jt[1];
        double z1 = dq[i] / jt[2];
        double acc = 0.0;
        for (Py_ssize_t j = 0; j < m; j++) {
            double d0 = z0 - centres[2 * j], d1 = z1 - centres[2 * j + 1];
            double arg = (d0 * d0 + d1 * d1) / jt[3];
            h[j] = exp(arg);
            if (isinf(h[j]) && isfinite(arg)) err = 1; /* math.exp: OverflowError */
            acc = j == 0 ? wt[i][0] * h[0] : acc + wt[i][j] * h[j];
        }
        fhat[i] = acc;
        /* iftstsmc_floats */
        double k1 = r[0], k2 = r[1], k3 = r[2], k4 = r[3], alpha = r[4], beta = r[5];
        double eps = r[6], rate = r[7];
        double ei = e[i], dei = de[i], ae = fabs(ei);
        double s = dei + copysign(power(ae, alpha, &err), ei) + copysign(power(ae, beta, &err), ei);
        double a_eq = alpha * power(eps > ae ? eps : ae, alpha - 1.0, &err) * dei
                      + beta * power(ae, beta - 1.0, &err) * dei;
        double a = fabs(s), rt = sqrt(a);
        double half = copysign(rt, s), three_half = copysign(a * rt, s);
        double wdot = uniform ? -k2 * sign(s) - k4 * (s * a) : -k2 * half - k4 * three_half;
        v[i] = -ddq[i] + a_eq + k1 * half + k3 * three_half - w[i] + fhat[i];
        s_k[i] = s;
        a_k[i] = a_eq;
        w_next[i] = w[i] + dt * wdot;
        double c = paper ? rate * (s * a) : rate * s;
        /* RbfJoints.adapt */
        double sq = 0.0;
        for (Py_ssize_t j = 0; j < m; j++) {
            double x = leaky ? wt[i][j] + (h[j] * c - leak[i] * wt[i][j]) : wt[i][j] + h[j] * c;
            wt[i][j] = x;
            sq = j == 0 ? x * x : sq + x * x;
        }
        double norm = sqrt(sq);
        if (norm > w_max[i]) {
            if (norm == 0.0) { /* w_max < 0: Python's division raises */
                err = 1;
                break;
            }
            double scale = w_max[i] / norm;
            for (Py_ssize_t j = 0; j < m; j++) wt[i][j] = wt[i][j] * scale;
            norm = w_max[i];
        }
        norms[i] = norm;
    }
    if (err) Py_RETURN_NONE; /* the caller runs the Python code, which raises */

    PyObject *next = PyList_New(n);
    if (next == NULL) return NULL;
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *row = float_list(wt[i], m);
        if (row == NULL) {
            Py_DECREF(next);
            return NULL;
        }
        PyList_SET_ITEM(next, i, row);
    }
    PyObject *out[6] = {float_list(v, n), float_list(s_k, n), float_list(a_k, n), float_list(w_next, n),
                        float_list(fhat, n), float_list(norms, n)};
    for (int i = 0; i < 6; i++) {
        if (out[i] == NULL) {
            for (int j = 0; j < 6; j++) Py_XDECREF(out[j]);
            Py_DECREF(next);
            return NULL;
        }
    }
    return Py_BuildValue("(NNNNNNN)", out[0], out[1], out[2], out[3], out[4], next, out[5]);
}

static PyMethodDef methods[] = {
    {"step", (PyCFunction)(void (*)(void))py_step, METH_FASTCALL,
     "step(q, dq, e, de, ddq, w, weights, rows, centres, joints, dt, uniform, paper, leak, "
     "w_max) -> (v, s, a_eq, w_next, fhat, weights_next, norms), or None"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_iftstsmc",
    "One IFTSTSMC step on floats, compiled: bit for bit the Python results.", -1, methods,
};

PyMODINIT_FUNC PyInit__iftstsmc(void) { return PyModule_Create(&module); }

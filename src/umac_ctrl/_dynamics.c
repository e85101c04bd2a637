/* umac_ctrl._dynamics: the scalar mechanism kernels, compiled.
 *
 * The emulator integrates the true plant at every servo tick (2.2586 kHz); in Python its
 * right-hand side cost two thirds of the tick, and the nominal model a tenth of the control
 * step. This is the same arithmetic, operation for
 * operation and in the same order, as umac_ctrl.mechanism.make_side_kernel,
 * umac_ctrl.mechanism.solve_sym3 and hil_sim.plant.make_accel / coupling / make_rhs with
 * math.sqrt, math.tanh, math.sin, math.cos and hil_sim.plant._sigmoid / _decay. Built without
 * floating-point contraction (-ffp-contract=off, setup.py), IEEE doubles then give bit for bit
 * the Python results (tests/simulate/test_dynamics_kernel.py), and the Python code stays the
 * reference and the batch path. Where Python raises (a square root of a negative number, a
 * division by zero), this returns None instead, and the caller runs the Python code, which
 * raises with its own message.
 *
 * side(params, q1, q2, phi, dq1, dq2, dphi) -> the 17 terms of side_terms, or None
 *   params: umac_ctrl.mechanism.side_kernel_values(side) packed as doubles, struct Side.
 * rhs(params, t, x, tau, t_in, dist) -> list of 12 floats, or None
 *   params: the bytes of hil_sim.plant.kernel_params(coefficients), N_PARAMS doubles in the
 *   order of struct Params; x: 12 floats [q, dq]; tau, dist: 6 floats; t_in: 2 floats.
 */
#include "_floats.h"
#include <math.h>
#include <string.h>

typedef struct {
    /* umac_ctrl.mechanism.SideParams, the fields the kernel reads */
    double link1, link2, spacing, ratio, gravity;
    double quarter1, quarter2, half1, half2, rod1, rod2, inv_l1sq, inv_l2sq;
    double m_at_p, m_diag1, m_diag2, m_wheel, load_moment, load_moment_r;
    double weight_p, weight1, weight2;
} Side;

typedef struct {
    double fv_slider, fc_slider, fv_wheel, fc_wheel;  /* hil_sim.plant.DriveTrain */
} Drive;

typedef struct {
    Side left, right;
    Drive left_drive, right_drive;
    double k_lin, c_lin, k_rot, c_rot, vs_slider, vs_wheel, surface_z, width, buoyancy, drag;
    double slam, slam_tau, rot_quad, rot_lin;
} Params;

#define N_PARAMS ((Py_ssize_t)(sizeof(Params) / sizeof(double)))

/* *err is set where the Python code would raise (a division by zero, a square root of a
 * negative number); the caller then hands over to it. */
static double divide(double a, double b, int *err) {
    if (b == 0.0) {
        *err = 1;
        return 0.0;
    }
    return a / b;
}

typedef struct {
    double m11, m12, m13, m22, m23, m33, b1, b2, b3, x, z, vx, vz, a11, a12, a21, a22;
} Terms;

/* umac_ctrl.mechanism.make_side_kernel (with lower_intersection) */
static void side(const Side *p, double q1, double q2, double phi, double dq1, double dq2,
                 double dphi, Terms *s, int *err) {
    double sp = p->spacing, l1 = p->link1, l2 = p->link2;
    double dz = q1 - q2;
    double d2 = sp * sp + dz * dz;
    double a = divide(l1 * l1 - l2 * l2 + d2, 2.0 * d2, err);
    double h2 = divide(l1 * l1, d2, err) - a * a;
    if (h2 < 0.0) {
        *err = 1;
        return;
    }
    double h = sqrt(h2);
    double x = a * sp + h * dz;
    double z = a * dz - h * sp - q1;
    double d1x = x, d1z = z + q1, d2x = x - sp, d2z = z + q2;
    double inv_det = divide(1.0, d1x * d2z - d1z * d2x, err);
    double t2 = d2z * inv_det;
    double a12 = d1z * t2;
    double a11 = -a12;
    double a21 = d1z * (d2x * inv_det);
    double a22 = -(d1x * t2);
    double vx = a11 * (dq1 - dq2);
    double vz = a21 * dq1 + a22 * dq2;
    double e1z = vz + dq1, e2z = vz + dq2;
    double vx2 = vx * vx;
    double n1 = vx2 + e1z * e1z;
    double n2 = vx2 + e2z * e2z;
    double bx = (d1z * n2 - d2z * n1) * inv_det;
    double bz = (d2x * n1 - d1x * n2) * inv_det;
    double u1 = d1z * a11, u2 = d2z * a11;
    double il1 = p->inv_l1sq, il2 = p->inv_l2sq;
    double w11 = (d1x * (a21 + 1.0) - u1) * il1;
    double w12 = (d1x * a22 + u1) * il1;
    double w21 = (d2x * a21 - u2) * il2;
    double w22 = (d2x * (a22 + 1.0) + u2) * il2;
    double g1 = (d1x * bz - d1z * bx) * il1;
    double g2 = (d2x * bz - d2z * bx) * il2;
    double iw11 = p->rod1 * w11, iw12 = p->rod1 * w12;
    double iw21 = p->rod2 * w21, iw22 = p->rod2 * w22;
    double th = divide(phi, p->ratio, err);
    double c = cos(th), sn = sin(th);
    double thd = divide(dphi, p->ratio, err);
    double a11sq = a11 * a11;
    double mp = p->m_at_p, q1_ = p->quarter1, q2_ = p->quarter2;
    s->m11 = p->m_diag1 + mp * (a11sq + a21 * a21) - p->half1 * a21 + iw11 * w11 + iw21 * w21;
    s->m12 = mp * (a21 * a22 - a11sq) - q1_ * a22 - q2_ * a21 + iw11 * w12 + iw21 * w22;
    s->m22 = p->m_diag2 + mp * (a11sq + a22 * a22) - p->half2 * a22 + iw12 * w12 + iw22 * w22;
    double a11c = a11 * c, lmr = p->load_moment_r;
    s->m13 = lmr * (a11c + a21 * sn);
    s->m23 = lmr * (a22 * sn - a11c);
    double cent = p->load_moment * thd * thd;
    double hx = mp * bx - cent * sn;
    double hz = mp * bz + cent * c;
    double a11hx = a11 * hx;
    s->b1 = a11hx + a21 * hz - q1_ * bz + iw11 * g1 + iw21 * g2 + p->weight_p * a21 - p->weight1;
    s->b2 = a22 * hz - a11hx - q2_ * bz + iw12 * g1 + iw22 * g2 + p->weight_p * a22 - p->weight2;
    s->b3 = lmr * (c * bx + sn * (bz + p->gravity));
    s->m33 = p->m_wheel;
    s->x = x, s->z = z, s->vx = vx, s->vz = vz;
    s->a11 = a11, s->a12 = a12, s->a21 = a21, s->a22 = a22;
}

/* umac_ctrl.mechanism.solve_sym3 */
static void solve_sym3(const Terms *m, double r1, double r2, double r3, double *out, int *err) {
    double inv33 = divide(1.0, m->m33, err);
    double k1 = m->m13 * inv33, k2 = m->m23 * inv33;
    double s11 = m->m11 - m->m13 * k1, s12 = m->m12 - m->m13 * k2, s22 = m->m22 - m->m23 * k2;
    double t1 = r1 - k1 * r3, t2 = r2 - k2 * r3;
    double inv = divide(1.0, s11 * s22 - s12 * s12, err);
    double x1 = (s22 * t1 - s12 * t2) * inv;
    double x2 = (s11 * t2 - s12 * t1) * inv;
    out[0] = x1;
    out[1] = x2;
    out[2] = (r3 - m->m13 * x1 - m->m23 * x2) * inv33;
}

/* hil_sim.plant._sigmoid: Python's max(-60.0, min(60.0, u)), NaN included */
static double sigmoid(double u) {
    double v = u < 60.0 ? u : 60.0;
    v = v > -60.0 ? v : -60.0;
    return 1.0 / (1.0 + exp(-v));
}

/* hil_sim.plant._decay */
static double decay(double u) { return u >= 0.0 ? exp(-u) : 0.0; }

/* hil_sim.plant.make_accel */
static void accel(const Params *c, const Side *p, const Drive *d, const Terms *s,
                  const double *dq, const double *tau, const double *dist, double fx, double fz,
                  double torque, double t, double t_in, int k, double *out, int *err) {
    double r = p->ratio;
    double sig = sigmoid(divide(c->surface_z - s->z, c->width, err));
    double drag = sig * c->drag * sqrt(s->vx * s->vx + s->vz * s->vz);
    fx = fx - drag * s->vx;
    fz = fz + sig * c->buoyancy + c->slam * decay(divide(t - t_in, c->slam_tau, err))
         - drag * s->vz;
    double thd = divide(dq[k + 2], r, err);
    torque = torque - sig * (c->rot_quad * fabs(thd) * thd + c->rot_lin * thd);
    double v1 = dq[k], v2 = dq[k + 1], vp = dq[k + 2];
    double f1 = tau[k] + dist[k] - s->b1 + s->a11 * fx + s->a21 * fz - d->fv_slider * v1
                - d->fc_slider * tanh(divide(v1, c->vs_slider, err));
    double f2 = tau[k + 1] + dist[k + 1] - s->b2 + s->a12 * fx + s->a22 * fz - d->fv_slider * v2
                - d->fc_slider * tanh(divide(v2, c->vs_slider, err));
    double f3 = tau[k + 2] + dist[k + 2] - s->b3 + divide(torque, r, err) - d->fv_wheel * vp
                - d->fc_wheel * tanh(divide(vp, c->vs_wheel, err));
    solve_sym3(s, f1, f2, f3, out, err);
}

/* hil_sim.plant.make_rhs with rod_forces and coupling */
static void rhs(const Params *c, double t, const double *x, const double *tau,
                const double *t_in, const double *dist, double *out, int *err) {
    const double *q = x, *dq = x + 6;
    Terms sl, sr;
    side(&c->left, q[0], q[1], q[2], dq[0], dq[1], dq[2], &sl, err);
    if (*err) return;
    side(&c->right, q[3], q[4], q[5], dq[3], dq[4], dq[5], &sr, err);
    if (*err) return;
    double rl = c->left.ratio, rr = c->right.ratio;
    double th0 = divide(q[2], rl, err), th1 = divide(dq[2], rl, err);
    double tho0 = divide(q[5], rr, err), tho1 = divide(dq[5], rr, err);
    double fx = -c->k_lin * (sl.x - sr.x) - c->c_lin * (sl.vx - sr.vx);
    double fz = -c->k_lin * (sl.z - sr.z) - c->c_lin * (sl.vz - sr.vz);
    double torque = -c->k_rot * (th0 - tho0) - c->c_rot * (th1 - tho1);
    for (int i = 0; i < 6; i++) out[i] = dq[i];
    accel(c, &c->left, &c->left_drive, &sl, dq, tau, dist, fx, fz, torque, t, t_in[0], 0,
          out + 6, err);
    accel(c, &c->right, &c->right_drive, &sr, dq, tau, dist, -fx, -fz, -torque, t, t_in[1], 3,
          out + 9, err);
}

/* The bytes of a packed parameter struct into out; -1 with TypeError if obj is not one. */
static int params(PyObject *obj, void *out, size_t size, const char *packer) {
    if (!PyBytes_Check(obj) || PyBytes_GET_SIZE(obj) != (Py_ssize_t)size) {
        PyErr_Format(PyExc_TypeError, "params: expected the bytes of %s", packer);
        return -1;
    }
    memcpy(out, PyBytes_AS_STRING(obj), size);
    return 0;
}

static PyObject *py_rhs(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    (void)self;
    if (nargs != 6) {
        PyErr_SetString(PyExc_TypeError, "rhs(params, t, x, tau, t_in, dist)");
        return NULL;
    }
    Params c;
    if (params(args[0], &c, sizeof c, "hil_sim.plant.kernel_params()")) return NULL;
    double t = PyFloat_AsDouble(args[1]);
    if (t == -1.0 && PyErr_Occurred()) return NULL;
    double x[12], tau[6], t_in[2], dist[6], out[12];
    if (floats(args[2], x, 12, "x") || floats(args[3], tau, 6, "tau")
        || floats(args[4], t_in, 2, "t_in") || floats(args[5], dist, 6, "dist"))
        return NULL;
    int err = 0;
    rhs(&c, t, x, tau, t_in, dist, out, &err);
    if (err) Py_RETURN_NONE;  /* the caller runs the Python code, which raises */
    return float_list(out, 12);
}

static PyObject *py_side(PyObject *self, PyObject *const *args, Py_ssize_t nargs) {
    (void)self;
    if (nargs != 7) {
        PyErr_SetString(PyExc_TypeError, "side(params, q1, q2, phi, dq1, dq2, dphi)");
        return NULL;
    }
    Side p;
    if (params(args[0], &p, sizeof p, "umac_ctrl.mechanism.side_kernel_values()")) return NULL;
    double v[6];
    for (int i = 0; i < 6; i++) {
        v[i] = PyFloat_AsDouble(args[i + 1]);
        if (v[i] == -1.0 && PyErr_Occurred()) return NULL;
    }
    Terms s;
    int err = 0;
    side(&p, v[0], v[1], v[2], v[3], v[4], v[5], &s, &err);
    if (err) Py_RETURN_NONE;
    return Py_BuildValue("(ddddddddddddddddd)", s.m11, s.m12, s.m13, s.m22, s.m23, s.m33, s.b1,
                         s.b2, s.b3, s.x, s.z, s.vx, s.vz, s.a11, s.a12, s.a21, s.a22);
}

static PyMethodDef methods[] = {
    {"side", (PyCFunction)(void (*)(void))py_side, METH_FASTCALL,
     "side(params, q1, q2, phi, dq1, dq2, dphi) -> one side's 17 kernel terms, or None"},
    {"rhs", (PyCFunction)(void (*)(void))py_rhs, METH_FASTCALL,
     "rhs(params, t, x, tau, t_in, dist) -> the plant's dx/dt as 12 floats"},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_dynamics",
    "The scalar mechanism kernels, compiled: bit for bit the Python results.", -1,
    methods,
};

PyMODINIT_FUNC PyInit__dynamics(void) {
    PyObject *m = PyModule_Create(&module);
    if (m != NULL && PyModule_AddIntConstant(m, "N_PARAMS", (long)N_PARAMS) < 0) {
        Py_DECREF(m);
        return NULL;
    }
    return m;
}

/* quadfdi.components._native: the controller's compiled twin (controller.py's Controller.step:
 * _filter, _desired_force, update_outputs and the step's tail; allocation.py's allocate4 and
 * allocate4_lowering; fault_laws.py's sig and fault_gain_weight; the fault laws and the
 * three- and two-rotor allocations are in _native_fault_laws.c).
 *
 * The same conventions as _native.c: the same IEEE operations in the same order as the Python
 * (which evaluates left to right: a - b * c - d is (a - (b * c)) - d), libm's sin, cos, tan,
 * asin and sqrt as Python's math module calls them, CPython's own atan2 special cases
 * (m_atan2) and its float % (float_rem), Python's min and max (the first argument unless the
 * second compares strictly beyond it), and math.hypot called in Python (CPython 3.11's hypot
 * is its own algorithm, not libm's). tests/test_native_controller.py compares the twin with the
 * Python bit for bit. The Python stays the reference: read the equations there.
 *
 * The twin covers what it can say for sure is its case; for anything else it returns None
 * before it changes anything, and Controller.step runs its Python on the same state (the two
 * can alternate freely): inputs or state that are not finite floats or ints within 2**53, and
 * any step where Python would have raised (a math domain error, a division by zero).
 */
#define Py_LIMITED_API 0x03080000
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

#include "_native.h"
#include "_native_arith.h"
#include "_native_fault_laws.h"

static PyObject *math_hypot; /* math.hypot, looked up once */

int controller_init(void)
{
    PyObject *math = PyImport_ImportModule("math");
    if (math == NULL) return -1;
    math_hypot = PyObject_GetAttrString(math, "hypot");
    Py_DECREF(math);
    return math_hypot == NULL ? -1 : 0;
}

/* math.hypot(x, y), called in Python; -1 where it raised */
static int py_hypot(double x, double y, double *out)
{
    PyObject *a = PyFloat_FromDouble(x), *b = PyFloat_FromDouble(y), *r = NULL;
    if (a != NULL && b != NULL) r = PyObject_CallFunctionObjArgs(math_hypot, a, b, NULL);
    Py_XDECREF(a);
    Py_XDECREF(b);
    if (r == NULL) return -1;
    *out = PyFloat_AsDouble(r);
    Py_DECREF(r);
    return (*out == -1.0 && PyErr_Occurred()) ? -1 : 0;
}

/* ---- reading the state: a value the twin takes, or "not mine" ----------------------------- */
#define NOT_MINE 1  /* a value the twin does not take: the Python steps */
#define FAILED (-1) /* a Python error set: the arguments are not the controller's */

/* a finite float, or an int whose double is exact (|v| <= 2**53: Python's arithmetic and
   comparisons of it are the double's); not their subclasses (bool, numpy's float64: their
   arithmetic in Python gives their own types, which the twin's outputs would not have) */
static int number(PyObject *o, double *v)
{
    if (PyFloat_CheckExact(o)) {
        *v = PyFloat_AsDouble(o);
    } else if (PyLong_CheckExact(o)) {
        *v = PyLong_AsDouble(o);
        if (*v == -1.0 && PyErr_Occurred()) {
            PyErr_Clear();
            return NOT_MINE;
        }
        if (fabs(*v) > 9007199254740992.0) return NOT_MINE;
    } else {
        return NOT_MINE;
    }
    return isfinite(*v) ? 0 : NOT_MINE;
}

/* n values of the list or tuple seq from first, with the objects themselves (borrowed) */
static int numbers(PyObject *seq, Py_ssize_t first, Py_ssize_t n, double *v, PyObject **obj)
{
    int list = PyList_Check(seq);
    if (!list && !PyTuple_Check(seq)) return NOT_MINE;
    if ((list ? PyList_Size(seq) : PyTuple_Size(seq)) < first + n) return NOT_MINE;
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *o = list ? PyList_GetItem(seq, first + i) : PyTuple_GetItem(seq, first + i);
        int rc = number(o, &v[i]);
        if (rc) return rc;
        if (obj != NULL) obj[i] = o;
    }
    return 0;
}

/* a pair of 3-vectors ([pf, vf] or [ef, wf]) or None (*none = 1) */
static int pair_of_vectors(PyObject *o, double *v, int *none)
{
    *none = o == Py_None;
    if (*none) return 0;
    if (!PyList_Check(o) || PyList_Size(o) != 2) return NOT_MINE;
    int rc = numbers(PyList_GetItem(o, 0), 0, 3, v, NULL);
    return rc ? rc : numbers(PyList_GetItem(o, 1), 0, 3, v + 3, NULL);
}

/* a step constant: a float, or None (*none = 1) */
static int step_constant(PyObject *o, double *v, int *none)
{
    *none = o == Py_None;
    return *none ? 0 : number(o, v);
}

static int small_int(PyObject *o, long lo, long hi, long *v)
{
    if (!PyLong_CheckExact(o)) return NOT_MINE;
    int overflow = 0;
    *v = PyLong_AsLongAndOverflow(o, &overflow);
    if (*v == -1 && PyErr_Occurred()) return FAILED;
    return (overflow || *v < lo || *v > hi) ? NOT_MINE : 0;
}

/* int(round(x)) of a fault or rotor input (round half to even: rint in the default rounding
   mode), as a double */
static double rounded(double x) { return rint(x); }

/* ---- the building blocks ------------------------------------------------------------------ */

/* allocation.allocate4 */
static void allocate4(const double *mi, double fmax, double thrust, double tx, double ty,
                      double tz, Guard *g, double *f)
{
    double base[4], yaw[4], k = 1.0;
    for (int i = 0; i < 4; i++) {
        const double *row = mi + 4 * i;
        base[i] = row[0] * thrust + row[1] * tx + row[2] * ty;
        yaw[i] = row[3] * tz;
    }
    for (int i = 0; i < 4; i++) {
        double b = base[i], w = yaw[i];
        if (b + w > fmax && w > 0.0)
            k = py_min(k, py_max(0.0, dv(g, fmax - b, w)));
        else if (b + w < 0.0 && w < 0.0)
            k = py_min(k, py_max(0.0, dv(g, -b, w)));
    }
    for (int i = 0; i < 4; i++) f[i] = py_min(py_max(base[i] + k * yaw[i], 0.0), fmax);
}

/* allocation.allocate4_lowering; max() over (over, i) tuples: a later rotor wins where its
   "over" equals (==) the best so far, or is larger */
static void allocate4_lowering(const double *mi, double fmax, double thrust, double tx,
                               double ty, double tz, Guard *g, double *f)
{
    allocate4(mi, fmax, thrust, tx, ty, tz, g, f);
    double over = f[0] - mi[0] * thrust;
    int k = 0;
    for (int i = 1; i < 4; i++) {
        double o = f[i] - mi[4 * i] * thrust;
        if (o == over || o > over) {
            over = o;
            k = i;
        }
    }
    if (over <= 0.0) return;
    allocate4(mi, fmax, py_max(thrust - dv(g, over, mi[4 * k]), 0.0), tx, ty, tz, g, f);
}

/* fault_laws.fault_gain_weight */
static double fault_gain_weight(const double *c, double r)
{
    r = fabs(r);
    if (r <= c[K_FAULT_GAIN_SPIN]) return 1.0;
    if (r >= c[K_FAULT_GAIN_SPIN] + c[K_FAULT_GAIN_FADE]) return 0.0;
    return (c[K_FAULT_GAIN_SPIN] + c[K_FAULT_GAIN_FADE] - r) / c[K_FAULT_GAIN_FADE];
}

/* ---- Controller.step ---------------------------------------------------------------------- */

/* a value of an output list: a new float, or the input's own object passed through */
typedef struct {
    double v;
    PyObject *src; /* borrowed, or NULL */
} Out;

static PyObject *out_object(Out o)
{
    if (o.src != NULL) {
        Py_INCREF(o.src);
        return o.src;
    }
    return PyFloat_FromDouble(o.v);
}

static PyObject *out_list(const Out *o, Py_ssize_t n)
{
    PyObject *list = PyList_New(n);
    if (list == NULL) return NULL;
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *x = out_object(o[i]);
        if (x == NULL) {
            Py_DECREF(list);
            return NULL;
        }
        PyList_SetItem(list, i, x); /* steals x */
    }
    return list;
}

static PyObject *out_pair(const Out *o)
{
    PyObject *a = out_list(o, 3), *b = a == NULL ? NULL : out_list(o + 3, 3);
    if (b == NULL) {
        Py_XDECREF(a);
        return NULL;
    }
    return Py_BuildValue("[NN]", a, b);
}

static int set_floats(PyObject *list, Py_ssize_t first, const double *v, Py_ssize_t n)
{
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *x = PyFloat_FromDouble(v[i]);
        if (x == NULL || PyList_SetItem(list, first + i, x)) return -1; /* steals x */
    }
    return 0;
}

/* the step: 0 done (the results in *r), NOT_MINE, or FAILED */
typedef struct {
    long mode, given_up, held;
    double alpha_f, alarm_time;
    Out est[6], acc[3], rates[6];
    double att[2], integ[6], err[6], motors[4], f[4];
    PyObject *eta_des3; /* borrowed from u */
} Result;

static int step(const double *c, const Tables *tables, PyObject *u, PyObject *y,
                PyObject *integ_o, PyObject *motors_o, PyObject *est_o, PyObject *acc_o,
                PyObject *rates_o, PyObject *att_o,
                long mode_before, long given_up, long held, double alpha_f, double alarm_time,
                double dt, PyObject *per_dt, Result *res)
{
    Guard g = {0};
    int rc;
    const double *in = c + K_IN;
#define U(name, n, v, o) \
    if ((rc = numbers(u, (Py_ssize_t)in[name], n, v, o))) return rc
    double eta[3], etad[3], pm[3], vm[3], pos_ref[3], vel_ref[3], ar[3], yaw_ref, fault_in,
        rotor_in, alpha_hat[4];
    PyObject *etad_o[3], *pm_o[3], *vm_o[3], *ar_o[3], *eta_o[3], *yaw_ref_o;
    U(I_ETA, 3, eta, eta_o);
    U(I_ETA_DOT, 3, etad, etad_o);
    U(I_POS, 3, pm, pm_o);
    U(I_VEL, 3, vm, vm_o);
    U(I_POS_REF, 3, pos_ref, NULL);
    U(I_VEL_REF, 3, vel_ref, NULL);
    U(I_ACC_REF, 3, ar, ar_o);
    U(I_YAW_REF, 1, &yaw_ref, &yaw_ref_o);
    U(I_FAULT, 1, &fault_in, NULL);
    U(I_ROTOR, 1, &rotor_in, NULL);
    U(I_ALPHA_HAT, 4, alpha_hat, NULL);
#undef U
    double y_cmd[4], integ[6], motors[4], est[6], acc[3], rates[6], att[2];
    int est_none, acc_none, rates_none, att_none = att_o == Py_None;
    if ((rc = numbers(y, (Py_ssize_t)c[K_OUT], 4, y_cmd, NULL))
        || (rc = numbers(integ_o, 0, 6, integ, NULL))
        || (rc = numbers(motors_o, 0, 4, motors, NULL))
        || (rc = pair_of_vectors(est_o, est, &est_none))
        || (rc = pair_of_vectors(rates_o, rates, &rates_none))
        || (!att_none && (rc = numbers(att_o, 0, 2, att, NULL))))
        return rc;
    acc_none = acc_o == Py_None;
    if (!acc_none && (rc = numbers(acc_o, 0, 3, acc, NULL))) return rc;
    /* Controller._step_constants(dt) */
    if (!PyTuple_Check(per_dt) || PyTuple_Size(per_dt) != 8) return NOT_MINE;
    double a_rate, a_acc, a_vel, a_pos, a_give_up, e_up, e_down, lims[6];
    int no_rate, no_acc, no_vel, no_pos, no_give_up, no_up, no_down;
    if ((rc = step_constant(PyTuple_GetItem(per_dt, 0), &a_rate, &no_rate))
        || (rc = step_constant(PyTuple_GetItem(per_dt, 1), &a_acc, &no_acc))
        || (rc = step_constant(PyTuple_GetItem(per_dt, 2), &a_vel, &no_vel))
        || (rc = step_constant(PyTuple_GetItem(per_dt, 3), &a_pos, &no_pos))
        || (rc = step_constant(PyTuple_GetItem(per_dt, 4), &a_give_up, &no_give_up))
        || (rc = step_constant(PyTuple_GetItem(per_dt, 5), &e_up, &no_up))
        || (rc = step_constant(PyTuple_GetItem(per_dt, 6), &e_down, &no_down))
        || (rc = numbers(PyTuple_GetItem(per_dt, 7), 0, 6, lims, NULL)))
        return rc;
    if (no_give_up) return NOT_MINE;

    /* update_outputs: the mode first (it does not depend on the filters) */
    double fault = rounded(fault_in), rotor = rounded(rotor_in);
    long lost = (fault == 1.0 && 1.0 <= rotor && rotor <= 4.0) ? (long)rotor : 0;
    if (lost == 0 && held && c[K_FAULT_LAW] == 2.0 && alpha_f >= c[K_RECOVER]) lost = held;
    double alpha = 0.0;
    int degraded = 0;
    if (lost && given_up != lost) {
        alpha = py_min(py_max(alpha_hat[lost - 1], 0.0), 1.0);
        degraded = alpha < c[K_GIVE_UP] && c[K_FAULT_LAW] == 2.0;
    }
    long mode_in = degraded ? lost + 4 : lost;

    /* _filter */
    double wm[3];
    body_rates(&g, eta[0], eta[1], etad[0], etad[1], etad[2], wm);
    for (int i = 0; i < 3; i++) {
        if (rates_none || no_rate) {
            res->rates[i] = (Out){etad[i], etad_o[i]};
            res->rates[3 + i] = (Out){wm[i], NULL};
        } else {
            res->rates[i] = (Out){rates[i] + a_rate * (etad[i] - rates[i]), NULL};
            res->rates[3 + i] = (Out){rates[3 + i] + a_rate * (wm[i] - rates[3 + i]), NULL};
        }
        res->acc[i] = (acc_none || no_acc) ? (Out){ar[i], ar_o[i]}
                                           : (Out){acc[i] + a_acc * (ar[i] - acc[i]), NULL};
    }
    if (est_none) {
        for (int i = 0; i < 3; i++) {
            res->est[i] = (Out){pm[i], pm_o[i]};
            res->est[3 + i] = (Out){vm[i], vm_o[i]};
        }
    } else {
        for (int i = 0; i < 3; i++) {
            double vf = est[3 + i];
            res->est[3 + i] = no_vel ? (Out){vm[i], vm_o[i]}
                                     : (Out){vf + a_vel * (vm[i] - vf), NULL};
            if (no_pos) {
                res->est[i] = (Out){pm[i], pm_o[i]};
            } else {
                double pred = est[i] + dt * res->est[3 + i].v;
                res->est[i] = (Out){pred + a_pos * (pm[i] - pred), NULL};
            }
        }
    }

    /* update_outputs */
    double phi = eta[0], theta = eta[1], psi = eta[2];
    double phid = res->rates[0].v, thetad = res->rates[1].v, psid = res->rates[2].v;
    double tilt_max = lost == 0 ? c[K_TILT_MAX] : c[K_TILT_MAX_FAULT];
    long mode = lost;

    /* _desired_force(tilt_max, mode_in != 0) */
    double xy[4], out[3];
    if (mode_in != 0) {
        double w = fault_gain_weight(c, psid);
        xy[0] = c[K_LAMBDA_XY] + w * (c[K_LAMBDA_XY_FAULT] - c[K_LAMBDA_XY]);
        xy[1] = c[K_KI_XY] + w * (c[K_KI_XY_FAULT] - c[K_KI_XY]);
        xy[2] = c[K_RHO_XY] + w * (c[K_RHO_XY_FAULT] - c[K_RHO_XY]);
        xy[3] = c[K_EPS_XY];
    } else {
        xy[0] = c[K_LAMBDA_XY], xy[1] = c[K_KI_XY], xy[2] = c[K_RHO_XY], xy[3] = c[K_EPS_XY];
    }
    for (int i = 0; i < 3; i++) {
        double e = res->est[i].v - pos_ref[i];
        double ed = res->est[3 + i].v - vel_ref[i];
        double lam = i == 2 ? c[K_LAMBDA_Z] : xy[0], ki = i == 2 ? c[K_KI_Z] : xy[1];
        double rho = i == 2 ? c[K_RHO_Z] : xy[2], eps = i == 2 ? c[K_EPS_Z] : xy[3];
        double ie = clip(ki * integ[i], c[K_INT_MAX_POS]);
        double s = ed + lam * e + ie;
        out[i] = res->acc[i].v - lam * ed - ki * e - rho * sig(&g, s, eps);
        res->err[i] = e;
    }
    double fx = c[K_MASS] * out[0] + c[K_DRAG_X] * res->est[3].v;
    double fy = c[K_MASS] * out[1] + c[K_DRAG_Y] * res->est[4].v;
    double fz = c[K_MASS] * (out[2] - c[K_G]) + c[K_DRAG_Z] * res->est[5].v;
    if (fz > -1e-6) fz = -1e-6;
    double horiz;
    if (py_hypot(fx, fy, &horiz)) {
        PyErr_Clear();
        return NOT_MINE;
    }
    double lim = -fz * M_TAN(&g, tilt_max);
    if (horiz > lim) {
        double k = dv(&g, lim, horiz);
        fx = fx * k, fy = fy * k;
    }

    double fn = M_SQRT(&g, fx * fx + fy * fy + fz * fz);
    double bx = dv(&g, -fx, fn), by = dv(&g, -fy, fn), bz = dv(&g, -fz, fn);
    double cs = M_COS(&g, psi), ss = M_SIN(&g, psi);
    double bxh = cs * bx + ss * by;
    double byh = -ss * bx + cs * by;
    double phi_d = M_ASIN(&g, py_max(-1.0, py_min(1.0, -byh)));
    double theta_d = m_atan2(bxh, bz);
    /* body_z_axis(phi, theta, psi) */
    double sp = M_SIN(&g, phi), cp = M_COS(&g, phi);
    double st = M_SIN(&g, theta), ct = M_COS(&g, theta);
    double zs = M_SIN(&g, psi), zc = M_COS(&g, psi);
    double zx = zc * st * cp + zs * sp, zy = zs * st * cp - zc * sp, zz = ct * cp;
    double thrust = py_max(0.0, -(fx * zx + fy * zy + fz * zz));
    double pr = res->rates[3].v, qr = res->rates[4].v, rr = res->rates[5].v;
    double jx = c[K_JX], jy = c[K_JY], jz = c[K_JZ];
    /* rotor_momentum(y thrust_cmd, I_rotor, k_f, skip) */
    static const double YAW_SIGN[4] = {-1.0, 1.0, -1.0, 1.0};
    long skip = mode_in <= 4 ? mode_in : 0;
    double h_rot = 0.0;
    for (int i = 0; i < 4; i++) {
        if (i == skip - 1) continue;
        h_rot -= YAW_SIGN[i] * c[K_I_ROTOR] * M_SQRT(&g, dv(&g, py_max(y_cmd[i], 0.0), c[K_K_F]));
    }
    /* gyro(pr, qr, rr, jx, jy, jz, h_rot) */
    double gx = qr * rr * (jz - jy) + qr * h_rot;
    double gy = pr * rr * (jx - jz) - pr * h_rot;
    double gz = pr * qr * (jy - jx);
    /* the tilt-rate limit of the desired roll and pitch */
    double ff1 = 0.0, ff2 = 0.0;
    if (mode == 0 && !att_none && c[K_TILT_RATE_MAX] > 0.0 && dt > 0.0) {
        double l = c[K_TILT_RATE_MAX] * dt;
        double r1 = att[0] + clip(phi_d - att[0], l);
        double r2 = att[1] + clip(theta_d - att[1], l);
        ff1 = dv(&g, r1 - att[0], dt), ff2 = dv(&g, r2 - att[1], dt);
        phi_d = r1, theta_d = r2;
    }
    res->att[0] = phi_d, res->att[1] = theta_d;
    if (mode == 0) {
        /* normal mode, eqs. (20)-(22) */
        double e1 = phi - phi_d, e2 = theta - theta_d;
        double e3 = wrap(psi - yaw_ref);
        double d1 = psid * theta_d + ff1, d2 = -psid * phi_d + ff2;
        double ed1 = phid - d1, ed2 = thetad - d2, ed3 = psid;
        double l = c[K_INT_MAX_ATT], la = c[K_LAMBDA_ATT], ka = c[K_KI_ATT];
        double s1 = ed1 + la * e1 + clip(ka * integ[3], l);
        double s2 = ed2 + la * e2 + clip(ka * integ[4], l);
        double s3 = ed3 + c[K_LAMBDA_YAW] * e3 + clip(c[K_KI_YAW] * integ[5], l);
        double a1 = (-psid * psid * phi_d - la * ed1 - ka * e1
                     - c[K_RHO_ATT] * sig(&g, s1, c[K_EPS_ATT]));
        double a2 = (-psid * psid * theta_d - la * ed2 - ka * e2
                     - c[K_RHO_ATT] * sig(&g, s2, c[K_EPS_ATT]));
        double a3 = -c[K_LAMBDA_YAW] * ed3 - c[K_KI_YAW] * e3
                    - c[K_RHO_YAW] * sig(&g, s3, c[K_EPS_YAW]);
        res->err[3] = e1, res->err[4] = e2, res->err[5] = e3;
        /* hdot_omega(phi, theta, phid, thetad, psid) */
        double hct = M_COS(&g, theta), htt = M_TAN(&g, theta);
        double h1 = phid * thetad * htt + dv(&g, thetad * psid, hct);
        double h2 = -phid * psid * hct;
        double h3 = dv(&g, phid * thetad, hct) + thetad * psid * htt;
        double wd[3];
        body_rates(&g, phi, theta, a1 - h1, a2 - h2, a3 - h3, wd);
        double tx = jx * wd[0] + gx + c[K_DRAG_P] * pr;
        double ty = jy * wd[1] + gy + c[K_DRAG_Q] * qr;
        double tz = jz * wd[2] + gz + c[K_DRAG_R] * rr;
        if (fault == 1.0 && c[K_ALARM_YAW_RELEASE] != 0.0) tz = 0.0;
        if (fault == 1.0 && alarm_time < c[K_ALARM_LOWERING])
            allocate4_lowering(c + K_MINV, c[K_F_MAX], thrust, tx, ty, tz, &g, res->f);
        else
            allocate4(c + K_MINV, c[K_F_MAX], thrust, tx, ty, tz, &g, res->f);
    } else if (c[K_FAULT_LAW] == 2.0) {
        /* fault_law 2: two-rotor flight, or the isolated rotor flown on what is left of it */
        res->err[3] = res->err[4] = res->err[5] = 0.0;
        thrust = two_rotor_collective(c, fx, fy, fz, zx, zy, zz, thrust, &g);
        const double *pair = c + K_PAIRS + 7 * (mode - 1);
        int p1 = (int)pair[0], p2 = (int)pair[1], o = (int)pair[2], l = (int)mode - 1;
        double b1 = pair[3], b2 = pair[4], arm = pair[5], arm_o = pair[6];
        const double *fm = motors;
        double eff = mode_in > 4 ? 1.0 - alpha : 0.0;
        double t_a = arm_o * (fm[o] - eff * fm[l]);
        double tau_b, tau_a;
        two_rotor_torques(c, tables, dt, mode, phi, theta, psi, bx, by, bz, pr, qr, rr, b1, b2,
                          arm * (fm[p1] - fm[p2]), t_a, mode_in > 4, h_rot, &g, &tau_b, &tau_a);
        double *f = res->f;
        f[0] = f[1] = f[2] = f[3] = 0.0;
        if (mode_in > 4) {
            double fo, fl;
            allocate_a(c[K_F_MAX], dv(&g, tau_a, arm_o), eff, &fo, &fl);
            f[o] = fo, f[l] = dv(&g, fl, eff);
            thrust = py_max(thrust - fo - fl, 0.0);
        }
        allocate2(c[K_F_MAX], thrust, dv(&g, tau_b, arm), &f[p1], &f[p2]);
        if (mode_in <= 4 && given_up != mode) f[l] = c[K_PROBE_THRUST];
    } else {
        /* fault_law 0 (the paper's) or 1 (reduced attitude) on the three remaining rotors */
        res->err[3] = res->err[4] = res->err[5] = 0.0;
        double tx, ty;
        if (c[K_FAULT_LAW] == 0.0)
            euler_torques(c, phi, theta, phid, thetad, psid, phi_d, theta_d, pr, qr, gx, gy, &g,
                          &tx, &ty);
        else
            reduced_torques(c, phi, theta, psi, bx, by, bz, pr, qr, rr, gx, gy, &g, &tx, &ty);
        allocate3(c + K_MINV3 + 12 * (mode - 1), c[K_F_MAX], thrust, tx, ty, &g, res->f);
    }
    res->eta_des3 = mode == 0 ? yaw_ref_o : eta_o[2];
    if (g.raised) return NOT_MINE;

    /* the step's tail */
    res->mode = mode_in;
    int alarm = mode_in == 0 && fault == 1.0;
    res->alarm_time = alarm ? alarm_time + dt : 0.0;
    if (mode_in != mode_before) integ[3] = integ[4] = integ[5] = 0.0;
    long lost_now = mode_in > 4 ? mode_in - 4 : mode_in;
    res->held = lost_now;
    res->given_up = given_up;
    if (lost_now == 0) {
        res->given_up = 0, res->alpha_f = 0.0;
    } else {
        double a = py_min(py_max(alpha_hat[lost_now - 1], 0.0), 1.0);
        res->alpha_f = alpha_f + a_give_up * (a - alpha_f);
        if (res->alpha_f >= c[K_GIVE_UP]) res->given_up = lost_now;
    }
    for (int i = 0; i < 6; i++) res->integ[i] = clip(integ[i] + res->err[i] * dt, lims[i]);
    for (int i = 0; i < 4; i++) {
        double cmd = res->f[i], f = motors[i];
        if (cmd > f)
            res->motors[i] = no_up ? cmd : cmd + (f - cmd) * e_up;
        else
            res->motors[i] = no_down ? cmd : cmd + (f - cmd) * e_down;
    }
    return 0;
}

/* controller_step(u, y, integ, err, motors, est, acc, rates, att_ref, mode, given_up, held,
   alpha_f, alarm_time, dt, step_constants, constants) */
PyObject *controller_step(PyObject *self, PyObject *args)
{
    PyObject *u, *y, *integ, *err, *motors, *est, *acc, *rates, *att, *per_dt, *mode_o,
        *given_up_o, *held_o;
    double alpha_f, alarm_time, dt;
    const char *cbuf;
    Py_ssize_t clen;
    if (!PyArg_ParseTuple(args, "OO!O!O!O!OOOOOOOdddOy#", &u, &PyList_Type, &y, &PyList_Type,
                          &integ, &PyList_Type, &err, &PyList_Type, &motors, &est, &acc, &rates,
                          &att, &mode_o, &given_up_o, &held_o, &alpha_f, &alarm_time, &dt,
                          &per_dt, &cbuf, &clen))
        return NULL;
    if (clen < (Py_ssize_t)(K_TABLES * sizeof(double)) || clen % sizeof(double)) {
        PyErr_SetString(PyExc_ValueError, "controller_step: not compiled.controller_constants()");
        return NULL;
    }
    double count;
    memcpy(&count, cbuf, sizeof count);
    if (count * sizeof(double) != (double)clen) {
        PyErr_SetString(PyExc_ValueError, "controller_step: not compiled.controller_constants()");
        return NULL;
    }
    double c[K_TABLES]; /* the fixed part; the gain tables are read where they are used */
    memcpy(c, cbuf, sizeof c);
    Tables tables;
    if (read_tables(cbuf, clen / (Py_ssize_t)sizeof(double), &tables)) {
        PyErr_SetString(PyExc_ValueError, "controller_step: not compiled.controller_constants()");
        return NULL;
    }
    if (PyList_Size(y) < (Py_ssize_t)c[K_OUT + 2] + 3 || PyList_Size(integ) != 6
        || PyList_Size(err) != 6 || PyList_Size(motors) != 4)
        Py_RETURN_NONE;
    long mode, given_up, held;
    int rc;
    if ((rc = small_int(mode_o, -1000, 1000, &mode))
        || (rc = small_int(given_up_o, -1000, 1000, &given_up))
        || (rc = small_int(held_o, 0, 4, &held))) {
        if (rc == FAILED) return NULL;
        Py_RETURN_NONE;
    }
    if (!isfinite(alpha_f) || !isfinite(alarm_time) || !isfinite(dt)) Py_RETURN_NONE;
    Result r;
    rc = step(c, &tables, u, y, integ, motors, est, acc, rates, att, mode, given_up, held, alpha_f,
              alarm_time, dt, per_dt, &r);
    if (rc == FAILED) return NULL;
    if (rc == NOT_MINE) Py_RETURN_NONE;
    /* the results: the lists in place, the rest returned */
    PyObject *est_new = out_pair(r.est), *rates_new = out_pair(r.rates);
    PyObject *acc_new = out_list(r.acc, 3);
    PyObject *mode_new = PyLong_FromLong(r.mode);
    if (est_new == NULL || rates_new == NULL || acc_new == NULL || mode_new == NULL) goto fail;
    Py_ssize_t o_cmd = (Py_ssize_t)c[K_OUT], o_mode = (Py_ssize_t)c[K_OUT + 1];
    Py_ssize_t o_eta = (Py_ssize_t)c[K_OUT + 2];
    if (set_floats(y, o_cmd, r.f, 4) || set_floats(y, o_eta, r.att, 2)
        || set_floats(integ, 0, r.integ, 6) || set_floats(err, 0, r.err, 6)
        || set_floats(motors, 0, r.motors, 4))
        goto fail;
    Py_INCREF(mode_new);
    PyList_SetItem(y, o_mode, mode_new);
    Py_INCREF(r.eta_des3);
    PyList_SetItem(y, o_eta + 2, r.eta_des3);
    return Py_BuildValue("(NllddNNN(dd))", mode_new, r.given_up, r.held, r.alpha_f,
                         r.alarm_time, est_new, acc_new, rates_new, r.att[0], r.att[1]);
fail:
    Py_XDECREF(est_new);
    Py_XDECREF(rates_new);
    Py_XDECREF(acc_new);
    Py_XDECREF(mode_new);
    return NULL;
}

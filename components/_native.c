/* quadfdi.components._native: compiled twins of the components' pure dynamics functions
 * (components/compiled.py says where they are used and how to switch them off).
 *
 * plant_advance is plant.py's advance (one communication step: RK4 on eq. (31), the motors'
 * first-order lag solved exactly at the stage times); detector_observe is the arithmetic of
 * detector.py's FaultDetector.step: the model thrust through the motor lag, observer 1 (eq. 33),
 * observer 2 (eq. 40) and the estimates' update (eq. 42); detector_bounds its moving windows
 * and the adaptive bounds of eqs. (38)-(39) with Flag1 and Flag2 (FaultDetector._bounds);
 * sensors_step the channel loop of sensors.py's Sensors.step, with CPython's random.gauss
 * (gauss); controller_step controller.py's Controller.step (_native_controller.c and
 * _native_fault_laws.c). Each is written out in C operation for operation: the same IEEE
 * additions and products in the same order, libm's sin, cos, exp, sqrt and pow (the ones
 * Python calls), no contraction into fused multiply-adds and no compiler's own math (built
 * with -ffp-contract=off -fno-builtin). They return the very same doubles as the Python;
 * tests/test_native.py and tests/test_native_controller.py compare the two bit for bit on
 * random inputs and on whole flights. The Python stays the reference: read the equations there.
 *
 * Built by setuptools (pyproject.toml, ext-modules) against the limited API, so the one
 * shared object loads in every CPython >= 3.8 of the platform, also inside the FMUs.
 */
#define Py_LIMITED_API 0x03080000
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

#include "_native.h"
#include "_native_rates.h"

/* the rotors' yaw reaction signs of eq. (4): rigidbody.YAW_SIGN */
static const double YAW_SIGN[4] = {-1.0, 1.0, -1.0, 1.0};

/* Python's max(a, b) and min(a, b) for floats: the first argument unless the second is
   strictly larger (smaller); a NaN first argument stays, a NaN second one is never taken */
static double py_max(double a, double b) { return b > a ? b : a; }
/* Python's x ** 2 for a float: libm's pow of |x| (CPython's float_pow takes the absolute value
   of a negative base with an integer exponent). Not x * x: glibc's pow is not correctly
   rounded, and differs from the product in the last bit for some x (1.756 * 2.0709570102703885
   is one). The build passes -fno-builtin so that the compiler does not turn pow(x, 2.0) into
   x * x, nor any other math call into its own version. */
static double py_square(double x) { return pow(x < 0.0 ? -x : x, 2.0); }
static double py_min(double a, double b) { return b < a ? b : a; }

/* the body's and the motors' constants: plant.PlantConstants as compiled.plant_constants
   flattens them */
typedef struct {
    double inv_m, jx, jy, jz, l_w, l_l, mu, drag_x, drag_y, drag_z, drag_p, drag_q, drag_r, g,
        ip_kf;
    double f_max, tau_up, tau_down;
    int lag;
    long n_substeps;
} Constants;

#define N_CONSTANTS 20

/* derivative(s, fe, h_rotor, wf, wm, c) of plant.py */
static void derivative(const double *s, const double *fe, double h_rotor, const double *wf,
                       const double *wm, const Constants *c, double *out)
{
    double phi = s[0], theta = s[1], psi = s[2];
    double phid = s[6], thetad = s[7], psid = s[8];
    double vx = s[9], vy = s[10], vz = s[11];
    double jx = c->jx, jy = c->jy, jz = c->jz;
    double f1 = fe[0], f2 = fe[1], f3 = fe[2], f4 = fe[3];
    double sp = sin(phi), cp = cos(phi);
    double st = sin(theta), ct = cos(theta);
    double ss = sin(psi), cs = cos(psi);
    double tt = st / ct;
    double w_b[3];
    body_rates_sc(sp, cp, st, ct, phid, thetad, psid, w_b);
    double pr = w_b[0], qr = w_b[1], rr = w_b[2];
    double wdx = ((f2 + f3 - f1 - f4) * c->l_w - qr * rr * (jz - jy) - qr * h_rotor
                  - c->drag_p * pr + wm[0]) / jx;
    double wdy = ((f1 + f2 - f3 - f4) * c->l_l - pr * rr * (jx - jz) + pr * h_rotor
                  - c->drag_q * qr + wm[1]) / jy;
    double wdz = ((f2 - f1 + f4 - f3) * c->mu - pr * qr * (jy - jx) - c->drag_r * rr + wm[2])
                 / jz;
    double sb = sp * wdy + cp * wdz;
    double inv_m = c->inv_m;
    double thrust = (f1 + f2 + f3 + f4) * inv_m;
    out[0] = phid;
    out[1] = thetad;
    out[2] = psid;
    out[3] = vx;
    out[4] = vy;
    out[5] = vz;
    out[6] = phid * thetad * tt + thetad * psid / ct + wdx + sb * tt;
    out[7] = -phid * psid * ct + cp * wdy - sp * wdz;
    out[8] = phid * thetad / ct + thetad * psid * tt + sb / ct;
    out[9] = -thrust * (cs * st * cp + ss * sp) + (wf[0] - c->drag_x * vx) * inv_m;
    out[10] = -thrust * (ss * st * cp - cs * sp) + (wf[1] - c->drag_y * vy) * inv_m;
    out[11] = -thrust * (ct * cp) + (wf[2] - c->drag_z * vz) * inv_m + c->g;
}

/* _stage(f0, fcmd, kexp, eff, yaw_k) of plant.py; -1 where Python's math.sqrt would raise */
static int stage(const double *f0, const double *fcmd, const double *kexp, const double *eff,
                 const double *yaw_k, double *fe, double *h)
{
    double acc = 0.0;
    for (int i = 0; i < 4; i++) {
        double fi = fcmd[i] + (f0[i] - fcmd[i]) * kexp[i];
        fe[i] = eff[i] * fi;
        if (fi < 0.0) return -1;
        acc -= yaw_k[i] * sqrt(fi);
    }
    *h = acc;
    return 0;
}

static int read_doubles(PyObject *seq, Py_ssize_t first, Py_ssize_t n, double *out,
                        const char *what)
{
    if (!PyList_Check(seq) && !PyTuple_Check(seq)) {
        PyErr_Format(PyExc_TypeError, "%s must be a list or tuple", what);
        return -1;
    }
    if (PySequence_Size(seq) < first + n) {
        PyErr_Format(PyExc_ValueError, "%s has fewer than %zd values", what, first + n);
        return -1;
    }
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *item = PySequence_GetItem(seq, first + i);
        if (item == NULL) return -1;
        double v = PyFloat_AsDouble(item);
        Py_DECREF(item);
        if (v == -1.0 && PyErr_Occurred()) return -1;
        out[i] = v;
    }
    return 0;
}

static PyObject *new_list(const double *v, Py_ssize_t n)
{
    PyObject *list = PyList_New(n);
    if (list == NULL) return NULL;
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *x = PyFloat_FromDouble(v[i]);
        if (x == NULL) {
            Py_DECREF(list);
            return NULL;
        }
        PyList_SetItem(list, i, x); /* steals x */
    }
    return list;
}

/* offsets of the plant's inputs (plant.IN): thrust_cmd[4], alpha[4], wind_force[3],
   wind_moment[3]; passed by the caller so that the layout lives in plant.py only */
static PyObject *plant_advance(PyObject *self, PyObject *args)
{
    PyObject *s_obj, *f_obj, *u_obj, *c_obj;
    double dt;
    Py_ssize_t i_cmd, i_alpha, i_wf, i_wm;
    if (!PyArg_ParseTuple(args, "OOOdO(nnnn)", &s_obj, &f_obj, &u_obj, &dt, &c_obj, &i_cmd,
                          &i_alpha, &i_wf, &i_wm))
        return NULL;
    double s[12], f[4], cmd[4], alpha[4], wf[3], wm[3], cv[N_CONSTANTS];
    if (read_doubles(s_obj, 0, 12, s, "plant_advance: s")
        || read_doubles(f_obj, 0, 4, f, "plant_advance: f")
        || read_doubles(u_obj, i_cmd, 4, cmd, "plant_advance: u")
        || read_doubles(u_obj, i_alpha, 4, alpha, "plant_advance: u")
        || read_doubles(u_obj, i_wf, 3, wf, "plant_advance: u")
        || read_doubles(u_obj, i_wm, 3, wm, "plant_advance: u")
        || read_doubles(c_obj, 0, N_CONSTANTS, cv, "plant_advance: constants"))
        return NULL;
    Constants c = {cv[0], cv[1], cv[2], cv[3], cv[4], cv[5], cv[6], cv[7], cv[8], cv[9], cv[10],
                   cv[11], cv[12], cv[13], cv[14], cv[15], cv[16], cv[17], cv[18] != 0.0,
                   (long)cv[19]};

    double fmax = c.f_max, fcmd[4], eff[4], yaw_k[4];
    for (int i = 0; i < 4; i++) {
        fcmd[i] = py_min(py_max(cmd[i], 0.0), fmax);
        eff[i] = 1.0 - py_min(py_max(alpha[i], 0.0), 1.0);
    }
    if (!c.lag)
        for (int i = 0; i < 4; i++) f[i] = fcmd[i];
    long n = c.n_substeps;
    double h = dt / (double)n;
    double hh = 0.5 * h, h6 = h / 6.0;
    for (int i = 0; i < 4; i++) yaw_k[i] = YAW_SIGN[i] * eff[i] * c.ip_kf;
    static const double ONES[4] = {1.0, 1.0, 1.0, 1.0};
    for (long step = 0; step < n; step++) {
        double k_half[4], k_full[4];
        for (int i = 0; i < 4; i++) {
            if (c.lag) {
                double tau = fcmd[i] > f[i] ? c.tau_up : c.tau_down;
                k_half[i] = tau > 0.0 ? exp(-hh / tau) : 0.0;
            } else {
                k_half[i] = 0.0;
            }
            k_full[i] = k_half[i] * k_half[i];
        }
        double fe0[4], fe1[4], fe2[4], h0, h1, h2;
        if (stage(f, fcmd, ONES, eff, yaw_k, fe0, &h0)
            || stage(f, fcmd, k_half, eff, yaw_k, fe1, &h1)
            || stage(f, fcmd, k_full, eff, yaw_k, fe2, &h2)) {
            PyErr_SetString(PyExc_ValueError, "math domain error");
            return NULL;
        }
        double k1[12], k2[12], k3[12], k4[12], x[12];
        derivative(s, fe0, h0, wf, wm, &c, k1);
        for (int j = 0; j < 12; j++) x[j] = s[j] + hh * k1[j];
        derivative(x, fe1, h1, wf, wm, &c, k2);
        for (int j = 0; j < 12; j++) x[j] = s[j] + hh * k2[j];
        derivative(x, fe1, h1, wf, wm, &c, k3);
        for (int j = 0; j < 12; j++) x[j] = s[j] + h * k3[j];
        derivative(x, fe2, h2, wf, wm, &c, k4);
        for (int j = 0; j < 12; j++) s[j] = s[j] + h6 * (k1[j] + 2.0 * (k2[j] + k3[j]) + k4[j]);
        for (int i = 0; i < 4; i++) f[i] = fcmd[i] + (f[i] - fcmd[i]) * k_full[i];
    }
    for (int i = 0; i < 4; i++) f[i] = py_min(py_max(f[i], 0.0), fmax);
    PyObject *s_new = new_list(s, 12);
    if (s_new == NULL) return NULL;
    PyObject *f_new = new_list(f, 4);
    if (f_new == NULL) {
        Py_DECREF(s_new);
        return NULL;
    }
    PyObject *pair = PyTuple_New(2);
    if (pair == NULL) {
        Py_DECREF(s_new);
        Py_DECREF(f_new);
        return NULL;
    }
    PyTuple_SetItem(pair, 0, s_new);
    PyTuple_SetItem(pair, 1, f_new);
    return pair;
}


/* ---- the fault detector's observers (detector.py: FaultDetector.step without the command
   delay and the decision) ------------------------------------------------------------------ */

/* compiled.detector_constants(): body 15, f_max, tau_up, tau_down, w_translation, rho_alpha,
   f_norm, rotor_k 4 x 3 */
#define N_DETECTOR_CONSTANTS 33
#define MAX_SPARSE 144

typedef struct {
    int n_rows;
    int row[12], count[12];
    int col[MAX_SPARSE];
    double val[MAX_SPARSE];
} Sparse;

/* a compiled.sparse_rows() table: n_rows, then per row i, count, (j, v) * count */
static int read_sparse(PyObject *obj, Sparse *m, const char *what)
{
    double buf[1 + 12 * 2 + MAX_SPARSE * 2];
    Py_ssize_t size = PySequence_Size(obj);
    if (size < 1 || size > (Py_ssize_t)(sizeof buf / sizeof buf[0])) {
        PyErr_Format(PyExc_ValueError, "%s: a table of %zd values is not allowed", what, size);
        return -1;
    }
    if (read_doubles(obj, 0, size, buf, what)) return -1;
    Py_ssize_t k = 0, used = 0;
    m->n_rows = (int)buf[k++];
    if (m->n_rows < 0 || m->n_rows > 12) goto bad;
    for (int r = 0; r < m->n_rows; r++) {
        if (k + 2 > size) goto bad;
        m->row[r] = (int)buf[k++];
        m->count[r] = (int)buf[k++];
        if (m->row[r] < 0 || m->row[r] > 11 || m->count[r] < 0
            || used + m->count[r] > MAX_SPARSE || k + 2 * m->count[r] > size)
            goto bad;
        for (int e = 0; e < m->count[r]; e++) {
            m->col[used] = (int)buf[k++];
            m->val[used] = buf[k++];
            if (m->col[used] < 0 || m->col[used] > 11) goto bad;
            used++;
        }
    }
    return 0;
bad:
    PyErr_Format(PyExc_ValueError, "%s: not a table of compiled.sparse_rows()", what);
    return -1;
}

/* detector.rates(xh, bx, w, h_rot, c): rows 7..12 of the observers' model */
static void rates(const double *xh, const double *bx, const double *w, double h_rot,
                  const Constants *c, double *out)
{
    double jx = c->jx, jy = c->jy, jz = c->jz;
    double sp = bx[0], cp = bx[1], ct = bx[2], tt = bx[3], zx = bx[4], zy = bx[5], zz = bx[6];
    double w1 = w[0], w2 = w[1], w3 = w[2], w4 = w[3];
    double a = (w2 + w3 - w1 - w4) * c->l_w / jx;
    double b = (w1 + w2 - w3 - w4) * c->l_l / jy;
    double d = (w2 - w1 + w4 - w3) * c->mu / jz;
    double sb = sp * b + cp * d;
    double inv_m = c->inv_m;
    double thrust = (w1 + w2 + w3 + w4) * inv_m;
    double phi = xh[0], theta = xh[1];
    double phid = xh[6], thetad = xh[7], psid = xh[8];
    double hsp = sin(phi), hcp = cos(phi);
    double hst = sin(theta), hct = cos(theta);
    double htt = hst / hct;
    double w_b[3];
    body_rates_sc(hsp, hcp, hst, hct, phid, thetad, psid, w_b);
    double pr = w_b[0], qr = w_b[1], rr = w_b[2];
    double e = -(qr * rr * (jz - jy) + qr * h_rot + c->drag_p * pr) / jx;
    double f = -(pr * rr * (jx - jz) - pr * h_rot + c->drag_q * qr) / jy;
    double g = -(pr * qr * (jy - jx) + c->drag_r * rr) / jz;
    double hb = hsp * f + hcp * g;
    out[0] = phid * thetad * htt + thetad * psid / hct + e + hb * htt + a + sb * tt;
    out[1] = -phid * psid * hct + hcp * f - hsp * g + cp * b - sp * d;
    out[2] = phid * thetad / hct + thetad * psid * htt + hb / hct + sb / ct;
    out[3] = -c->drag_x * xh[9] * inv_m - thrust * zx;
    out[4] = -c->drag_y * xh[10] * inv_m - thrust * zy;
    out[5] = c->g - c->drag_z * xh[11] * inv_m - thrust * zz;
}

/* FaultDetector._observe: model derivative d (12) plus L (x - xh), second order in dt */
static void observe(const double *xh, const double *x, double *d, double dt, const Sparse *L,
                    double *out)
{
    double e[12];
    for (int k = 0; k < 12; k++) e[k] = x[k] - xh[k];
    int used = 0;
    for (int r = 0; r < L->n_rows; r++) {
        int i = L->row[r];
        double acc = d[i];
        for (int n = 0; n < L->count[r]; n++, used++) acc += L->val[used] * e[L->col[used]];
        d[i] = acc;
    }
    double h2 = 0.5 * dt * dt;
    for (int k = 0; k < 6; k++) out[k] = xh[k] + dt * d[k] + h2 * d[k + 6];
    for (int k = 6; k < 12; k++) out[k] = xh[k] + dt * d[k];
}

static PyObject *detector_observe(PyObject *self, PyObject *args)
{
    PyObject *x_obj, *cmd_obj, *F_obj, *alpha_obj, *xh1_obj, *xh2_obj, *c_obj, *L_obj, *Xi_obj;
    double dt;
    if (!PyArg_ParseTuple(args, "OOOOOOdOOO", &x_obj, &cmd_obj, &F_obj, &alpha_obj, &xh1_obj,
                          &xh2_obj, &dt, &c_obj, &L_obj, &Xi_obj))
        return NULL;
    double x[12], cmds[4], F[4], alpha[4], xh1[12], xh2[12], cv[N_DETECTOR_CONSTANTS];
    Sparse L, Xi;
    if (read_doubles(x_obj, 0, 12, x, "detector_observe: x")
        || read_doubles(cmd_obj, 0, 4, cmds, "detector_observe: cmds")
        || read_doubles(F_obj, 0, 4, F, "detector_observe: F")
        || read_doubles(alpha_obj, 0, 4, alpha, "detector_observe: alpha")
        || read_doubles(xh1_obj, 0, 12, xh1, "detector_observe: xh1")
        || read_doubles(xh2_obj, 0, 12, xh2, "detector_observe: xh2")
        || read_doubles(c_obj, 0, N_DETECTOR_CONSTANTS, cv, "detector_observe: constants")
        || read_sparse(L_obj, &L, "detector_observe: L") || read_sparse(Xi_obj, &Xi,
                                                                         "detector_observe: Xi"))
        return NULL;
    Constants c = {cv[0], cv[1], cv[2], cv[3], cv[4], cv[5], cv[6], cv[7], cv[8], cv[9], cv[10],
                   cv[11], cv[12], cv[13], cv[14], cv[15], cv[16], cv[17], 1, 1};
    double w_translation = cv[18], rho_alpha = cv[19], f_norm = cv[20];
    const double *rotor_k = cv + 21;
    double fmax = c.f_max;
    /* model thrust: the commands through the motors' lag, and its mean over the step */
    double fmean[4];
    for (int i = 0; i < 4; i++) {
        double cmd = py_min(py_max(cmds[i], 0.0), fmax);
        double f0 = F[i];
        double tau = cmd > f0 ? c.tau_up : c.tau_down;
        if (tau > 0.0) {
            double k = exp(-dt / tau);
            F[i] = cmd + (f0 - cmd) * k;
            fmean[i] = cmd + (f0 - cmd) * tau / dt * (1.0 - k);
        } else {
            F[i] = cmd;
            fmean[i] = cmd;
        }
    }
    /* measured_terms(x), with body_z_axis's sines and cosines taken once (the Python takes
       them twice; libm gives the same double for the same argument) */
    double bx[7];
    {
        double sp = sin(x[0]), cp = cos(x[0]);
        double st = sin(x[1]), ct = cos(x[1]);
        double ss = sin(x[2]), cs = cos(x[2]);
        bx[0] = sp; bx[1] = cp; bx[2] = ct; bx[3] = st / ct;
        bx[4] = cs * st * cp + ss * sp;
        bx[5] = ss * st * cp - cs * sp;
        bx[6] = ct * cp;
    }
    /* spin_momentum(fmean, c) */
    double h_rot = 0.0;
    for (int i = 0; i < 4; i++) h_rot -= YAW_SIGN[i] * c.ip_kf * sqrt(py_max(fmean[i], 0.0));
    double w2[4], d1[12], d2[12];
    for (int i = 0; i < 4; i++) w2[i] = (1.0 - alpha[i]) * fmean[i];
    for (int k = 0; k < 6; k++) {
        d1[k] = xh1[6 + k];
        d2[k] = xh2[6 + k];
    }
    rates(xh1, bx, fmean, h_rot, &c, d1 + 6);
    rates(xh2, bx, w2, h_rot, &c, d2 + 6);
    /* eq. (42): the estimates' gradient through Xi x_bar, projected onto [0, 1] */
    double xbar[12], xi[12] = {0};
    for (int k = 0; k < 12; k++) xbar[k] = x[k] - xh2[k];
    int used = 0;
    for (int r = 0; r < Xi.n_rows; r++) {
        double acc = 0.0;
        for (int n = 0; n < Xi.count[r]; n++, used++) acc += Xi.val[used] * xbar[Xi.col[used]];
        xi[Xi.row[r]] = acc;
    }
    double sp = bx[0], cp = bx[1], ct = bx[2], tt = bx[3];
    double g0 = xi[6];
    double g1 = sp * tt * xi[6] + cp * xi[7] + sp / ct * xi[8];
    double g2 = cp * tt * xi[6] - sp * xi[7] + cp / ct * xi[8];
    double gv = -(bx[4] * xi[9] + bx[5] * xi[10] + bx[6] * xi[11]) * c.inv_m;
    gv *= w_translation;
    double gain = dt * rho_alpha;
    double alpha_new[4];
    for (int i = 0; i < 4; i++) {
        double grad = rotor_k[3 * i] * g0 + rotor_k[3 * i + 1] * g1 + rotor_k[3 * i + 2] * g2 + gv;
        double f = fmean[i];
        double a = alpha[i] - gain * f / (1.0 + py_square(f / f_norm)) * grad;
        alpha_new[i] = a < 0.0 ? 0.0 : (a > 1.0 ? 1.0 : a);
    }
    double r[12], xh1_new[12], xh2_new[12];
    for (int k = 0; k < 12; k++) r[k] = x[k] - xh1[k];
    observe(xh1, x, d1, dt, &L, xh1_new);
    observe(xh2, x, d2, dt, &L, xh2_new);
    PyObject *items[5] = {new_list(F, 4), new_list(r, 12), new_list(xh1_new, 12),
                          new_list(xh2_new, 12), new_list(alpha_new, 4)};
    PyObject *out = PyTuple_New(5);
    for (int i = 0; i < 5; i++) {
        if (items[i] == NULL || out == NULL) {
            for (int j = 0; j < 5; j++) Py_XDECREF(items[j]);
            Py_XDECREF(out);
            return NULL;
        }
    }
    for (int i = 0; i < 5; i++) PyTuple_SetItem(out, i, items[i]);
    return out;
}


/* ---- the detector's moving windows and bounds (detector.py: FaultDetector._decide) ---------- */

static PyObject *str_buf, *str_pos, *str_total, *str_n;

/* decision.Window.push(value): the ring buffer and running sum of a Window object, its
   attributes read and written as the Python method does; *mean = the new mean */
static int window_push(PyObject *w, PyObject *value, double v, double *mean)
{
    PyObject *buf = PyObject_GetAttr(w, str_buf);
    PyObject *pos_o = PyObject_GetAttr(w, str_pos);
    PyObject *n_o = PyObject_GetAttr(w, str_n);
    PyObject *total_o = PyObject_GetAttr(w, str_total);
    int rc = -1;
    if (buf == NULL || pos_o == NULL || n_o == NULL || total_o == NULL) goto done;
    Py_ssize_t pos = PyLong_AsSsize_t(pos_o), n = PyLong_AsSsize_t(n_o);
    double total = PyFloat_AsDouble(total_o);
    if (PyErr_Occurred()) goto done;
    if (!PyList_Check(buf) || n < 1 || pos < 0 || pos >= PyList_Size(buf)) {
        PyErr_SetString(PyExc_ValueError, "detector_bounds: not a decision.Window");
        goto done;
    }
    double old = PyFloat_AsDouble(PyList_GetItem(buf, pos));
    if (old == -1.0 && PyErr_Occurred()) goto done;
    Py_INCREF(value);
    PyList_SetItem(buf, pos, value); /* steals the reference */
    PyObject *new_pos = PyLong_FromSsize_t((pos + 1) % n);
    if (new_pos == NULL) goto done;
    int bad = PyObject_SetAttr(w, str_pos, new_pos);
    Py_DECREF(new_pos);
    if (bad) goto done;
    total += v - old;
    PyObject *new_total = PyFloat_FromDouble(total);
    if (new_total == NULL) goto done;
    bad = PyObject_SetAttr(w, str_total, new_total);
    Py_DECREF(new_total);
    if (bad) goto done;
    *mean = total / (double)n;
    rc = 0;
done:
    Py_XDECREF(buf);
    Py_XDECREF(pos_o);
    Py_XDECREF(n_o);
    Py_XDECREF(total_o);
    return rc;
}

/* the bounds of eqs. (38)-(39) for the monitored residues, Flag1 (its window over "inside")
   and Flag2 (the estimates' windows): (upper, lower, flag1, alpha_ma, flag2) */
static PyObject *detector_bounds(PyObject *self, PyObject *args)
{
    PyObject *r, *wr, *wd, *k_obj, *f1, *alpha, *wa;
    double threshold1, threshold2;
    if (!PyArg_ParseTuple(args, "O!O!O!OOdO!O!d", &PyList_Type, &r, &PyList_Type, &wr,
                          &PyList_Type, &wd, &k_obj, &f1, &threshold1, &PyList_Type, &alpha,
                          &PyList_Type, &wa, &threshold2))
        return NULL;
    Py_ssize_t n_mon = PyList_Size(wr);
    double k[12 * 7];
    if (n_mon > 12 || PyList_Size(wd) != n_mon || PyList_Size(r) < 12 || PyList_Size(alpha) < 4
        || PyList_Size(wa) < 4) {
        PyErr_SetString(PyExc_ValueError, "detector_bounds: 12 residues, up to 12 monitored "
                        "with two windows each, 4 estimates with a window each");
        return NULL;
    }
    if (read_doubles(k_obj, 0, 7 * n_mon, k, "detector_bounds: bounds")) return NULL;
    double upper[12] = {0}, lower[12] = {0};
    long inside = 1;
    for (Py_ssize_t m = 0; m < n_mon; m++) {
        const double *km = k + 7 * m;
        Py_ssize_t i = (Py_ssize_t)km[0];
        if (i < 0 || i > 11) {
            PyErr_SetString(PyExc_ValueError, "detector_bounds: a residue index beyond 12");
            return NULL;
        }
        PyObject *ri_obj = PyList_GetItem(r, i);
        double ri = PyFloat_AsDouble(ri_obj), mean, dev;
        if (ri == -1.0 && PyErr_Occurred()) return NULL;
        if (window_push(PyList_GetItem(wr, m), ri_obj, ri, &mean)) return NULL;
        double d = ri - mean;
        PyObject *d_obj = PyFloat_FromDouble(d);
        if (d_obj == NULL) return NULL;
        int bad = window_push(PyList_GetItem(wd, m), d_obj, d, &dev);
        Py_DECREF(d_obj);
        if (bad) return NULL;
        double up = upper[i] = km[1] * mean + km[2] * dev + km[5];
        double lo = lower[i] = km[3] * mean + km[4] * dev - km[6];
        if (!(lo <= ri && ri <= up)) inside = 0;
    }
    PyObject *inside_obj = PyLong_FromLong(inside);
    if (inside_obj == NULL) return NULL;
    double f1_mean, ma[4];
    int bad = window_push(f1, inside_obj, (double)inside, &f1_mean);
    Py_DECREF(inside_obj);
    if (bad) return NULL;
    for (Py_ssize_t j = 0; j < 4; j++) {
        PyObject *a_obj = PyList_GetItem(alpha, j);
        double a = PyFloat_AsDouble(a_obj);
        if (a == -1.0 && PyErr_Occurred()) return NULL;
        if (window_push(PyList_GetItem(wa, j), a_obj, a, &ma[j])) return NULL;
    }
    double top = ma[0]; /* Python's max(): the first of the largest */
    for (int j = 1; j < 4; j++)
        if (ma[j] > top) top = ma[j];
    PyObject *up_list = new_list(upper, 12), *lo_list = new_list(lower, 12);
    PyObject *ma_list = new_list(ma, 4);
    if (up_list == NULL || lo_list == NULL || ma_list == NULL) {
        Py_XDECREF(up_list);
        Py_XDECREF(lo_list);
        Py_XDECREF(ma_list);
        return NULL;
    }
    return Py_BuildValue("(NNiNi)", up_list, lo_list, f1_mean >= threshold1 ? 1 : 0, ma_list,
                         top > threshold2 ? 0 : 1);
}

/* ---- the sensors (sensors.py: Sensors.step) ------------------------------------------------ */

static PyObject *str_gauss_next, *str_random;

/* random.Random.gauss(0.0, 1.0) of CPython (Lib/random.py): Box-Muller on two random() draws,
   the second value kept in the generator's gauss_next for the next call. compiled.py checks at
   import that this gives the interpreter's own values and generator state. */
static int py_gauss(PyObject *rng, double *out)
{
    PyObject *zobj = PyObject_GetAttr(rng, str_gauss_next);
    if (zobj == NULL) return -1;
    if (PyObject_SetAttr(rng, str_gauss_next, Py_None)) {
        Py_DECREF(zobj);
        return -1;
    }
    double z;
    if (zobj == Py_None) {
        Py_DECREF(zobj);
        double r[2];
        for (int i = 0; i < 2; i++) {
            PyObject *v = PyObject_CallMethodObjArgs(rng, str_random, NULL);
            if (v == NULL) return -1;
            r[i] = PyFloat_AsDouble(v);
            Py_DECREF(v);
            if (r[i] == -1.0 && PyErr_Occurred()) return -1;
        }
        double x2pi = r[0] * 6.283185307179586; /* math.tau */
        double g2rad = sqrt(-2.0 * log(1.0 - r[1]));
        z = cos(x2pi) * g2rad;
        PyObject *next = PyFloat_FromDouble(sin(x2pi) * g2rad);
        if (next == NULL) return -1;
        int bad = PyObject_SetAttr(rng, str_gauss_next, next);
        Py_DECREF(next);
        if (bad) return -1;
    } else {
        z = PyFloat_AsDouble(zobj);
        Py_DECREF(zobj);
        if (z == -1.0 && PyErr_Occurred()) return -1;
    }
    *out = 0.0 + z * 1.0; /* mu + z * sigma */
    return 0;
}

static PyObject *gauss(PyObject *self, PyObject *rng)
{
    double z;
    if (py_gauss(rng, &z)) return NULL;
    return PyFloat_FromDouble(z);
}

static int set_float(PyObject *list, Py_ssize_t i, double v)
{
    PyObject *x = PyFloat_FromDouble(v);
    if (x == NULL) return -1;
    return PyList_SetItem(list, i, x); /* steals x */
}

/* Sensors.step after its first-step set-up: per channel the latency buffer, the bias drift
   (a first-order Gauss-Markov process) and the white noise, y, drift and the buffers changed
   in place */
static PyObject *sensors_step(PyObject *self, PyObject *args)
{
    PyObject *u, *y, *drift, *history, *rngs, *ds_obj, *a_obj, *k_obj, *sig_obj, *b_obj;
    if (!PyArg_ParseTuple(args, "OO!O!O!OOOOOO", &u, &PyList_Type, &y, &PyList_Type, &drift,
                          &PyList_Type, &history, &rngs, &ds_obj, &a_obj, &k_obj, &sig_obj,
                          &b_obj))
        return NULL;
    double ds[12], a[12], k[12], sig[12], b[12];
    if (read_doubles(ds_obj, 0, 12, ds, "sensors_step: drift_sigma")
        || read_doubles(a_obj, 0, 12, a, "sensors_step: a")
        || read_doubles(k_obj, 0, 12, k, "sensors_step: drift_k")
        || read_doubles(sig_obj, 0, 12, sig, "sensors_step: sigma")
        || read_doubles(b_obj, 0, 12, b, "sensors_step: bias"))
        return NULL;
    if (PyList_Size(y) < 12 || PyList_Size(drift) < 12 || PyList_Size(history) < 12
        || PySequence_Size(u) < 12 || PySequence_Size(rngs) < 12) {
        PyErr_SetString(PyExc_ValueError, "sensors_step: 12 channels are needed");
        return NULL;
    }
    for (Py_ssize_t c = 0; c < 12; c++) {
        PyObject *h = PyList_GetItem(history, c);
        PyObject *uc = PySequence_GetItem(u, c);
        if (h == NULL || uc == NULL || !PyList_Check(h) || PyList_Size(h) < 1) {
            Py_XDECREF(uc);
            if (!PyErr_Occurred())
                PyErr_SetString(PyExc_ValueError, "sensors_step: a latency buffer is empty");
            return NULL;
        }
        int bad = PyList_Append(h, uc) || PyList_SetSlice(h, 0, 1, NULL);
        Py_DECREF(uc);
        if (bad) return NULL;
        PyObject *rng = PySequence_GetItem(rngs, c);
        if (rng == NULL) return NULL;
        double d = PyFloat_AsDouble(PyList_GetItem(drift, c));
        if (d == -1.0 && PyErr_Occurred()) {
            Py_DECREF(rng);
            return NULL;
        }
        double z, noise = 0.0;
        if (ds[c] > 0.0) {
            if (py_gauss(rng, &z)) {
                Py_DECREF(rng);
                return NULL;
            }
            d = a[c] * d + k[c] * z;
            if (set_float(drift, c, d)) {
                Py_DECREF(rng);
                return NULL;
            }
        }
        if (sig[c] > 0.0) {
            if (py_gauss(rng, &z)) {
                Py_DECREF(rng);
                return NULL;
            }
            noise = sig[c] * z;
        }
        Py_DECREF(rng);
        double h0 = PyFloat_AsDouble(PyList_GetItem(h, 0));
        if (h0 == -1.0 && PyErr_Occurred()) return NULL;
        if (set_float(y, c, h0 + b[c] + d + noise)) return NULL;
    }
    Py_RETURN_NONE;
}

static PyMethodDef METHODS[] = {
    {"plant_advance", plant_advance, METH_VARARGS,
     "plant_advance(s, f, u, dt, constants, (i_cmd, i_alpha, i_wf, i_wm)) -> (s, f): "
     "plant.advance compiled, bit for bit the same (constants: compiled.plant_constants)."},
    {"detector_observe", detector_observe, METH_VARARGS,
     "detector_observe(x, cmds, F, alpha, xh1, xh2, dt, constants, L, Xi) -> (F, r, xh1, xh2, "
     "alpha): FaultDetector.step's observers and estimates compiled, bit for bit the same "
     "(constants: compiled.detector_constants, L and Xi: compiled.sparse_rows)."},
    {"detector_bounds", detector_bounds, METH_VARARGS,
     "detector_bounds(r, windows_r, windows_d, bounds, window_f1, threshold1, alpha, "
     "windows_a, threshold2) -> (upper, lower, flag1, alpha_ma, flag2): FaultDetector._decide's "
     "windows and bounds compiled, bit for bit the same (the Window objects changed in place; "
     "bounds: compiled.bounds_gains)."},
    {"sensors_step", sensors_step, METH_VARARGS,
     "sensors_step(u, y, drift, history, rngs, drift_sigma, a, drift_k, sigma, bias): "
     "Sensors.step's channel loop compiled, bit for bit the same (y, drift, history changed "
     "in place)."},
    {"controller_step", controller_step, METH_VARARGS,
     "controller_step(u, y, integ, err, motors, est, acc, rates, att_ref, mode, given_up, held, "
     "alpha_f, alarm_time, dt, step_constants, constants) -> (mode, given_up, held, alpha_f, "
     "alarm_time, est, acc, rates, att_ref), or None where it is not the twin's case: "
     "Controller.step compiled, bit for bit the same (y, integ, err, motors changed in place; "
     "constants: compiled.controller_constants; _native_controller.c)."},
    {"gauss", gauss, METH_O,
     "gauss(rng) -> rng.gauss(0.0, 1.0), CPython's algorithm in C on rng's own random()."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef MODULE = {PyModuleDef_HEAD_INIT, "_native",
                                    "Compiled twins of the components' pure dynamics functions.",
                                    -1, METHODS};

PyMODINIT_FUNC PyInit__native(void)
{
    str_gauss_next = PyUnicode_InternFromString("gauss_next");
    str_random = PyUnicode_InternFromString("random");
    str_buf = PyUnicode_InternFromString("buf");
    str_pos = PyUnicode_InternFromString("pos");
    str_total = PyUnicode_InternFromString("total");
    str_n = PyUnicode_InternFromString("n");
    if (str_gauss_next == NULL || str_random == NULL || str_buf == NULL || str_pos == NULL
        || str_total == NULL || str_n == NULL)
        return NULL;
    if (controller_init()) return NULL;
    return PyModule_Create(&MODULE);
}

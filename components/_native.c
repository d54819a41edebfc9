/* quadfdi.components._native: compiled twins of pure dynamics functions.
 *
 * plant_advance is components/plant.py's advance (one communication step: RK4 on eq. (31),
 * the motors' first-order lag solved exactly at the stage times) written out in C, operation
 * for operation: the same IEEE additions and products in the same order, libm's sin, cos, exp
 * and sqrt (the ones Python's math module calls), no contraction into fused multiply-adds
 * (built with -ffp-contract=off). It returns the very same doubles as the Python function;
 * tests/test_native.py compares the two bit for bit on random states and on whole flights.
 * The Python stays the reference: read the equations there. Without a C compiler this module
 * is not built and the components run their Python (plant.py, ``NATIVE``).
 *
 * Built by setuptools (pyproject.toml, ext-modules) against the limited API, so the one
 * shared object loads in every CPython >= 3.8 of the platform, also inside the FMUs.
 */
#define Py_LIMITED_API 0x03080000
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>

/* the rotors' yaw reaction signs of eq. (4): rigidbody.YAW_SIGN */
static const double YAW_SIGN[4] = {-1.0, 1.0, -1.0, 1.0};

/* Python's max(a, b) and min(a, b) for floats: the first argument unless the second is
   strictly larger (smaller); a NaN first argument stays, a NaN second one is never taken */
static double py_max(double a, double b) { return b > a ? b : a; }
static double py_min(double a, double b) { return b < a ? b : a; }

/* the body's and the motors' constants, plant.PlantConstants flattened (Plant._native) */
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
    double pr = phid - st * psid;
    double qr = cp * thetad + sp * ct * psid;
    double rr = -sp * thetad + cp * ct * psid;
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
        PyErr_Format(PyExc_TypeError, "plant_advance: %s must be a list or tuple", what);
        return -1;
    }
    if (PySequence_Size(seq) < first + n) {
        PyErr_Format(PyExc_ValueError, "plant_advance: %s has fewer than %zd values", what,
                     first + n);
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
    if (read_doubles(s_obj, 0, 12, s, "s") || read_doubles(f_obj, 0, 4, f, "f")
        || read_doubles(u_obj, i_cmd, 4, cmd, "u") || read_doubles(u_obj, i_alpha, 4, alpha, "u")
        || read_doubles(u_obj, i_wf, 3, wf, "u") || read_doubles(u_obj, i_wm, 3, wm, "u")
        || read_doubles(c_obj, 0, N_CONSTANTS, cv, "constants"))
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
        if (stage(f, fcmd, ONES, eff, yaw_k, fe0, &h0) || stage(f, fcmd, k_half, eff, yaw_k, fe1, &h1)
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

static PyMethodDef METHODS[] = {
    {"plant_advance", plant_advance, METH_VARARGS,
     "plant_advance(s, f, u, dt, constants, (i_cmd, i_alpha, i_wf, i_wm)) -> (s, f): "
     "plant.advance compiled, bit for bit the same (constants: Plant._native)."},
    {NULL, NULL, 0, NULL}};

static struct PyModuleDef MODULE = {PyModuleDef_HEAD_INIT, "_native",
                                    "Compiled twins of the components' pure dynamics functions.",
                                    -1, METHODS};

PyMODINIT_FUNC PyInit__native(void) { return PyModule_Create(&MODULE); }

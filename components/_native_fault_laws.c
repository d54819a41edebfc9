/* quadfdi.components._native: the controller twin's fault laws (fault_laws.py's
 * two_rotor_collective, two_rotor_torques with axis_in_body, interp_row and predict,
 * euler_torques and reduced_torques, and allocation.py's allocate3, allocate_a and allocate2),
 * for controller_step (_native_controller.c).
 *
 * The same conventions: the same IEEE operations in the same order as the Python, libm's sin
 * and cos as Python's math module calls them; predict's complex numbers as CPython's complex
 * type computes them (Objects/complexobject.c: _Py_c_sum, _Py_c_diff, _Py_c_prod and
 * _Py_c_quot, a float operand taken as the complex (x, 0.0)). The Python is the reference.
 */
#define Py_LIMITED_API 0x03080000
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

#include "_native_fault_laws.h"

static double at(const char *data, Py_ssize_t i)
{
    double v;
    memcpy(&v, data + i * (Py_ssize_t)sizeof v, sizeof v);
    return v;
}

/* the four gain tables after the fixed constants; -1 where they do not fill the rest */
int read_tables(const char *data, Py_ssize_t n_doubles, Tables *t)
{
    Py_ssize_t k = K_TABLES;
    t->data = data;
    for (int j = 0; j < 4; j++) {
        if (k + 2 > n_doubles) return -1;
        double rows = at(data, k), cols = at(data, k + 1);
        if (!(rows >= 1.0 && rows <= 10000.0 && cols >= 13.0 - 6.0 * (j < 2) && cols <= 13.0))
            return -1;
        t->rows[j] = (Py_ssize_t)rows, t->cols[j] = (Py_ssize_t)cols, t->offset[j] = k + 2;
        k += 2 + t->rows[j] * t->cols[j];
    }
    return k == n_doubles ? 0 : -1;
}

/* fault_laws.interp_row(table j, r): the row interpolated at r, held at the ends */
static void interp_row(const Tables *t, int j, double r, double *row)
{
    Py_ssize_t n = t->rows[j], m = t->cols[j], base = t->offset[j];
#define CELL(i, col) at(t->data, base + (i) * m + (col))
    if (r <= CELL(0, 0) || r >= CELL(n - 1, 0)) {
        Py_ssize_t i = r <= CELL(0, 0) ? 0 : n - 1;
        for (Py_ssize_t col = 0; col < m; col++) row[col] = CELL(i, col);
        return;
    }
    Py_ssize_t lo = 0, hi = n - 1;
    while (hi - lo > 1) {
        Py_ssize_t mid = (lo + hi) / 2;
        if (CELL(mid, 0) <= r)
            lo = mid;
        else
            hi = mid;
    }
    double w = (r - CELL(lo, 0)) / (CELL(hi, 0) - CELL(lo, 0));
    for (Py_ssize_t col = 0; col < m; col++) {
        double x = CELL(lo, col), y = CELL(hi, col);
        row[col] = x + w * (y - x);
    }
#undef CELL
}

/* ---- CPython's complex arithmetic --------------------------------------------------------- */
typedef struct {
    double re, im;
} Cx;

static Cx cx(double re, double im) { return (Cx){re, im}; }
static Cx c_sum(Cx a, Cx b) { return cx(a.re + b.re, a.im + b.im); }
static Cx c_diff(Cx a, Cx b) { return cx(a.re - b.re, a.im - b.im); }
static Cx c_prod(Cx a, Cx b) { return cx(a.re * b.re - a.im * b.im, a.re * b.im + a.im * b.re); }
static Cx c_quot(Cx a, Cx b, Guard *g)
{
    double abs_br = b.re < 0 ? -b.re : b.re, abs_bi = b.im < 0 ? -b.im : b.im;
    if (abs_br >= abs_bi) {
        if (abs_br == 0.0) {
            g->raised = 1; /* ZeroDivisionError */
            return cx(0.0, 0.0);
        }
        double ratio = b.im / b.re, denom = b.re + b.im * ratio;
        return cx((a.re + a.im * ratio) / denom, (a.im - a.re * ratio) / denom);
    }
    if (abs_bi >= abs_br) {
        double ratio = b.re / b.im, denom = b.re * ratio + b.im;
        return cx((a.re * ratio + a.im) / denom, (a.im * ratio - a.re) / denom);
    }
    return cx(Py_NAN, Py_NAN);
}

/* fault_laws.predict */
static void predict(double *na, double *nb, double *wa, double *wb, double t_a, double t_b,
                    double r, double h, double jx, double jy, double jz, double tau, Guard *g)
{
    double jt = 0.5 * (jx + jy);
    double th = dv(g, (jz - jt) * r + h, jt) * tau;
    Cx rot = cx(M_COS(g, th), M_SIN(g, th));
    Cx w0 = cx(*wa, *wb);
    Cx tq = c_prod(cx(t_a, t_b), cx(dv(g, tau, jt), 0.0));
    Cx w1 = c_sum(c_prod(rot, w0), fabs(th) < 1e-9 ? tq
                  : c_prod(c_quot(c_diff(rot, cx(1.0, 0.0)), cx(0.0, th), g), tq));
    double ph = -r * tau;
    Cx spin = cx(M_COS(g, ph), M_SIN(g, ph));
    Cx kern = fabs(ph) < 1e-9 ? cx(tau, 0.0) : c_quot(c_diff(cx(1.0, 0.0), spin), cx(0.0, r), g);
    /* 1j * 0.5 (folded by Python's compiler with the same product) */
    Cx half_i = c_prod(cx(0.0, 1.0), cx(0.5, 0.0));
    Cx m1 = c_sum(c_prod(spin, cx(*na, *nb)), c_prod(c_prod(half_i, c_sum(w0, w1)), kern));
    *na = m1.re, *nb = m1.im, *wa = w1.re, *wb = w1.im;
}

/* fault_laws.axis_in_body */
static void axis_in_body(double phi, double theta, double psi, double bx, double by, double bz,
                         Guard *g, double *n)
{
    double sp = M_SIN(g, phi), cp = M_COS(g, phi);
    double st = M_SIN(g, theta), ct = M_COS(g, theta);
    double ss = M_SIN(g, psi), cs = M_COS(g, psi);
    n[0] = cs * ct * bx + ss * ct * by - st * bz;
    n[1] = (cs * st * sp - ss * cp) * bx + (ss * st * sp + cs * cp) * by + ct * sp * bz;
    n[2] = (cs * st * cp + ss * sp) * bx + (ss * st * cp - cs * sp) * by + ct * cp * bz;
}

/* fault_laws.two_rotor_torques: u_b, and u_a (degraded; else 0) */
void two_rotor_torques(const double *c, const Tables *t, double dt, long mode, double phi,
                       double theta, double psi, double bx, double by, double bz, double pr,
                       double qr, double rr, double b1, double b2, double t_b, double t_a,
                       int degraded, double h_rot, Guard *g, double *u_b, double *u_a)
{
    double n[3];
    axis_in_body(phi, theta, psi, bx, by, bz, g, n);
    double nx = n[0], ny = n[1];
    double na = b2 * nx - b1 * ny, nb = b1 * nx + b2 * ny;
    double wa = b2 * pr - b1 * qr, wb = b1 * pr + b2 * qr;
    if (c[K_LATENCY_COMP] > 0 && dt > 0.0)
        predict(&na, &nb, &wa, &wb, t_a, t_b, rr, h_rot, c[K_JX], c[K_JY], c[K_JZ],
                c[K_LATENCY_COMP] * dt, g);
    static const double YAW_SIGN[4] = {-1.0, 1.0, -1.0, 1.0};
    double k[13];
    interp_row(t, (degraded ? 2 : 0) + (YAW_SIGN[mode - 1] == 1.0 ? 0 : 1), rr, k);
    *u_b = -(k[1] * na + k[2] * nb + k[3] * wa + k[4] * wb + k[5] * t_b + k[6] * t_a);
    *u_a = degraded
               ? -(k[7] * na + k[8] * nb + k[9] * wa + k[10] * wb + k[11] * t_b + k[12] * t_a)
               : 0.0;
}

/* fault_laws.two_rotor_collective */
double two_rotor_collective(const double *c, double fx, double fy, double fz, double zx,
                            double zy, double zz, double projected, Guard *g)
{
    double wv = c[K_FAULT_VERTICAL_WEIGHT];
    if (wv > 0.0)
        return py_max(0.0, dv(g, -(fx * zx + fy * zy + wv * fz * zz),
                              zx * zx + zy * zy + wv * zz * zz));
    return py_max(projected, zz >= 0.5 ? dv(g, -fz, zz) : -fz * py_max(zz, 0.0) * 4.0);
}

/* fault_laws.reduced_torques */
void reduced_torques(const double *c, double phi, double theta, double psi, double bx,
                     double by, double bz, double pr, double qr, double rr, double gx,
                     double gy, Guard *g, double *tx, double *ty)
{
    double n[3];
    axis_in_body(phi, theta, psi, bx, by, bz, g, n);
    double nx = n[0], ny = n[1], nz = py_max(n[2], 0.2);
    double lam = c[K_LAMBDA_RED];
    double p_d = dv(g, nx * rr - lam * ny, nz);
    double q_d = dv(g, ny * rr + lam * nx, nz);
    double nxd = ny * rr - nz * qr;
    double nyd = nz * pr - nx * rr;
    double pd_dot = dv(g, nxd * rr - lam * nyd, nz);
    double qd_dot = dv(g, nyd * rr + lam * nxd, nz);
    double s1 = pr - p_d;
    double s2 = qr - q_d;
    double wdx = pd_dot - lam * s1 - c[K_RHO_RED] * sig(g, s1, c[K_EPS_RED]);
    double wdy = qd_dot - lam * s2 - c[K_RHO_RED] * sig(g, s2, c[K_EPS_RED]);
    *tx = c[K_JX] * wdx + gx + c[K_DRAG_P] * pr;
    *ty = c[K_JY] * wdy + gy + c[K_DRAG_Q] * qr;
}

/* fault_laws.euler_torques */
void euler_torques(const double *c, double phi, double theta, double phid, double thetad,
                   double psid, double phi_d, double theta_d, double pr, double qr, double gx,
                   double gy, Guard *g, double *tx, double *ty)
{
    double la = c[K_LAMBDA_ATT], ra = c[K_RHO_ATT], ea = c[K_EPS_ATT];
    double e1 = phi - phi_d, e2 = theta - theta_d;
    double d1 = psid * theta_d, d2 = -psid * phi_d;
    double ed1 = phid - d1, ed2 = thetad - d2;
    double s1 = ed1 + la * e1;
    double s2 = ed2 + la * e2;
    double a1 = -psid * psid * phi_d - la * ed1 - ra * sig(g, s1, ea);
    double a2 = -psid * psid * theta_d - la * ed2 - ra * sig(g, s2, ea);
    /* hdot_omega(phi, theta, phid, thetad, psid): its first two rows */
    double ct = M_COS(g, theta), tt = M_TAN(g, theta);
    double h1 = phid * thetad * tt + dv(g, thetad * psid, ct);
    double h2 = -phid * psid * ct;
    double wd[3];
    body_rates(g, phi, theta, a1 - h1, a2 - h2, 0.0, wd);
    *tx = c[K_JX] * wd[0] + gx + c[K_DRAG_P] * pr;
    *ty = c[K_JY] * wd[1] + gy + c[K_DRAG_Q] * qr;
}

/* allocation.allocate3, keep_mi: the three kept rotors and their 3 x 3 inverse */
void allocate3(const double *keep_mi, double fmax, double thrust, double tx, double ty,
               Guard *g, double *f)
{
    const double *mi = keep_mi + 3;
    for (int r = 0; r < 3; r++) {
        const double *row = mi + 3 * r;
        if (fabs(row[0]) < 1e-12) {
            double c1 = row[1], c2 = row[2];
            double b = c1 * tx + c2 * ty;
            double target = py_min(py_max(b, 0.0), fmax);
            if (target != b) {
                double k = dv(g, target - b, c1 * c1 + c2 * c2);
                tx = tx + k * c1, ty = ty + k * c2;
            }
        }
    }
    double k = 1.0, t_ok = thrust;
    for (int n = 0; n < 12; n++) {
        double lo = -Py_HUGE_VAL, hi = Py_HUGE_VAL;
        for (int r = 0; r < 3; r++) {
            const double *row = mi + 3 * r;
            double ai = row[0];
            if (fabs(ai) < 1e-12) continue;
            double bi = k * (row[1] * tx + row[2] * ty);
            lo = py_max(lo, dv(g, -bi, ai));
            hi = py_min(hi, dv(g, fmax - bi, ai));
        }
        if (lo <= hi) {
            t_ok = py_min(py_max(thrust, lo), hi);
            break;
        }
        k *= 0.7;
    }
    f[0] = f[1] = f[2] = f[3] = 0.0;
    for (int r = 0; r < 3; r++) {
        const double *row = mi + 3 * r;
        f[(int)keep_mi[r]] = py_min(py_max(row[0] * t_ok + k * (row[1] * tx + row[2] * ty), 0.0),
                                    fmax);
    }
}

/* allocation.allocate_a */
void allocate_a(double fmax, double need, double eff, double *fo, double *fl)
{
    *fo = need > 0.0 ? py_min(need, fmax) : 0.0;
    *fl = need < 0.0 ? py_min(-need, eff * fmax) : 0.0;
}

/* allocation.allocate2 */
void allocate2(double fmax, double thrust, double diff, double *f1, double *f2)
{
    double d = diff < -fmax ? -fmax : (diff > fmax ? fmax : diff);
    double ad = fabs(d);
    double t = thrust < ad ? ad : (thrust > 2.0 * fmax - ad ? 2.0 * fmax - ad : thrust);
    *f1 = 0.5 * (t + d), *f2 = 0.5 * (t - d);
}

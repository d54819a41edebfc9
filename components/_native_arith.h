/* quadfdi.components._native: what the controller's twin (_native_controller.c) and its fault
 * laws (_native_fault_laws.c) share: the layout of compiled.controller_constants(), Python's
 * arithmetic where it is not the C operator, and the flag for "Python would have raised".
 * The fault laws' own functions are declared in _native_fault_laws.h. */
#ifndef QUADFDI_NATIVE_ARITH_H
#define QUADFDI_NATIVE_ARITH_H

#include <Python.h>
#include <math.h>

#include "_native_rates.h"

/* ---- the constants: compiled.controller_constants() as native doubles --------------------- */
enum {
    K_COUNT, K_MASS, K_G, K_DRAG_X, K_DRAG_Y, K_DRAG_Z, K_DRAG_P, K_DRAG_Q, K_DRAG_R, K_JX, K_JY,
    K_JZ, K_I_ROTOR, K_K_F, K_F_MAX, K_LAMBDA_XY, K_LAMBDA_Z, K_RHO_XY, K_RHO_Z, K_EPS_XY,
    K_EPS_Z, K_KI_XY, K_KI_Z, K_INT_MAX_POS, K_LAMBDA_XY_FAULT, K_RHO_XY_FAULT, K_KI_XY_FAULT,
    K_FAULT_GAIN_SPIN, K_FAULT_GAIN_FADE, K_TILT_MAX, K_TILT_MAX_FAULT, K_TILT_RATE_MAX,
    K_LAMBDA_ATT, K_LAMBDA_YAW, K_KI_ATT, K_KI_YAW, K_INT_MAX_ATT, K_RHO_ATT, K_RHO_YAW,
    K_EPS_ATT, K_EPS_YAW, K_FAULT_LAW, K_RECOVER, K_GIVE_UP, K_FAULT_VERTICAL_WEIGHT,
    K_ALARM_YAW_RELEASE, K_ALARM_LOWERING, K_PROBE_THRUST, K_LATENCY_COMP, K_LAMBDA_RED,
    K_RHO_RED, K_EPS_RED,
    K_MINV,                 /* 4 x 4, rows: rotors */
    K_PAIRS = K_MINV + 16,  /* per lost rotor: p1, p2, o, b_x, b_y, arm, arm_o */
    K_IN = K_PAIRS + 28,    /* eta, pos, eta_dot, vel, pos_ref, vel_ref, acc_ref, yaw_ref,
                               fault, rotor, alpha_hat */
    K_OUT = K_IN + 11,      /* thrust_cmd, mode, eta_des */
    K_MINV3 = K_OUT + 3,    /* per lost rotor: the three kept, their 3 x 3 inverse */
    K_TABLES = K_MINV3 + 48 /* GAINS[1], GAINS[-1], DEGRADED[1], DEGRADED[-1]: rows, columns,
                               the rows */
};
enum { I_ETA, I_POS, I_ETA_DOT, I_VEL, I_POS_REF, I_VEL_REF, I_ACC_REF, I_YAW_REF, I_FAULT,
       I_ROTOR, I_ALPHA_HAT };

/* ---- Python's arithmetic where it is not the C operator ----------------------------------- */
static inline double py_max(double a, double b) { return b > a ? b : a; }
static inline double py_min(double a, double b) { return b < a ? b : a; }
/* controller._clip */
static inline double clip(double v, double lim) { return v < -lim ? -lim : (v > lim ? lim : v); }

/* the twin's flag for "Python would have raised here" */
typedef struct {
    int raised;
} Guard;

static inline double dv(Guard *g, double a, double b)
{
    if (b == 0.0) g->raised = 1; /* ZeroDivisionError */
    return a / b;
}
/* math.sin, cos, tan, asin, sqrt: ValueError where libm gives a NaN of a number, or an
   infinity of a finite one (CPython's math_1) */
static inline double checked(Guard *g, double x, double r)
{
    if ((isnan(r) && !isnan(x)) || (isinf(r) && isfinite(x))) g->raised = 1;
    return r;
}
#define M_SIN(g, x) checked(g, x, sin(x))
#define M_COS(g, x) checked(g, x, cos(x))
#define M_TAN(g, x) checked(g, x, tan(x))
#define M_ASIN(g, x) checked(g, x, asin(x))
#define M_SQRT(g, x) checked(g, x, sqrt(x))

/* math.atan2: CPython's m_atan2 (its own NaN and infinities, then libm's atan2) */
static inline double m_atan2(double y, double x)
{
    const double pi = 3.141592653589793;
    if (isnan(x) || isnan(y)) return Py_NAN;
    if (isinf(y)) {
        if (isinf(x)) return copysign(copysign(1.0, x) == 1.0 ? 0.25 * pi : 0.75 * pi, y);
        return copysign(0.5 * pi, y);
    }
    if (isinf(x) || y == 0.0) return copysign(copysign(1.0, x) == 1.0 ? 0.0 : pi, y);
    return atan2(y, x);
}

/* controller._wrap: (a + pi) % (2 pi) - pi with CPython's float_rem */
static inline double wrap(double a)
{
    const double pi = 3.141592653589793, two_pi = 2.0 * 3.141592653589793;
    double x = a + pi, mod = fmod(x, two_pi);
    if (mod != 0.0 || isnan(mod)) {
        if ((two_pi < 0.0) != (mod < 0.0)) mod += two_pi;
    } else {
        mod = copysign(0.0, two_pi);
    }
    return mod - pi;
}

/* fault_laws.sig */
static inline double sig(Guard *g, double s, double eps) { return dv(g, s, fabs(s) + eps); }

/* rigidbody.body_rates */
static inline void body_rates(Guard *g, double phi, double theta, double phid, double thetad,
                       double psid, double *out)
{
    double sp = M_SIN(g, phi), cp = M_COS(g, phi);
    double st = M_SIN(g, theta), ct = M_COS(g, theta);
    body_rates_sc(sp, cp, st, ct, phid, thetad, psid, out);
}

#endif

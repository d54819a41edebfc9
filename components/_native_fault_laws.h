/* quadfdi.components._native: the controller twin's fault laws and allocations
 * (_native_fault_laws.c), for controller_step (_native_controller.c). */
#ifndef QUADFDI_NATIVE_FAULT_LAWS_H
#define QUADFDI_NATIVE_FAULT_LAWS_H

#include "_native_arith.h"

/* ---- the fault laws (_native_fault_laws.c) ------------------------------------------------ */

/* the gain tables after the fixed constants: GAINS[1], GAINS[-1], DEGRADED[1], DEGRADED[-1],
   each its rows, its columns and the rows (native doubles, read with memcpy) */
typedef struct {
    const char *data;
    Py_ssize_t offset[4], rows[4], cols[4];
} Tables;

int read_tables(const char *data, Py_ssize_t n_doubles, Tables *t);
double two_rotor_collective(const double *c, double fx, double fy, double fz, double zx,
                            double zy, double zz, double projected, Guard *g);
void two_rotor_torques(const double *c, const Tables *t, double dt, long mode, double phi,
                       double theta, double psi, double bx, double by, double bz, double pr,
                       double qr, double rr, double b1, double b2, double t_b, double t_a,
                       int degraded, double h_rot, Guard *g, double *u_b, double *u_a);
void euler_torques(const double *c, double phi, double theta, double phid, double thetad,
                   double psid, double phi_d, double theta_d, double pr, double qr, double gx,
                   double gy, Guard *g, double *tx, double *ty);
void reduced_torques(const double *c, double phi, double theta, double psi, double bx,
                     double by, double bz, double pr, double qr, double rr, double gx,
                     double gy, Guard *g, double *tx, double *ty);
void allocate3(const double *keep_mi, double fmax, double thrust, double tx, double ty,
               Guard *g, double *f);
void allocate_a(double fmax, double need, double eff, double *fo, double *fl);
void allocate2(double fmax, double thrust, double diff, double *f1, double *f2);

#endif

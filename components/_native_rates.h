/* quadfdi.components._native: the body rates of eq. (5)'s inverse, written once for the
 * plant's derivative and the detector's rates (_native.c) and the controller
 * (_native_arith.h). A header of its own, so that the controller's shared arithmetic does not
 * include the module's main header (_native.h, which declares the controller's entry points). */
#ifndef QUADFDI_NATIVE_RATES_H
#define QUADFDI_NATIVE_RATES_H

/* rigidbody.body_rates (the inverse of eq. 5) from the sines and cosines of roll and pitch,
   written once for the plant's derivative, the detector's rates and the controller */
static inline void body_rates_sc(double sp, double cp, double st, double ct, double phid,
                                 double thetad, double psid, double *out)
{
    out[0] = phid - st * psid;
    out[1] = cp * thetad + sp * ct * psid;
    out[2] = -sp * thetad + cp * ct * psid;
}

#endif

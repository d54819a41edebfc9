/* quadfdi.components._native: what one source file of the module gives the others. */
#ifndef QUADFDI_NATIVE_H
#define QUADFDI_NATIVE_H

#include <Python.h>

/* rigidbody.body_rates (the inverse of eq. 5) from the sines and cosines of roll and pitch,
   written once for the plant's derivative, the detector's rates and the controller */
static inline void body_rates_sc(double sp, double cp, double st, double ct, double phid,
                                 double thetad, double psid, double *out)
{
    out[0] = phid - st * psid;
    out[1] = cp * thetad + sp * ct * psid;
    out[2] = -sp * thetad + cp * ct * psid;
}

/* _native_controller.c: Controller.step compiled (controller_init at the module's import) */
int controller_init(void);
PyObject *controller_step(PyObject *self, PyObject *args);

#endif

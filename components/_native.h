/* quadfdi.components._native: what one source file of the module gives the others. */
#ifndef QUADFDI_NATIVE_H
#define QUADFDI_NATIVE_H

#include <Python.h>

/* _native_controller.c: Controller.step compiled (controller_init at the module's import) */
int controller_init(void);
PyObject *controller_step(PyObject *self, PyObject *args);

#endif

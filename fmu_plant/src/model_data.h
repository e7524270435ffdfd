/* The HovercraftPlant's instance data behind the FMI wrappers (model.h): its variables by value
 * reference, its friction modes and its state, all plain numbers. */
#ifndef ACV_MODEL_DATA_H
#define ACV_MODEL_DATA_H

#include "variables.h"

#define MODEL_STATE_MAGIC "ACVPLNT" /* the serialized state's first 8 bytes (with the NUL) */

/* Everything that makes up the instance's state, as plain numbers: copied by get/set FMU state
 * and written byte for byte by serialization (no pointers, so a restored copy is always valid). */
typedef struct {
    double v[VR_COUNT];   /* every variable by value reference; Booleans as 0.0 / 1.0 */
    int mode[3];          /* friction modes of u, v, r: sign of the motion, 0 = at rest */
    int outputs_valid;    /* derived outputs (x_dot ... r_dot, z_*) match states and inputs */
    int state;            /* a ModelState */
} ModelData;

/* Eq. (3): state derivative for the states s = (x, y, theta, u, v, r) with the friction modes
 * held, parameters and inputs taken from v (indexed by value reference). */
void model_derivatives(const double *v, const int mode[3], const double s[NUM_STATES], double ds[NUM_STATES]);

#endif

/* The controller FMU's instance data behind the FMI wrappers (fmu_plant/src/model.h): the
 * sliding-mode controller of native/sliding_mode.c (eqs. (4)-(21)) with its reference, its inputs
 * and outputs, all plain numbers. config.h, written by controller_runtime/export/controller_fmu.py
 * for one scenario, names the law, the allocation, the reference and every parameter. */
#ifndef ACV_MODEL_DATA_H
#define ACV_MODEL_DATA_H

#include <stdint.h>

#include "acv_native.h"

#define MODEL_STATE_MAGIC "ACVCTRL" /* the serialized state's first 8 bytes (with the NUL) */
#define NUM_STATES 0                /* co-simulation only: no continuous states */
#define NUM_EVENT_INDICATORS 0

/* Value references of the variables every controller FMU has; its parameters follow. */
enum {
    VR_time = 0,
    VR_x, VR_y, VR_theta, VR_u, VR_v, VR_r,             /* inputs: the plant's state, eq. (3) */
    VR_T, VR_delta, VR_s1, VR_s2, VR_x_d, VR_y_d,        /* outputs */
    VR_FIRST_PARAMETER
};
#define NUM_INPUTS 6
#define NUM_OUTPUTS 6

typedef struct {
    acv_smc smc;            /* gains, nominal model, period and the integrals of eq. (12) */
    acv_ref ref;            /* the reference's parameters */
    double max_thrust;      /* a command above this ends the run: the scenario's divergence limit */
    double time;            /* the end of the last step (the importer's communication point) */
    double start_time;      /* the reference is sampled at start_time + ticks * period */
    double inputs[NUM_INPUTS];
    double outputs[NUM_OUTPUTS];
    double next_i1, next_i2; /* the integrals after the tick whose outputs are shown */
    int64_t ticks;          /* control ticks taken */
    int32_t outputs_valid;  /* outputs and next_i* match the inputs, the parameters and the tick */
    int32_t state;          /* a ModelState */
} ModelData;

#endif

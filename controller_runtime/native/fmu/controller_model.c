/* The controller FMU's model logic behind fmu_plant/src/model.h: one control tick of
 * native/sliding_mode.c (guidance (4)-(9), surfaces (12), equivalent control (17)-(18), reaching
 * terms (19)-(21), allocation) per control period, on the inputs the importer set.
 *
 * The outputs depend on the inputs directly: they are computed when read after an input or a
 * parameter changed, from a copy of the controller, so reading them twice changes nothing. doStep
 * takes that tick (its integrals become the controller's) and, for a step of n periods, n - 1 more
 * on the same inputs. The reference is sampled at start_time + ticks * period, never at an
 * accumulated time. Co-simulation only. */
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "model.h"

enum { RULE_ANY, RULE_POSITIVE, RULE_NON_NEGATIVE, RULE_ABOVE_ONE, RULE_HALF_TO_ONE, RULE_ZERO_TO_ONE };

typedef struct {
    unsigned int vr;
    const char *name;
    size_t offset; /* of its double in ModelData */
    double start;
    int rule;
    int tunable; /* settable between steps; else only before initialization ends */
    const char *unit;
} Parameter;

static const Parameter PARAMETERS[] = {
#define ACV_PARAMETER(vr, name, member, start, rule, tunable, unit) {vr, name, offsetof(ModelData, member), start, rule, tunable, unit},
    CONTROLLER_PARAMETERS(ACV_PARAMETER)
#undef ACV_PARAMETER
};
#define NUM_PARAMETERS (sizeof PARAMETERS / sizeof PARAMETERS[0])
#define VR_COUNT (VR_FIRST_PARAMETER + NUM_PARAMETERS)

static const char *const IO_NAMES[VR_FIRST_PARAMETER] = {"time", "x", "y", "theta", "u", "v", "r",
                                                         "T", "delta", "s1", "s2", "x_d", "y_d"};

static double *field(ModelData *d, const Parameter *p) { return (double *)(void *)((char *)d + p->offset); }
static double value_of(const ModelData *d, const Parameter *p) {
    return *(const double *)(const void *)((const char *)d + p->offset);
}

static const Parameter *parameter(unsigned int vr) {
    return vr >= VR_FIRST_PARAMETER && vr < VR_COUNT ? &PARAMETERS[vr - VR_FIRST_PARAMETER] : NULL;
}

void model_reset(ModelInstance *M) {
    size_t i;
    memset(&M->d, 0, sizeof M->d);
    M->d.smc.law = CONTROLLER_LAW;
    M->d.smc.allocation = CONTROLLER_ALLOCATION;
    M->d.smc.force_reaching = CONTROLLER_FORCE_REACHING;
    M->d.smc.sigmoid_switching = CONTROLLER_SIGMOID_SWITCHING;
    M->d.smc.limits_enabled = CONTROLLER_LIMITS;
    M->d.ref.type = CONTROLLER_REFERENCE;
    for (i = 0; i < NUM_PARAMETERS; i++) *field(&M->d, &PARAMETERS[i]) = PARAMETERS[i].start;
    M->d.state = STATE_INSTANTIATED;
}

/* The rule a parameter's value breaks (NULL: none). */
static const char *rule_broken(int rule, double value) {
    if (!isfinite(value)) return "finite";
    switch (rule) {
        case RULE_POSITIVE: return value > 0.0 ? NULL : "> 0";
        case RULE_NON_NEGATIVE: return value >= 0.0 ? NULL : ">= 0";
        case RULE_ABOVE_ONE: return value > 1.0 ? NULL : "> 1";
        case RULE_HALF_TO_ONE: return value > 0.5 && value < 1.0 ? NULL : "in (0.5, 1)";
        case RULE_ZERO_TO_ONE: return value > 0.0 && value < 1.0 ? NULL : "in (0, 1)";
        default: return NULL;
    }
}

/* The outputs of the tick now due, on a copy of the controller (sliding_mode.c's acv_smc_step). */
static ModelStatus compute(ModelInstance *M) {
    ModelData *d = &M->d;
    acv_smc c;
    double ref[6], row[ACV_ROW], t;
    if (d->outputs_valid) return MODEL_OK;
    c = d->smc;
    t = d->start_time + (double)d->ticks * d->smc.dt;
    acv_reference(&d->ref, t, ref);
    if (acv_smc_step(&c, d->inputs, ref, d->max_thrust, row)) {
        model_log(M, MODEL_ERROR,
                  "the command at t = %.9g s is not finite or exceeds max_thrust = %g N (x = %g m, y = %g m, u = %g m/s): "
                  "the loop diverged", t, d->max_thrust, d->inputs[0], d->inputs[1], d->inputs[3]);
        return model_fail(M);
    }
    d->outputs[0] = row[ROW_THRUST];
    d->outputs[1] = row[ROW_DELTA];
    d->outputs[2] = row[ROW_S1];
    d->outputs[3] = row[ROW_S2];
    d->outputs[4] = row[ROW_X_D];
    d->outputs[5] = row[ROW_Y_D];
    d->next_i1 = c.i1;
    d->next_i2 = c.i2;
    d->outputs_valid = 1;
    return MODEL_OK;
}

static ModelStatus unknown(ModelInstance *M, unsigned int vr) {
    model_log(M, MODEL_ERROR, "unknown value reference %u", vr);
    return model_fail(M);
}

ModelStatus model_get_real(ModelInstance *M, unsigned int vr, double *value) {
    const Parameter *p = parameter(vr);
    if (p) *value = value_of(&M->d, p);
    else if (vr == VR_time) *value = M->d.time;
    else if (vr <= VR_r) *value = M->d.inputs[vr - VR_x];
    else if (vr < VR_FIRST_PARAMETER) {
        if (compute(M) != MODEL_OK) return MODEL_ERROR;
        *value = M->d.outputs[vr - VR_T];
    } else return unknown(M, vr);
    return MODEL_OK;
}

ModelStatus model_set_real(ModelInstance *M, unsigned int vr, double value) {
    const Parameter *p = parameter(vr);
    const char *rule;
    const int before_run = (M->d.state & (STATE_INSTANTIATED | STATE_INITIALIZATION)) != 0;
    if (p) {
        if (!before_run && !(p->tunable && M->d.state == STATE_STEP)) {
            model_log(M, MODEL_ERROR, "parameter %s is %s and cannot be set in state %s", p->name,
                      p->tunable ? "tunable" : "fixed", model_state_name(M->d.state));
            return model_fail(M);
        }
        if ((rule = rule_broken(p->rule, value)) != NULL) {
            model_log(M, MODEL_ERROR, "parameter %s must be %s %s, got %g", p->name, rule, p->unit, value);
            return model_fail(M);
        }
        *field(&M->d, p) = value;
    } else if (vr >= VR_x && vr <= VR_r) {
        if (!before_run && M->d.state != STATE_STEP) {
            model_log(M, MODEL_ERROR, "input %s cannot be set in state %s", IO_NAMES[vr], model_state_name(M->d.state));
            return model_fail(M);
        }
        if (!isfinite(value)) {
            model_log(M, MODEL_ERROR, "input %s must be finite, got %g", IO_NAMES[vr], value);
            return model_fail(M);
        }
        M->d.inputs[vr - VR_x] = value;
    } else if (vr < VR_FIRST_PARAMETER) {
        model_log(M, MODEL_ERROR, "variable %s is %s and cannot be set", IO_NAMES[vr],
                  vr == VR_time ? "the independent variable" : "an output");
        return model_fail(M);
    } else return unknown(M, vr);
    M->d.outputs_valid = 0;
    return MODEL_OK;
}

static ModelStatus no_booleans(ModelInstance *M, unsigned int vr) {
    model_log(M, MODEL_ERROR, "value reference %u is not a Boolean: the controller has none", vr);
    return model_fail(M);
}

ModelStatus model_get_boolean(ModelInstance *M, unsigned int vr, int *value) {
    (void)value;
    return no_booleans(M, vr);
}

ModelStatus model_set_boolean(ModelInstance *M, unsigned int vr, int value) {
    (void)value;
    return no_booleans(M, vr);
}

ModelStatus model_exit_initialization(ModelInstance *M) {
    if (M->type != INTERFACE_CO_SIMULATION) {
        model_log(M, MODEL_ERROR, "the controller FMU is co-simulation only");
        return model_fail(M);
    }
    M->d.state = STATE_STEP;
    return MODEL_OK;
}

ModelStatus model_do_step(ModelInstance *M, double t, double dt) {
    ModelData *d = &M->d;
    const double period = d->smc.dt;
    double n_real;
    long k, n;
    if (!isfinite(t) || !isfinite(dt) || dt < 0.0) {
        model_log(M, MODEL_ERROR, "communication step from t = %g by %g s is not a finite, non-negative step", t, dt);
        return model_fail(M);
    }
    if (fabs(t - d->time) > 1e-9 * fmax(1.0, fabs(d->time))) {
        model_log(M, MODEL_ERROR, "currentCommunicationPoint %.17g s differs from the FMU time %.17g s", t, d->time);
        return model_fail(M);
    }
    n_real = floor(dt / period + 0.5);
    if (!(n_real <= 1e9) || fabs(n_real * period - dt) > 1e-9 * period) {
        model_log(M, MODEL_ERROR, "communication step %.17g s is not a whole number of control periods (period = %g s)",
                  dt, period);
        return model_fail(M);
    }
    n = (long)n_real;
    for (k = 0; k < n; k++) {
        if (compute(M) != MODEL_OK) return MODEL_ERROR;
        d->smc.i1 = d->next_i1;
        d->smc.i2 = d->next_i2;
        d->ticks++;
        d->outputs_valid = 0;
    }
    d->time = t + dt;
    return MODEL_OK;
}

ModelStatus model_set_time(ModelInstance *M, double t) {
    if (!isfinite(t)) {
        model_log(M, MODEL_ERROR, "time must be finite, got %g", t);
        return model_fail(M);
    }
    M->d.time = M->d.start_time = t;
    M->d.outputs_valid = 0;
    return MODEL_OK;
}

double model_time(const ModelInstance *M) { return M->d.time; }

/* Model exchange: no continuous states, no event indicators. */
static ModelStatus none_expected(ModelInstance *M, size_t n, const char *what) {
    if (n == 0) return MODEL_OK;
    model_log(M, MODEL_ERROR, "the controller has no %s, got %u", what, (unsigned)n);
    return model_fail(M);
}

/* Each model-exchange array the wrappers ask for: empty, or an error naming it. */
#define NONE_EXPECTED(function, type, what)                          \
    ModelStatus function(ModelInstance *M, type *values, size_t n) { \
        (void)values;                                                \
        return none_expected(M, n, what);                            \
    }
NONE_EXPECTED(model_set_states, const double, "continuous states")
NONE_EXPECTED(model_get_states, double, "continuous states")
NONE_EXPECTED(model_get_derivatives, double, "state derivatives")
NONE_EXPECTED(model_get_event_indicators, double, "event indicators")
NONE_EXPECTED(model_get_nominals, double, "continuous states")
#undef NONE_EXPECTED

int model_event_update(ModelInstance *M) {
    (void)M;
    return 0;
}

/* A state read from outside: this configuration's codes, parameters within their rules, finite
 * numbers, a known instance state. */
ModelStatus model_validate_data(ModelInstance *M, const ModelData *d) {
    size_t i;
    const char *rule;
    if (d->smc.law != CONTROLLER_LAW || d->smc.allocation != CONTROLLER_ALLOCATION || d->ref.type != CONTROLLER_REFERENCE
        || d->smc.force_reaching != CONTROLLER_FORCE_REACHING || d->smc.limits_enabled != CONTROLLER_LIMITS
        || d->smc.sigmoid_switching != CONTROLLER_SIGMOID_SWITCHING) {
        model_log(M, MODEL_ERROR, "serialized FMU state is of another controller configuration");
        return model_fail(M);
    }
    for (i = 0; i < NUM_PARAMETERS; i++) {
        if ((rule = rule_broken(PARAMETERS[i].rule, value_of(d, &PARAMETERS[i]))) != NULL) {
            model_log(M, MODEL_ERROR, "serialized FMU state: %s must be %s, got %g", PARAMETERS[i].name, rule,
                      value_of(d, &PARAMETERS[i]));
            return model_fail(M);
        }
    }
    for (i = 0; i < NUM_INPUTS; i++) {
        if (!isfinite(d->inputs[i]) || !isfinite(d->outputs[i])) {
            model_log(M, MODEL_ERROR, "serialized FMU state: %s or %s is not finite", IO_NAMES[VR_x + i],
                      IO_NAMES[VR_T + i]);
            return model_fail(M);
        }
    }
    if (!isfinite(d->smc.i1) || !isfinite(d->smc.i2) || !isfinite(d->next_i1) || !isfinite(d->next_i2)
        || !isfinite(d->time) || !isfinite(d->start_time) || d->ticks < 0 || (d->outputs_valid != 0 && d->outputs_valid != 1)
        || d->state <= 0 || d->state > STATE_ERROR || (d->state & (d->state - 1)) != 0) {
        model_log(M, MODEL_ERROR, "serialized FMU state: integrals, time, tick count or instance state out of range");
        return model_fail(M);
    }
    return MODEL_OK;
}

/* Pure model logic of the HovercraftPlant FMU; see model.h. */
#include "model.h"

#include <stdio.h>
#include <string.h>

#include "plant_math.h"

typedef enum { TYPE_REAL, TYPE_BOOL } VarType;
typedef enum { CAUS_INDEPENDENT, CAUS_PARAMETER, CAUS_INPUT, CAUS_OUTPUT, CAUS_LOCAL } VarCausality;

#define REAL TYPE_REAL
#define BOOL TYPE_BOOL
#define INDEPENDENT CAUS_INDEPENDENT
#define PARAMETER CAUS_PARAMETER
#define INPUT CAUS_INPUT
#define OUTPUT CAUS_OUTPUT
#define LOCAL CAUS_LOCAL

typedef struct {
    const char *name;
    VarType type;
    VarCausality causality;
    double start;
    const char *unit;
} VarInfo;

static const VarInfo VARS[VR_COUNT] = {
#define ACV_VAR_INFO(vr_name, vr, name, type, caus, variability, initial, start, unit, der, desc) \
    {name, type, caus, start, unit},
    MODEL_VARIABLES(ACV_VAR_INFO)
#undef ACV_VAR_INFO
};

/* The states (x, y, theta, u, v, r) in the order of the ModelStructure derivatives, and the
 * parameters that give their initial values. */
static const unsigned int STATE_VR[NUM_STATES] = {VR_x, VR_y, VR_theta, VR_u, VR_v, VR_r};
static const unsigned int START_VR[NUM_STATES] = {VR_x0, VR_y0, VR_theta0, VR_u0, VR_v0, VR_r0};
static const unsigned int DERIVATIVE_VR[NUM_STATES] = {VR_x_dot, VR_y_dot, VR_r, VR_u_dot, VR_v_dot, VR_r_dot};

void model_reset(ModelInstance *M) {
    unsigned int i;
    for (i = 0; i < VR_COUNT; i++) M->d.v[i] = VARS[i].start;
    for (i = 0; i < NUM_STATES; i++) M->d.v[STATE_VR[i]] = M->d.v[START_VR[i]];
    M->d.mode[0] = M->d.mode[1] = M->d.mode[2] = 0;
    M->d.outputs_valid = 0;
    M->d.state = STATE_INSTANTIATED;
}

static double clamp(double z, double lo, double hi) { return z < lo ? lo : (z > hi ? hi : z); }

/* The friction modes of the Coulomb terms d*sign(z) of eq. (3), z = u, v, r.
 * While z moves, its mode is sign(z) and held fixed over an integration step, so RK4 integrates a
 * smooth right-hand side; the step is cut where z crosses zero (co-simulation) or the importer's
 * solver stops at the event indicator (model exchange). [choice] At z = 0, sign(0) is set-valued
 * (Filippov): the friction takes the value in [-d, d] that opposes the other forces, so the
 * vehicle stays at rest (mode 0) when pushed with less than d and slides off at once otherwise. */
static const unsigned int COULOMB_VR[3] = {VR_d_us, VR_d_vs, VR_d_rs};
static const int FRICTION_STATE[3] = {3, 4, 5};

/* All forces on (u, v, r) but the Coulomb terms, in force (moment) units; m*v*r and -m*u*r are
 * the body-frame terms v*r and -u*r of eq. (3) multiplied through by m. */
static void other_forces(const double *v, const double s[NUM_STATES], double f[3]) {
    const double u = s[3], vv = s[4], r = s[5];
    double T = v[VR_T], delta = v[VR_delta], fv, sd, cd;
    if (v[VR_limits] != 0.0) {
        T = clamp(T, v[VR_T_min], v[VR_T_max]);
        delta = clamp(delta, -v[VR_delta_max], v[VR_delta_max]);
    }
    pm_sincos(delta, &sd, &cd);
    fv = v[VR_b_f] * T * sd;
    f[0] = -v[VR_d_u] * u + v[VR_b_f] * T * cd + v[VR_F_wu] + v[VR_m] * vv * r;
    f[1] = -v[VR_d_v] * vv + fv + v[VR_F_wv] - v[VR_m] * u * r;
    f[2] = -v[VR_d_r] * r - v[VR_a] * fv + v[VR_M_wr];
}

static int uses_modes(const double *v, int i) { return v[VR_sign_eps] == 0.0 && v[COULOMB_VR[i]] > 0.0; }

/* Mode at z = 0: the direction the other forces push, or 0 (at rest) below the friction level. */
static int mode_at_rest(double d, double f_other) { return f_other > d ? 1 : (f_other < -d ? -1 : 0); }

static double friction(const double *v, int i, double z, double f_other, int mode) {
    const double d = v[COULOMB_VR[i]];
    if (v[VR_sign_eps] > 0.0) return d * pm_tanh(z / v[VR_sign_eps]);
    if (mode != 0) return d * mode;
    return clamp(f_other, -d, d);
}

void model_derivatives(const double *v, const int mode[3], const double s[NUM_STATES], double ds[NUM_STATES]) {
    double f[3], c, sn;
    int i;
    pm_sincos(s[2], &sn, &c);
    other_forces(v, s, f);
    ds[0] = c * s[3] - sn * s[4];
    ds[1] = sn * s[3] + c * s[4];
    ds[2] = s[5];
    for (i = 0; i < 3; i++)
        ds[3 + i] = (f[i] - friction(v, i, s[3 + i], f[i], mode[i])) / (i < 2 ? v[VR_m] : v[VR_J]);
}

/* Event indicators: positive while every friction mode holds, crossing zero where one ends. A
 * moving mode's indicator is mode * z shifted by MODE_EPS, so that it is never exactly zero after
 * an event (a z that just started sliding from rest is 0): FMI importers find events by a sign
 * change between steps and cannot see one that starts at zero. The mode thus ends MODE_EPS past
 * z = 0, where z is set to exactly 0. */
#define MODE_EPS 1e-10

static void mode_indicators(const double *v, const int mode[3], const double s[NUM_STATES], double g[3]) {
    double f[3];
    int i;
    other_forces(v, s, f);
    for (i = 0; i < 3; i++) {
        if (!uses_modes(v, i)) g[i] = 1.0;
        else if (mode[i] != 0) g[i] = mode[i] * s[FRICTION_STATE[i]] + MODE_EPS;
        else g[i] = v[COULOMB_VR[i]] - pm_fabs(f[i]);
    }
}

/* Re-derive the modes where an indicator reached zero: a moving z that reached 0 is set to 0 and
 * gets its mode at rest; a z at rest pushed past d slides. Returns whether a state was changed. */
static int update_modes(const double *v, int mode[3], double s[NUM_STATES]) {
    double g[3], f[3];
    int i, changed = 0;
    mode_indicators(v, mode, s, g);
    for (i = 0; i < 3; i++) {
        const int k = FRICTION_STATE[i];
        if (!uses_modes(v, i)) {
            mode[i] = s[k] > 0.0 ? 1 : (s[k] < 0.0 ? -1 : 0);
            continue;
        }
        if (g[i] > 0.0) continue;
        if (mode[i] != 0) {
            changed |= s[k] != 0.0;
            s[k] = 0.0;
        }
        other_forces(v, s, f);
        mode[i] = mode_at_rest(v[COULOMB_VR[i]], f[i]);
    }
    return changed;
}

/* Modes from scratch (initialization): sign(z) where z moves, the rule at rest where z = 0. */
static void initial_modes(const double *v, const double s[NUM_STATES], int mode[3]) {
    double f[3];
    int i;
    other_forces(v, s, f);
    for (i = 0; i < 3; i++) {
        const double z = s[FRICTION_STATE[i]];
        mode[i] = z > 0.0 ? 1 : (z < 0.0 ? -1 : mode_at_rest(v[COULOMB_VR[i]], f[i]));
    }
}

static void load_states(const ModelData *d, double s[NUM_STATES]) {
    int i;
    for (i = 0; i < NUM_STATES; i++) s[i] = d->v[STATE_VR[i]];
}

static void store_states(ModelData *d, const double s[NUM_STATES]) {
    int i;
    for (i = 0; i < NUM_STATES; i++) d->v[STATE_VR[i]] = s[i];
    d->outputs_valid = 0;
}

/* Derived outputs: world velocities, body accelerations (for a simulated IMU), event indicators. */
static void update_outputs(ModelData *d) {
    double s[NUM_STATES], ds[NUM_STATES], g[3];
    if (d->outputs_valid) return;
    load_states(d, s);
    model_derivatives(d->v, d->mode, s, ds);
    mode_indicators(d->v, d->mode, s, g);
    d->v[VR_x_dot] = ds[0];
    d->v[VR_y_dot] = ds[1];
    d->v[VR_u_dot] = ds[3];
    d->v[VR_v_dot] = ds[4];
    d->v[VR_r_dot] = ds[5];
    d->v[VR_z_u] = g[0];
    d->v[VR_z_v] = g[1];
    d->v[VR_z_r] = g[2];
    d->outputs_valid = 1;
}

static ModelStatus check_vr(ModelInstance *M, unsigned int vr, VarType type, const char *what) {
    if (vr >= VR_COUNT) {
        model_log(M, MODEL_ERROR, "unknown value reference %u", vr);
        return model_fail(M);
    }
    if (VARS[vr].type != type) {
        model_log(M, MODEL_ERROR, "variable %s (value reference %u) is not a %s", VARS[vr].name, vr, what);
        return model_fail(M);
    }
    return MODEL_OK;
}

ModelStatus model_get_real(ModelInstance *M, unsigned int vr, double *value) {
    if (check_vr(M, vr, TYPE_REAL, "Float64 / Real") != MODEL_OK) return MODEL_ERROR;
    update_outputs(&M->d);
    *value = M->d.v[vr];
    return MODEL_OK;
}

ModelStatus model_get_boolean(ModelInstance *M, unsigned int vr, int *value) {
    if (check_vr(M, vr, TYPE_BOOL, "Boolean") != MODEL_OK) return MODEL_ERROR;
    *value = M->d.v[vr] != 0.0;
    return MODEL_OK;
}

/* Where a variable may be set: parameters before initialization ends, inputs from then on. */
static ModelStatus check_settable(ModelInstance *M, unsigned int vr) {
    const VarInfo *info = &VARS[vr];
    if (info->causality == CAUS_PARAMETER) {
        if (M->d.state & (STATE_INSTANTIATED | STATE_INITIALIZATION)) return MODEL_OK;
        model_log(M, MODEL_ERROR, "parameter %s is fixed and cannot be set in state %s", info->name,
                  model_state_name(M->d.state));
        return model_fail(M);
    }
    if (info->causality == CAUS_INPUT) {
        if (M->d.state & (STATE_INSTANTIATED | STATE_INITIALIZATION | STATE_RUNNING)) return MODEL_OK;
        model_log(M, MODEL_ERROR, "input %s cannot be set in state %s", info->name, model_state_name(M->d.state));
        return model_fail(M);
    }
    model_log(M, MODEL_ERROR, "variable %s is an %s and cannot be set", info->name,
              info->causality == CAUS_OUTPUT ? "output" : info->causality == CAUS_LOCAL ? "internal variable" : "independent variable");
    return model_fail(M);
}

/* The rule a parameter's value breaks (NULL: none): non-finite values, and each range. */
static const char *range_rule(unsigned int vr, double value) {
    if (!pm_isfinite(value)) return "finite";
    switch (vr) {
        case VR_m: case VR_J: case VR_b_f: case VR_h: case VR_delta_max:
            return value > 0.0 ? NULL : "> 0";
        case VR_d_u: case VR_d_v: case VR_d_r: case VR_d_us: case VR_d_vs: case VR_d_rs: case VR_sign_eps:
            return value >= 0.0 ? NULL : ">= 0";
        default:
            return NULL;
    }
}

/* Range of each parameter, checked as it is set (the message names it, its unit and the value). */
static ModelStatus check_range(ModelInstance *M, unsigned int vr, double value) {
    const VarInfo *info = &VARS[vr];
    const char *rule = range_rule(vr, value);
    if (!rule) return MODEL_OK;
    if (!pm_isfinite(value)) model_log(M, MODEL_ERROR, "%s must be finite, got %g", info->name, value);
    else model_log(M, MODEL_ERROR, "%s must be %s %s, got %g", info->name, rule, info->unit, value);
    return model_fail(M);
}

ModelStatus model_set_real(ModelInstance *M, unsigned int vr, double value) {
    int i;
    if (check_vr(M, vr, TYPE_REAL, "Float64 / Real") != MODEL_OK) return MODEL_ERROR;
    if (check_settable(M, vr) != MODEL_OK) return MODEL_ERROR;
    if (check_range(M, vr, value) != MODEL_OK) return MODEL_ERROR;
    M->d.v[vr] = value;
    for (i = 0; i < NUM_STATES; i++) {
        if (START_VR[i] == vr) M->d.v[STATE_VR[i]] = value;  /* initial state follows its parameter */
    }
    M->d.outputs_valid = 0;
    return MODEL_OK;
}

ModelStatus model_set_boolean(ModelInstance *M, unsigned int vr, int value) {
    if (check_vr(M, vr, TYPE_BOOL, "Boolean") != MODEL_OK) return MODEL_ERROR;
    if (check_settable(M, vr) != MODEL_OK) return MODEL_ERROR;
    M->d.v[vr] = value ? 1.0 : 0.0;
    M->d.outputs_valid = 0;
    return MODEL_OK;
}

ModelStatus model_exit_initialization(ModelInstance *M) {
    const double *v = M->d.v;
    if (v[VR_limits] != 0.0 && !(v[VR_T_max] > v[VR_T_min])) {
        model_log(M, MODEL_ERROR, "T_max (%g N) must be greater than T_min (%g N) when actuator_limits is on",
                  v[VR_T_max], v[VR_T_min]);
        return model_fail(M);
    }
    {
        double st[NUM_STATES];
        load_states(&M->d, st);
        initial_modes(M->d.v, st, M->d.mode);
    }
    M->d.outputs_valid = 0;
    M->d.state = M->type == INTERFACE_CO_SIMULATION ? STATE_STEP : STATE_EVENT;
    return MODEL_OK;
}

static void rk4_step(const double *v, const int mode[3], const double s0[NUM_STATES], double h,
                     double s[NUM_STATES]) {
    double k1[NUM_STATES], k2[NUM_STATES], k3[NUM_STATES], k4[NUM_STATES], tmp[NUM_STATES];
    int i;
    model_derivatives(v, mode, s0, k1);
    for (i = 0; i < NUM_STATES; i++) tmp[i] = s0[i] + 0.5 * h * k1[i];
    model_derivatives(v, mode, tmp, k2);
    for (i = 0; i < NUM_STATES; i++) tmp[i] = s0[i] + 0.5 * h * k2[i];
    model_derivatives(v, mode, tmp, k3);
    for (i = 0; i < NUM_STATES; i++) tmp[i] = s0[i] + h * k3[i];
    model_derivatives(v, mode, tmp, k4);
    for (i = 0; i < NUM_STATES; i++) s[i] = s0[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

static int mode_ends(const double *v, const int mode[3], const double s[NUM_STATES]) {
    double g[3];
    mode_indicators(v, mode, s, g);
    return g[0] < 0.0 || g[1] < 0.0 || g[2] < 0.0;
}

#define MAX_MODE_CHANGES 64   /* per internal step: more means friction chatter */
#define BISECTIONS 60

/* One internal step of length h with the friction modes held; where a mode ends inside the step
 * the crossing is found by bisection, the modes re-derived there, and the rest of the step taken. */
static int integrate_step(ModelData *d, double s[NUM_STATES], double h) {
    double trial[NUM_STATES], lo, hi, mid;
    int changes, k;
    for (changes = 0; changes < MAX_MODE_CHANGES; changes++) {
        rk4_step(d->v, d->mode, s, h, trial);
        if (!mode_ends(d->v, d->mode, trial)) {
            memcpy(s, trial, sizeof(trial));
            return 1;
        }
        lo = 0.0;
        hi = h;
        for (k = 0; k < BISECTIONS && hi - lo > 1e-15 * h; k++) {
            mid = 0.5 * (lo + hi);
            rk4_step(d->v, d->mode, s, mid, trial);
            if (mode_ends(d->v, d->mode, trial)) hi = mid;
            else lo = mid;
        }
        rk4_step(d->v, d->mode, s, hi, trial);  /* just past the crossing */
        memcpy(s, trial, sizeof(trial));
        update_modes(d->v, d->mode, s);
        h -= hi;
        if (h <= 0.0) return 1;
    }
    return 0;
}

static ModelStatus check_states_finite(ModelInstance *M, const double s[NUM_STATES], double t) {
    int i;
    for (i = 0; i < NUM_STATES; i++) {
        if (!pm_isfinite(s[i])) {
            model_log(M, MODEL_ERROR, "state %s became non-finite at t = %.9g s", VARS[STATE_VR[i]].name, t);
            return model_fail(M);
        }
    }
    return MODEL_OK;
}

ModelStatus model_do_step(ModelInstance *M, double t, double dt) {
    const double h = M->d.v[VR_h];
    const double now = M->d.v[VR_time];
    double s[NUM_STATES], n_real, rest;
    long k, n;
    int ok = 1;
    if (!pm_isfinite(t) || !pm_isfinite(dt) || dt < 0.0) {
        model_log(M, MODEL_ERROR, "communication step from t = %g by %g s is not a finite, non-negative step", t, dt);
        return model_fail(M);
    }
    if (pm_fabs(t - now) > 1e-9 * pm_fmax(1.0, pm_fabs(now))) {
        model_log(M, MODEL_ERROR, "currentCommunicationPoint %.17g s differs from the FMU time %.17g s", t, now);
        return model_fail(M);
    }
    n_real = dt / h * (1.0 + 1e-12);  /* compared before flooring: no cast of a huge value to int64 */
    if (!(n_real <= 1e9)) {
        model_log(M, MODEL_ERROR, "communication step %g s needs more than 1e9 internal steps of h_internal = %g s", dt, h);
        return model_fail(M);
    }
    n = (long)pm_floor_nonneg(n_real);
    load_states(&M->d, s);
    update_modes(M->d.v, M->d.mode, s);  /* new inputs may have pushed a vehicle at rest past d */
    for (k = 0; k < n && ok; k++) ok = integrate_step(&M->d, s, h);
    rest = dt - (double)n * h;  /* exact last partial step */
    if (ok && rest > 1e-12 * h) ok = integrate_step(&M->d, s, rest);
    if (!ok) {
        model_log(M, MODEL_ERROR, "Coulomb friction changed mode more than %d times in one internal step near t = %.9g s",
                  MAX_MODE_CHANGES, t);
        return model_fail(M);
    }
    if (check_states_finite(M, s, t + dt) != MODEL_OK) return MODEL_ERROR;
    store_states(&M->d, s);
    M->d.v[VR_time] = t + dt;  /* t0 + k*h from the importer, never accumulated here */
    return MODEL_OK;
}

int model_event_update(ModelInstance *M) {
    double s[NUM_STATES];
    int changed;
    load_states(&M->d, s);
    changed = update_modes(M->d.v, M->d.mode, s);
    store_states(&M->d, s);
    return changed;
}

ModelStatus model_set_time(ModelInstance *M, double t) {
    if (!pm_isfinite(t)) {
        model_log(M, MODEL_ERROR, "time must be finite, got %g", t);
        return model_fail(M);
    }
    M->d.v[VR_time] = t;
    return MODEL_OK;
}

static ModelStatus check_count(ModelInstance *M, size_t n, size_t expected, const char *what) {
    if (n == expected) return MODEL_OK;
    model_log(M, MODEL_ERROR, "expected %u %s, got %u", (unsigned)expected, what, (unsigned)n);
    return model_fail(M);
}

ModelStatus model_set_states(ModelInstance *M, const double *x, size_t n) {
    if (check_count(M, n, NUM_STATES, "continuous states") != MODEL_OK) return MODEL_ERROR;
    if (check_states_finite(M, x, M->d.v[VR_time]) != MODEL_OK) return MODEL_ERROR;
    store_states(&M->d, x);
    return MODEL_OK;
}

ModelStatus model_get_states(ModelInstance *M, double *x, size_t n) {
    if (check_count(M, n, NUM_STATES, "continuous states") != MODEL_OK) return MODEL_ERROR;
    load_states(&M->d, x);
    return MODEL_OK;
}

ModelStatus model_get_derivatives(ModelInstance *M, double *dx, size_t n) {
    int i;
    if (check_count(M, n, NUM_STATES, "state derivatives") != MODEL_OK) return MODEL_ERROR;
    update_outputs(&M->d);
    for (i = 0; i < NUM_STATES; i++) dx[i] = M->d.v[DERIVATIVE_VR[i]];
    return MODEL_OK;
}

ModelStatus model_get_event_indicators(ModelInstance *M, double *z, size_t n) {
    if (check_count(M, n, NUM_EVENT_INDICATORS, "event indicators") != MODEL_OK) return MODEL_ERROR;
    update_outputs(&M->d);
    z[0] = M->d.v[VR_z_u];
    z[1] = M->d.v[VR_z_v];
    z[2] = M->d.v[VR_z_r];
    return MODEL_OK;
}

ModelStatus model_get_nominals(ModelInstance *M, double *nominals, size_t n) {
    size_t i;
    if (check_count(M, n, NUM_STATES, "nominals") != MODEL_OK) return MODEL_ERROR;
    for (i = 0; i < n; i++) nominals[i] = 1.0;
    return MODEL_OK;
}

/* A state read from outside (deserialization) holds only values this model can be in: every
 * variable finite, each parameter in its range, Booleans 0 or 1, friction modes -1, 0 or 1, a
 * known instance state. Anything else is refused, naming the value, before it can be set. */
ModelStatus model_validate_data(ModelInstance *M, const ModelData *d) {
    unsigned int vr;
    int i;
    const char *rule;
    for (vr = 0; vr < VR_COUNT; vr++) {
        const double value = d->v[vr];
        if (VARS[vr].type == TYPE_BOOL) rule = (value == 0.0 || value == 1.0) ? NULL : "0 or 1";
        else rule = VARS[vr].causality == CAUS_PARAMETER ? range_rule(vr, value) : (pm_isfinite(value) ? NULL : "finite");
        if (rule) {
            model_log(M, MODEL_ERROR, "serialized FMU state: %s must be %s, got %g", VARS[vr].name, rule, value);
            return model_fail(M);
        }
    }
    for (i = 0; i < 3; i++) {
        if (d->mode[i] < -1 || d->mode[i] > 1) {
            model_log(M, MODEL_ERROR, "serialized FMU state: friction mode %d must be -1, 0 or 1, got %d", i, d->mode[i]);
            return model_fail(M);
        }
    }
    if ((d->outputs_valid != 0 && d->outputs_valid != 1) || d->state <= 0 || d->state > STATE_ERROR ||
        (d->state & (d->state - 1)) != 0) {
        model_log(M, MODEL_ERROR, "serialized FMU state: instance state %d / flag %d is not one this model has",
                  d->state, d->outputs_valid);
        return model_fail(M);
    }
    if (d->v[VR_limits] != 0.0 && !(d->v[VR_T_max] > d->v[VR_T_min])) {
        model_log(M, MODEL_ERROR, "serialized FMU state: T_max (%g N) must be greater than T_min (%g N)",
                  d->v[VR_T_max], d->v[VR_T_min]);
        return model_fail(M);
    }
    return MODEL_OK;
}

double model_time(const ModelInstance *M) { return M->d.v[VR_time]; }

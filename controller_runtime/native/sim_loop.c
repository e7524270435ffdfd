/* The simulated-clock cycles of the executive (runtime/executive.py) with the task table of
 * runtime/cosim.py, in C: controller (read -> update -> write), logger (the tick's row into the
 * ring), plant (one FMU step, then the divergence check); each task timed and counted as the
 * Python executive counts it. It returns to Python at the end of the cycles asked for, before a
 * cycle whose row finds the ring full, and at any cycle Python must run or report itself. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdbool.h>
#include <string.h>
#include <time.h>

#include "acv_native.h"

typedef int (*fmi3_set)(void *, const uint32_t *, size_t, const double *, size_t);
typedef int (*fmi3_get)(void *, const uint32_t *, size_t, double *, size_t);
typedef int (*fmi3_step)(void *, double, double, bool, bool *, bool *, bool *, double *);
typedef int (*fmi2_set)(void *, const uint32_t *, size_t, const double *);
typedef int (*fmi2_get)(void *, const uint32_t *, size_t, double *);
typedef int (*fmi2_step)(void *, double, double, int);

enum { N_IN = 5, N_OUT = 11, CONTROLLER = 0, LOGGER = 1, PLANT = 2 };

static int64_t now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000000 + ts.tv_nsec;
}

static void account(acv_loop *L, int i, int64_t dt) {
    L->runs[i]++;
    L->last_ns[i] = dt;
    L->total_ns[i] += dt;
    if (dt > L->max_ns[i]) L->max_ns[i] = dt;
    if ((double)dt > L->budget_ns[i]) L->overruns[i]++;
}

static int set_inputs(acv_loop *L) {
    if (L->fmi_version == 3) return ((fmi3_set)L->set_f64)(L->instance, L->in_vr, N_IN, L->inputs, N_IN);
    return ((fmi2_set)L->set_f64)(L->instance, L->in_vr, N_IN, L->inputs);
}

static int read_outputs(acv_loop *L) {
    if (L->fmi_version == 3) return ((fmi3_get)L->get_f64)(L->instance, L->out_vr, N_OUT, L->outputs, N_OUT);
    return ((fmi2_get)L->get_f64)(L->instance, L->out_vr, N_OUT, L->outputs);
}

static int do_step(acv_loop *L, double h) {
    if (L->fmi_version == 3) {
        bool event = false, terminate = false, early = false;
        double last = 0.0;
        return ((fmi3_step)L->do_step)(L->instance, L->plant_time, h, true, &event, &terminate, &early, &last);
    }
    return ((fmi2_step)L->do_step)(L->instance, L->plant_time, h, 1);
}

/* Signal.at of scenario.schema: constant + amplitude sin(omega t + phase). */
static double signal_at(const double s[4], double t) {
    return s[1] == 0.0 ? s[0] : s[0] + s[1] * sin(s[2] * t + s[3]);
}

static int state_ok(const acv_loop *L) {  /* closed_loop.check_state's fast path */
    const double *o = L->outputs, p = L->max_position, s = L->max_speed;
    return fabs(o[0]) <= p && fabs(o[1]) <= p && fabs(o[3]) <= s && fabs(o[4]) <= s && fabs(o[5]) <= L->max_yaw_rate
           && fabs(o[2]) < INFINITY;
}

static void push_row(acv_loop *L, const double row[ACV_ROW]) {
    const int64_t written = L->counts[0];
    memcpy(L->rows + (written % L->capacity) * ACV_ROW, row, sizeof(double) * ACV_ROW);
    __atomic_store_n(&L->counts[0], written + 1, __ATOMIC_RELEASE);  /* published after the row */
}

int acv_run(acv_loop *L, acv_smc *c, const acv_ref *ref, int64_t k, int64_t k_end) {
    double row[ACV_ROW], refv[6], state[6];
    for (; k < k_end; k++) {
        L->cycle = k;
        const int control = k % L->divider == 0;
        if (control && L->counts[0] - __atomic_load_n(&L->counts[1], __ATOMIC_ACQUIRE) >= L->capacity)
            return RUN_RING_FULL;
        const int64_t start = now_ns();
        int64_t t0 = start, t1;
        if (control) {
            const double t = (double)k * L->base_dt;
            memcpy(state, L->outputs, sizeof state);
            acv_reference(ref, t, refv);
            if (acv_smc_step(c, state, refv, L->max_thrust, row)) return RUN_PYTHON_TICK;
            L->inputs[0] = row[ROW_THRUST];
            L->inputs[1] = row[ROW_DELTA];
            for (int i = 0; i < 3; i++) L->inputs[2 + i] = ref->has_dist ? signal_at(ref->dist[i], t) : 0.0;
            if (set_inputs(L) > 1) return RUN_FMU_ERROR;
            row[ROW_T] = t;
            t1 = now_ns();
            account(L, CONTROLLER, t1 - t0);
            t0 = t1;
            row[ROW_LATENESS_US] = 0.0;  /* lateness: none on the simulated clock */
            row[ROW_COMPUTE_US] = (double)L->last_ns[CONTROLLER] * 1e-3;
            push_row(L, row);
            t1 = now_ns();
            account(L, LOGGER, t1 - t0);
            t0 = t1;
        }
        const double t_end = (double)(k + 1) * L->base_dt;
        if (do_step(L, t_end - L->plant_time) > 1) return RUN_FMU_ERROR;
        L->plant_time = t_end;
        if (read_outputs(L) > 1) return RUN_FMU_ERROR;
        if (!state_ok(L)) return RUN_STATE_DIVERGED;
        t1 = now_ns();
        account(L, PLANT, t1 - t0);
        if (t1 - start > L->period_ns) L->cycle_overruns++;
        L->cycles++;
    }
    L->cycle = k;
    return RUN_DONE;
}

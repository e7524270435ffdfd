/* The simulated-clock cycles of acv sim in C: the structs shared with
 * controller_runtime/runtime/native_loop.py (ctypes mirrors them field for field, and checks
 * that it does against layout.c's table each time it loads the library). */
#ifndef ACV_NATIVE_H
#define ACV_NATIVE_H

#include <stddef.h>
#include <stdint.h>

/* A tick's row, field by field: log.messages.TICK_FIELDS (checked at load, layout.c). */
enum {
    ROW_T, ROW_X, ROW_Y, ROW_THETA, ROW_U, ROW_V, ROW_R, ROW_X_D, ROW_Y_D, ROW_U_D, ROW_V_D,
    ROW_X_E, ROW_Y_E, ROW_E_U, ROW_E_V, ROW_S1, ROW_S2, ROW_HEADING_D, ROW_E_HEADING, ROW_THRUST,
    ROW_DELTA, ROW_LATENESS_US, ROW_COMPUTE_US,
    ACV_ROW
};

enum { LAW_FIXED_TIME = 0, LAW_FINITE_TIME = 1, LAW_BOUNDARY_LAYER = 2 };
enum { ALLOC_PAPER = 0, ALLOC_VECTORED = 1, ALLOC_HEADING = 2 };
enum { REF_PAPER = 0, REF_CIRCLE = 1, REF_FIGURE_EIGHT = 2 };

/* The SlidingModeController family of control/sliding_mode.py: its parameters and its state. */
typedef struct {
    double m, b_f, d_u, d_v, d_us, d_vs;  /* nominal eq. (3) */
    double k_x, l_x, k_y, l_y;            /* guidance, eqs. (4)-(5) */
    double law_a, law_b, law_g1, law_g2;  /* fixed time: alpha, beta, m/n, p/q; finite time: -, beta, -, p/q;
                                             boundary layer: lambda, eta, phi, - */
    double k_T, k_delta, gamma, sigma;    /* reaching terms (19)-(21) */
    double heading_gain, yaw_damping, turn_thrust;
    double T_max, delta_max, dt;
    double i1, i2;                        /* the integrals of eq. (12) */
    int32_t law, allocation, force_reaching, sigmoid_switching, limits_enabled, _pad;
} acv_smc;

/* A reference of control/references.py and the disturbance signals of scenario.schema.Signal. */
typedef struct {
    double p[6];          /* paper: A, w; circle: R, w, phase, cx, cy; figure eight: A, B, w, cx, cy */
    double dist[3][4];    /* F_wu, F_wv, M_wr: constant, amplitude, omega, phase */
    int32_t type, has_dist;
} acv_ref;

typedef int (*acv_fmi_call)(void);  /* the FMU's functions, called with the arguments of their FMI version */

/* The executive's three tasks (controller, logger, plant), their counters, and where rows go. */
typedef struct {
    void *instance;
    void *set_f64, *get_f64, *do_step;
    const uint32_t *in_vr, *out_vr;
    double *inputs, *outputs;             /* 5 inputs, 11 outputs (runtime.plant_fmu) */
    double plant_time, base_dt;
    double max_position, max_speed, max_yaw_rate, max_thrust;  /* scenario.divergence */
    double *rows;                         /* the ring's rows, capacity x ACV_ROW */
    int64_t *counts;                      /* [0] rows written, [1] rows read */
    int64_t capacity, divider, period_ns;
    double budget_ns[3];
    int64_t runs[3], overruns[3], total_ns[3], max_ns[3], last_ns[3];
    int64_t cycles, cycle_overruns, cycle;  /* cycle: where the last call stopped */
    int32_t fmi_version, _pad;
} acv_loop;

enum { RUN_DONE = 0, RUN_RING_FULL = 1, RUN_PYTHON_TICK = 2, RUN_FMU_ERROR = 3, RUN_STATE_DIVERGED = 4 };

/* The layout table of layout.c: (name, value) for every struct size, field offset and code. */
typedef struct {
    const char *name;
    int64_t value;
} acv_layout_entry;
const acv_layout_entry *acv_layout(int64_t *count);

/* Python's math.hypot (CPython 3.11's vector_norm for two values), bit for bit. */
double acv_py_hypot(double x, double y);
void acv_reference(const acv_ref *ref, double t, double out[6]);
/* One controller step; 1 (nothing changed) where Python must take the step: a value not finite,
 * a power that overflows, a command past the divergence limits. */
int acv_smc_step(acv_smc *c, const double state[6], const double ref[6], double max_thrust, double row[ACV_ROW]);
int acv_run(acv_loop *L, acv_smc *c, const acv_ref *ref, int64_t k, int64_t k_end);

#endif

/* The binding's declaration, read by controller_runtime/runtime/native_loop.py when it loads the
 * library: every struct's size and every field's offset as this compiler lays them out, and every
 * code and enum value the Python side passes or reads. A struct or a code changed on one side only
 * is a clear error at load, never a wrong number in a run. */
#include "acv_native.h"

#define SIZE(T) {"sizeof " #T, (int64_t)sizeof(T)}
#define FIELD(T, f) {#T "." #f, (int64_t)offsetof(T, f)}
#define CODE(c) {#c, (int64_t)(c)}

static const acv_layout_entry LAYOUT[] = {
    SIZE(acv_smc), SIZE(acv_ref), SIZE(acv_loop),
    FIELD(acv_smc, m), FIELD(acv_smc, b_f), FIELD(acv_smc, d_u), FIELD(acv_smc, d_v), FIELD(acv_smc, d_us),
    FIELD(acv_smc, d_vs), FIELD(acv_smc, k_x), FIELD(acv_smc, l_x), FIELD(acv_smc, k_y), FIELD(acv_smc, l_y),
    FIELD(acv_smc, law_a), FIELD(acv_smc, law_b), FIELD(acv_smc, law_g1), FIELD(acv_smc, law_g2),
    FIELD(acv_smc, k_T), FIELD(acv_smc, k_delta), FIELD(acv_smc, gamma), FIELD(acv_smc, sigma),
    FIELD(acv_smc, heading_gain), FIELD(acv_smc, yaw_damping), FIELD(acv_smc, turn_thrust),
    FIELD(acv_smc, T_max), FIELD(acv_smc, delta_max), FIELD(acv_smc, dt), FIELD(acv_smc, i1), FIELD(acv_smc, i2),
    FIELD(acv_smc, law), FIELD(acv_smc, allocation), FIELD(acv_smc, force_reaching),
    FIELD(acv_smc, sigmoid_switching), FIELD(acv_smc, limits_enabled), FIELD(acv_smc, _pad),
    FIELD(acv_ref, p), FIELD(acv_ref, dist), FIELD(acv_ref, type), FIELD(acv_ref, has_dist),
    FIELD(acv_loop, instance), FIELD(acv_loop, set_f64), FIELD(acv_loop, get_f64), FIELD(acv_loop, do_step),
    FIELD(acv_loop, in_vr), FIELD(acv_loop, out_vr), FIELD(acv_loop, inputs), FIELD(acv_loop, outputs),
    FIELD(acv_loop, plant_time), FIELD(acv_loop, base_dt), FIELD(acv_loop, max_position),
    FIELD(acv_loop, max_speed), FIELD(acv_loop, max_yaw_rate), FIELD(acv_loop, max_thrust), FIELD(acv_loop, rows),
    FIELD(acv_loop, counts), FIELD(acv_loop, capacity), FIELD(acv_loop, divider), FIELD(acv_loop, period_ns),
    FIELD(acv_loop, budget_ns), FIELD(acv_loop, runs), FIELD(acv_loop, overruns), FIELD(acv_loop, total_ns),
    FIELD(acv_loop, max_ns), FIELD(acv_loop, last_ns), FIELD(acv_loop, cycles), FIELD(acv_loop, cycle_overruns),
    FIELD(acv_loop, cycle), FIELD(acv_loop, fmi_version), FIELD(acv_loop, _pad),
    CODE(ACV_ROW),
    CODE(ROW_T), CODE(ROW_X), CODE(ROW_Y), CODE(ROW_THETA), CODE(ROW_U), CODE(ROW_V), CODE(ROW_R),
    CODE(ROW_X_D), CODE(ROW_Y_D), CODE(ROW_U_D), CODE(ROW_V_D), CODE(ROW_X_E), CODE(ROW_Y_E),
    CODE(ROW_E_U), CODE(ROW_E_V), CODE(ROW_S1), CODE(ROW_S2), CODE(ROW_HEADING_D), CODE(ROW_E_HEADING),
    CODE(ROW_THRUST), CODE(ROW_DELTA), CODE(ROW_LATENESS_US), CODE(ROW_COMPUTE_US),
    CODE(LAW_FIXED_TIME), CODE(LAW_FINITE_TIME), CODE(LAW_BOUNDARY_LAYER),
    CODE(ALLOC_PAPER), CODE(ALLOC_VECTORED), CODE(ALLOC_HEADING),
    CODE(REF_PAPER), CODE(REF_CIRCLE), CODE(REF_FIGURE_EIGHT),
    CODE(RUN_DONE), CODE(RUN_RING_FULL), CODE(RUN_PYTHON_TICK), CODE(RUN_FMU_ERROR), CODE(RUN_STATE_DIVERGED),
};

const acv_layout_entry *acv_layout(int64_t *count) {
    *count = (int64_t)(sizeof LAYOUT / sizeof LAYOUT[0]);
    return LAYOUT;
}

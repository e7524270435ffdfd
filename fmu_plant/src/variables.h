/* The variable table of the HovercraftPlant FMU (Karami & Ghasemi 2020, eq. 3).
 *
 * One row per model variable, in value-reference order; the single source of truth for the
 * value references used by model.c, for the names in its error messages, and for both model
 * descriptions (fmu_plant/model_description.py parses the rows below).
 *
 * X(vr_name, vr, "name", type, causality, variability, initial, start, "unit", derivative_of,
 *   "description")
 *
 * Frames (docs/spec.md §1): x east, y north, theta counter-clockwise from x; body u forward,
 * v to the left, r counter-clockwise. Parameter defaults marked [assumed] are docs/spec.md's labelled
 * assumptions: the paper takes them from its references without printing them.
 */
#ifndef ACV_VARIABLES_H
#define ACV_VARIABLES_H

#define MODEL_VARIABLES(X) \
X(VR_time,     0, "time",     REAL, INDEPENDENT, CONTINUOUS, NONE,       0.0,    "s",      NO_VR,    "Simulation time") \
X(VR_x,        1, "x",        REAL, OUTPUT,      CONTINUOUS, CALCULATED, 0.0,    "m",      NO_VR,    "World position x (east)") \
X(VR_y,        2, "y",        REAL, OUTPUT,      CONTINUOUS, CALCULATED, 0.0,    "m",      NO_VR,    "World position y (north)") \
X(VR_theta,    3, "theta",    REAL, OUTPUT,      CONTINUOUS, CALCULATED, 0.0,    "rad",    NO_VR,    "Heading, counter-clockwise from the x axis") \
X(VR_u,        4, "u",        REAL, OUTPUT,      CONTINUOUS, CALCULATED, 0.0,    "m/s",    NO_VR,    "Surge velocity (body, forward)") \
X(VR_v,        5, "v",        REAL, OUTPUT,      CONTINUOUS, CALCULATED, 0.0,    "m/s",    NO_VR,    "Sway velocity (body, to the left)") \
X(VR_r,        6, "r",        REAL, OUTPUT,      CONTINUOUS, CALCULATED, 0.0,    "rad/s",  VR_theta, "Yaw rate, counter-clockwise (= der(theta))") \
X(VR_x_dot,    7, "x_dot",    REAL, OUTPUT,      CONTINUOUS, CALCULATED, 0.0,    "m/s",    VR_x,     "World velocity x (= der(x))") \
X(VR_y_dot,    8, "y_dot",    REAL, OUTPUT,      CONTINUOUS, CALCULATED, 0.0,    "m/s",    VR_y,     "World velocity y (= der(y))") \
X(VR_u_dot,    9, "u_dot",    REAL, OUTPUT,      CONTINUOUS, CALCULATED, 0.0,    "m/s2",   VR_u,     "Surge acceleration (= der(u))") \
X(VR_v_dot,   10, "v_dot",    REAL, OUTPUT,      CONTINUOUS, CALCULATED, 0.0,    "m/s2",   VR_v,     "Sway acceleration (= der(v))") \
X(VR_r_dot,   11, "r_dot",    REAL, OUTPUT,      CONTINUOUS, CALCULATED, 0.0,    "rad/s2", VR_r,     "Yaw acceleration (= der(r))") \
X(VR_T,       12, "T",        REAL, INPUT,       CONTINUOUS, NONE,       0.0,    "N",      NO_VR,    "Thrust command") \
X(VR_delta,   13, "delta",    REAL, INPUT,       CONTINUOUS, NONE,       0.0,    "rad",    NO_VR,    "Rudder / thrust-vector angle; positive pushes the stern left") \
X(VR_F_wu,    14, "F_wu",     REAL, INPUT,       CONTINUOUS, NONE,       0.0,    "N",      NO_VR,    "Disturbance force along body u") \
X(VR_F_wv,    15, "F_wv",     REAL, INPUT,       CONTINUOUS, NONE,       0.0,    "N",      NO_VR,    "Disturbance force along body v") \
X(VR_M_wr,    16, "M_wr",     REAL, INPUT,       CONTINUOUS, NONE,       0.0,    "N.m",    NO_VR,    "Disturbance yaw moment") \
X(VR_m,       17, "m",        REAL, PARAMETER,   FIXED,      EXACT,      0.585,  "kg",     NO_VR,    "Mass (paper)") \
X(VR_J,       18, "J",        REAL, PARAMETER,   FIXED,      EXACT,      0.01,   "kg.m2",  NO_VR,    "Yaw moment of inertia (paper)") \
X(VR_a,       19, "a",        REAL, PARAMETER,   FIXED,      EXACT,      0.14,   "m",      NO_VR,    "Arm from the centre of mass to the rudder (paper)") \
X(VR_b_f,     20, "b_f",      REAL, PARAMETER,   FIXED,      EXACT,      1.0,    "",       NO_VR,    "Thrust force scaling [assumed]") \
X(VR_d_u,     21, "d_u",      REAL, PARAMETER,   FIXED,      EXACT,      0.10,   "N.s/m",  NO_VR,    "Viscous surge friction [assumed]") \
X(VR_d_v,     22, "d_v",      REAL, PARAMETER,   FIXED,      EXACT,      0.20,   "N.s/m",  NO_VR,    "Viscous sway friction [assumed]") \
X(VR_d_r,     23, "d_r",      REAL, PARAMETER,   FIXED,      EXACT,      0.005,  "N.m.s",  NO_VR,    "Viscous yaw friction [assumed]") \
X(VR_d_us,    24, "d_us",     REAL, PARAMETER,   FIXED,      EXACT,      0.01,   "N",      NO_VR,    "Coulomb surge friction [assumed]") \
X(VR_d_vs,    25, "d_vs",     REAL, PARAMETER,   FIXED,      EXACT,      0.01,   "N",      NO_VR,    "Coulomb sway friction [assumed]") \
X(VR_d_rs,    26, "d_rs",     REAL, PARAMETER,   FIXED,      EXACT,      0.0005, "N.m",    NO_VR,    "Coulomb yaw friction [assumed]") \
X(VR_x0,      27, "x0",       REAL, PARAMETER,   FIXED,      EXACT,      0.0,    "m",      NO_VR,    "Initial x") \
X(VR_y0,      28, "y0",       REAL, PARAMETER,   FIXED,      EXACT,      0.0,    "m",      NO_VR,    "Initial y") \
X(VR_theta0,  29, "theta0",   REAL, PARAMETER,   FIXED,      EXACT,      0.0,    "rad",    NO_VR,    "Initial heading") \
X(VR_u0,      30, "u0",       REAL, PARAMETER,   FIXED,      EXACT,      0.0,    "m/s",    NO_VR,    "Initial surge velocity") \
X(VR_v0,      31, "v0",       REAL, PARAMETER,   FIXED,      EXACT,      0.0,    "m/s",    NO_VR,    "Initial sway velocity") \
X(VR_r0,      32, "r0",       REAL, PARAMETER,   FIXED,      EXACT,      0.0,    "rad/s",  NO_VR,    "Initial yaw rate") \
X(VR_limits,  33, "actuator_limits", BOOL, PARAMETER, FIXED,  EXACT,      0.0,    "",       NO_VR,    "Clamp T to [T_min, T_max] and delta to [-delta_max, delta_max]") \
X(VR_T_min,   34, "T_min",    REAL, PARAMETER,   FIXED,      EXACT,      0.0,    "N",      NO_VR,    "Lowest thrust when actuator_limits is on") \
X(VR_T_max,   35, "T_max",    REAL, PARAMETER,   FIXED,      EXACT,      2.0,    "N",      NO_VR,    "Highest thrust when actuator_limits is on") \
X(VR_delta_max, 36, "delta_max", REAL, PARAMETER, FIXED,     EXACT,      0.5,    "rad",    NO_VR,    "Largest rudder angle when actuator_limits is on") \
X(VR_sign_eps, 37, "sign_epsilon", REAL, PARAMETER, FIXED,   EXACT,      0.0,    "",       NO_VR,    "Width of tanh(z/eps) standing in for sign(z) in the Coulomb terms; 0 = exact sign") \
X(VR_h,       38, "h_internal", REAL, PARAMETER, FIXED,      EXACT,      1e-4,   "s",      NO_VR,    "Largest internal RK4 step in co-simulation") \
X(VR_z_u,     39, "z_u",      REAL, LOCAL,       CONTINUOUS, CALCULATED, 1.0,    "",       NO_VR,    "Friction-mode indicator of u: mode*u while it moves, d_us - |other forces| at rest; 1 without Coulomb friction") \
X(VR_z_v,     40, "z_v",      REAL, LOCAL,       CONTINUOUS, CALCULATED, 1.0,    "",       NO_VR,    "Friction-mode indicator of v: mode*v while it moves, d_vs - |other forces| at rest; 1 without Coulomb friction") \
X(VR_z_r,     41, "z_r",      REAL, LOCAL,       CONTINUOUS, CALCULATED, 1.0,    "",       NO_VR,    "Friction-mode indicator of r: mode*r while it moves, d_rs - |other forces| at rest; 1 without Coulomb friction")

/* What each output and state derivative depends on directly (eq. 3), among the continuous states
 * and the inputs: the model descriptions' Dependencies (so an importer sees no feedthrough from
 * an input to the positions, velocities and heading, and no false algebraic loop).
 * D(variable, "names it depends on") */
#define MODEL_DEPENDENCIES(D) \
D(VR_x,     "x") \
D(VR_y,     "y") \
D(VR_theta, "theta") \
D(VR_u,     "u") \
D(VR_v,     "v") \
D(VR_r,     "r") \
D(VR_x_dot, "theta u v") \
D(VR_y_dot, "theta u v") \
D(VR_u_dot, "u v r T delta F_wu") \
D(VR_v_dot, "u v r T delta F_wv") \
D(VR_r_dot, "r T delta M_wr")

/* The states the FMU sets at events (a friction mode that ends sets its velocity to exactly 0):
 * declared reinit="true" in model exchange. */
#define REINIT_STATES "u v r"

#define NO_VR (-1)

typedef enum {
#define ACV_VR_ENUM(vr_name, vr, ...) vr_name = vr,
    MODEL_VARIABLES(ACV_VR_ENUM)
#undef ACV_VR_ENUM
    VR_COUNT
} ValueReference;

#define NUM_STATES 6
#define NUM_EVENT_INDICATORS 3

#endif

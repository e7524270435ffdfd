/* control/sliding_mode.py's controllers (the FxTSMC of eqs. (12)-(21), the finite-time TSMC and the
 * boundary-layer SMC), the guidance of eqs. (4)-(9) and the references of control/references.py, in C,
 * operation for operation: the same libm calls in the same order, so a step gives the Python
 * controller's commands bit for bit (tests/test_native_loop.py compares them). Python floats are C
 * doubles; `a * b + c` rounds twice in both (compiled with -ffp-contract=off). */
#include <float.h>
#include <math.h>

#include "acv_native.h"

static const double ACV_PI = 3.141592653589793;  /* math.pi */

typedef struct { double hi, lo; } dlen;

static dlen dl_fast_sum(double a, double b) { double x = a + b; dlen r = {x, (a - x) + b}; return r; }
static dlen dl_mul(double x, double y) { double z = x * y; dlen r = {z, fma(x, y, -z)}; return r; }

/* CPython's vector_norm (Modules/mathmodule.c) for two values: lossless scaling, exact squares,
 * compensated sums and one differential correction of the square root. */
static double vector_norm2(double a, double b, double max) {
    int max_e;
    double vec[2] = {a, b}, csum = 1.0, frac1 = 0.0, frac2 = 0.0, x, h, scale;
    dlen pr, sm;
    if (max == 0.0) return max;
    frexp(max, &max_e);
    if (max_e < -1023) return DBL_MIN * vector_norm2(a / DBL_MIN, b / DBL_MIN, max / DBL_MIN);
    scale = ldexp(1.0, -max_e);
    for (int i = 0; i < 2; i++) {
        x = vec[i] * scale;
        pr = dl_mul(x, x);
        sm = dl_fast_sum(csum, pr.hi);
        csum = sm.hi;
        frac1 += pr.lo;
        frac2 += sm.lo;
    }
    h = sqrt(csum - 1.0 + (frac1 + frac2));
    pr = dl_mul(-h, h);
    sm = dl_fast_sum(csum, pr.hi);
    csum = sm.hi;
    frac1 += pr.lo;
    frac2 += sm.lo;
    x = csum - 1.0 + (frac1 + frac2);
    h += x / (2.0 * h);
    return h / scale;
}

double acv_py_hypot(double x, double y) {
    double a = fabs(x), b = fabs(y), max = 0.0;
    if (a > max) max = a;
    if (b > max) max = b;
    if (isinf(max)) return max;
    if (isnan(a) || isnan(b)) return NAN;
    return vector_norm2(a, b, max);
}

void acv_reference(const acv_ref *ref, double t, double out[6]) {
    const double *p = ref->p;
    if (ref->type == REF_PAPER) {  /* PaperReference: A = p[0], w = p[1] */
        double a = p[0], w = p[1], s = sin(w * t), c = cos(w * t);
        out[0] = a / w * (1.0 - c);
        out[1] = a / w * s;
        out[2] = a * s;
        out[3] = a * c;
        out[4] = a * w * c;
        out[5] = -a * w * s;
    } else if (ref->type == REF_CIRCLE) {  /* CircleReference: R, w, phase, cx, cy */
        double r = p[0], w = p[1], a = w * t + p[2], c = cos(a), s = sin(a);
        out[0] = p[3] + r * c;
        out[1] = p[4] + r * s;
        out[2] = -r * w * s;
        out[3] = r * w * c;
        out[4] = -r * w * w * c;
        out[5] = -r * w * w * s;
    } else {  /* FigureEightReference: A, B, w, cx, cy */
        double a = p[0], b = p[1], w = p[2];
        double s1 = sin(w * t), c1 = cos(w * t), s2 = sin(2.0 * w * t), c2 = cos(2.0 * w * t);
        out[0] = p[3] + a * s1;
        out[1] = p[4] + 0.5 * b * s2;
        out[2] = a * w * c1;
        out[3] = b * w * c2;
        out[4] = -a * w * w * s1;
        out[5] = -2.0 * b * w * w * s2;
    }
}

/* Python's float power for a base >= 0: 1 where it raises (an overflow). */
static int py_pow(double base, double power, double *out) {
    *out = pow(base, power);
    return isinf(*out) && isfinite(base);
}

/* g(z) of control.surfaces, the integrand of (12) and the reaching law (13). */
static int law_integrand(const acv_smc *c, double e, double *g) {
    double p1, p2;
    if (c->law == LAW_FIXED_TIME) {
        double mag = fabs(e);
        if (py_pow(mag, c->law_g1, &p1) || py_pow(mag, c->law_g2, &p2)) return 1;
        *g = c->law_a * p1 + c->law_b * p2;
        if (!(e >= 0.0)) *g = -*g;
        return 0;
    }
    if (c->law == LAW_FINITE_TIME) {  /* beta sig^{p/q}(e) */
        if (e == 0.0) { *g = c->law_b * 0.0; return 0; }
        if (py_pow(fabs(e), c->law_g2, &p2)) return 1;
        *g = c->law_b * copysign(p2, e);
        return 0;
    }
    *g = c->law_a * e;  /* boundary layer: lambda e */
    return 0;
}

static int law_reaching(const acv_smc *c, double s, double *g) {
    if (c->law != LAW_BOUNDARY_LAYER) return law_integrand(c, s, g);
    double q = s / c->law_g1, lo;
    lo = q < 1.0 ? q : 1.0;                       /* min(1.0, q) */
    *g = c->law_b * (lo > -1.0 ? lo : -1.0);      /* eta * max(-1.0, ...) */
    return 0;
}

static double sgm(const acv_smc *c, double s) { return c->sigma * tanh(0.5 * c->gamma * s); }  /* eq. (21) */
static double sign_of(double z) { return z > 0.0 ? 1.0 : (z < 0.0 ? -1.0 : 0.0); }

static double py_atan2(double y, double x) { return atan2(y, x); }  /* Python's for finite values */

/* (T_eq, delta_eq) of control.allocation. */
static void allocate(const acv_smc *c, double fx, double fy, double r, double bearing, double *t, double *d) {
    if (c->allocation == ALLOC_PAPER) {
        double magnitude = acv_py_hypot(fx, fy) / c->b_f;
        if (fx == 0.0) {
            *t = magnitude;
            *d = fy != 0.0 ? copysign(ACV_PI / 2, fy) : 0.0;
        } else {
            *t = copysign(magnitude, fx);
            *d = atan(fy / fx);
        }
    } else if (c->allocation == ALLOC_VECTORED) {
        *t = acv_py_hypot(fx, fy) / c->b_f;
        *d = py_atan2(fy, fx);
    } else {
        double q = fx / c->b_f;
        *t = (0.0 > q ? 0.0 : q) + c->turn_thrust * 0.5 * (1.0 - cos(bearing));
        *d = -c->heading_gain * bearing + c->yaw_damping * r;
    }
}

int acv_smc_step(acv_smc *c, const double st[6], const double ref[6], double max_thrust, double row[ACV_ROW]) {
    const double x = st[0], y = st[1], theta = st[2], u = st[3], v = st[4], r = st[5];
    /* guidance, eqs. (4)-(9) */
    const double x_e = x - ref[0], y_e = y - ref[1];
    const double tx = tanh(c->k_x * x_e / c->l_x), ty = tanh(c->k_y * y_e / c->l_y);
    const double w_x = ref[2] - c->l_x * tx, w_y = ref[3] - c->l_y * ty;
    const double co = cos(theta), si = sin(theta);
    const double u_d = co * w_x + si * w_y, v_d = -si * w_x + co * w_y;
    const double x_dot = co * u - si * v, y_dot = si * u + co * v;
    const double wx_dot = ref[4] - c->k_x * (1.0 - tx * tx) * (x_dot - ref[2]);
    const double wy_dot = ref[5] - c->k_y * (1.0 - ty * ty) * (y_dot - ref[3]);
    const double ud_dot = r * v_d + co * wx_dot + si * wy_dot, vd_dot = -r * u_d - si * wx_dot + co * wy_dot;
    /* surfaces (12), equivalent control (17)-(18) */
    const double e_u = u - u_d, e_v = v - v_d, s1 = e_u + c->i1, s2 = e_v + c->i2;
    double ge_u, ge_v, gs1, gs2, t_eq, d_eq, t_r = 0.0, d_r = 0.0;
    if (law_integrand(c, e_u, &ge_u) || law_integrand(c, e_v, &ge_v) || law_reaching(c, s1, &gs1)
        || law_reaching(c, s2, &gs2)) return 1;
    double fx = c->d_us * sign_of(u) + c->d_u * u - c->m * v * r + c->m * ud_dot - c->m * (ge_u + gs1);
    double fy = c->d_vs * sign_of(v) + c->d_v * v + c->m * u * r + c->m * vd_dot - c->m * (ge_v + gs2);
    if (c->force_reaching && c->sigmoid_switching) {
        const double fx0 = fx, fy0 = fy;
        fx = fx0 - c->b_f * c->k_T * sgm(c, s1);
        fy = fy0 - c->k_delta * acv_py_hypot(fx0, fy0) * sgm(c, s2);
    }
    const double bearing = py_atan2(v_d, u_d);
    allocate(c, fx, fy, r, bearing, &t_eq, &d_eq);
    if (!c->force_reaching && c->sigmoid_switching) {  /* eqs. (19)-(20) */
        t_r = -c->k_T * sgm(c, s1);
        d_r = -c->k_delta * sgm(c, s2);
    }
    double thrust = t_eq + t_r, delta = d_eq + d_r;
    int t_clip = 0, d_clip = 0;
    if (c->limits_enabled) {  /* vehicle_model.ActuatorLimits.apply */
        t_clip = thrust > c->T_max ? 1 : (thrust < 0.0 ? -1 : 0);
        d_clip = delta > c->delta_max ? 1 : (delta < -c->delta_max ? -1 : 0);
        double a = 0.0 > thrust ? 0.0 : thrust, b = -c->delta_max > delta ? -c->delta_max : delta;
        thrust = c->T_max < a ? c->T_max : a;
        delta = c->delta_max < b ? c->delta_max : b;
    }
    if (!(fabs(thrust) <= max_thrust && fabs(delta) < INFINITY)) return 1;  /* closed_loop.check_command */
    if (!(t_clip > 0 && 0 > ge_u) && !(t_clip < 0 && 0 < ge_u)) c->i1 += c->dt * ge_u;
    if (c->allocation != ALLOC_HEADING && !(d_clip > 0 && 0 > ge_v) && !(d_clip < 0 && 0 < ge_v))
        c->i2 += c->dt * ge_v;
    for (int i = 0; i < 6; i++)
        if (!isfinite(st[i])) return 1;
    if (!isfinite(u_d) || !isfinite(v_d) || !isfinite(s1) || !isfinite(s2) || !isfinite(bearing)) return 1;
    /* the tick's row (closed_loop.ClosedLoop.fill_row), but for t, lateness and compute time */
    for (int i = 0; i < 6; i++) row[ROW_X + i] = st[i];
    row[ROW_X_D] = ref[0]; row[ROW_Y_D] = ref[1]; row[ROW_U_D] = u_d; row[ROW_V_D] = v_d;
    row[ROW_X_E] = x_e; row[ROW_Y_E] = y_e; row[ROW_E_U] = e_u; row[ROW_E_V] = e_v;
    row[ROW_S1] = s1; row[ROW_S2] = s2; row[ROW_HEADING_D] = theta + bearing; row[ROW_E_HEADING] = -bearing;
    row[ROW_THRUST] = thrust; row[ROW_DELTA] = delta;
    return 0;
}

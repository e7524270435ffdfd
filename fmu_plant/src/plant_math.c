/* See plant_math.h. sin and cos: Cody-Waite reduction by pi/2 split in three parts (the first two
 * of 33 bits, so k * part is exact for |k| < 2^20, |x| < 1.6e6 rad; beyond, the reduction error
 * grows as |x| * 2^-53), then Taylor polynomials on |r| <= pi/4, where the first omitted term is
 * below 1e-19. tanh: from expm1, itself 2^k * exp(r) - 1 with |r| <= ln2 / 2 and a Taylor
 * polynomial for exp(r) and expm1(r). The constants are pi/2, 2/pi, ln 2 and 1/ln 2, split and
 * rounded from high-precision values. */
#include "plant_math.h"

#include <stdint.h>
#include <string.h>

static const double PIO2_1 = 1.5707963267341256;     /* pi/2, first 33 bits */
static const double PIO2_2 = 6.077100506303966e-11;  /* the next 33 bits */
static const double PIO2_3 = 2.0222662487959506e-21; /* the rest, rounded */
static const double TWO_OVER_PI = 0.6366197723675814;
static const double LN2_HI = 0.6931471806019545;     /* ln 2, first 32 bits */
static const double LN2_LO = -4.2009150726810846e-11;
static const double INV_LN2 = 1.4426950408889634;

int pm_isfinite(double x) { return x - x == 0.0; }

double pm_fabs(double x) { return x < 0.0 ? -x : x; }

double pm_fmax(double a, double b) {
    if (a != a) return b;
    if (b != b) return a;
    return a > b ? a : b;
}

double pm_floor_nonneg(double x) {
    if (!(x < 4503599627370496.0)) return x;  /* 2^52 and beyond (or NaN): already whole; no int64 cast */
    const double t = (double)(int64_t)x;
    return t > x ? t - 1.0 : t;
}

static double round_half_away(double x) { return (double)(int64_t)(x + (x >= 0.0 ? 0.5 : -0.5)); }

/* sin(r) and cos(r) for |r| <= pi/4 + a little */
static void kernel(double r, double *s, double *c) {
    const double z = r * r;
    *s = r + r * z * (-1.0 / 6 + z * (1.0 / 120 + z * (-1.0 / 5040 + z * (1.0 / 362880 + z * (-1.0 / 39916800
         + z * (1.0 / 6227020800.0 + z * (-1.0 / 1307674368000.0 + z * (1.0 / 355687428096000.0))))))));
    *c = 1.0 + z * (-0.5 + z * (1.0 / 24 + z * (-1.0 / 720 + z * (1.0 / 40320 + z * (-1.0 / 3628800
         + z * (1.0 / 479001600 + z * (-1.0 / 87178291200.0 + z * (1.0 / 20922789888000.0 + z * (-1.0
         / 6402373705728000.0)))))))));
}

void pm_sincos(double x, double *s, double *c) {
    double k, r, ks, kc;
    int quadrant;
    if (!pm_isfinite(x)) {
        *s = *c = x - x;  /* NaN */
        return;
    }
    k = round_half_away(x * TWO_OVER_PI);
    r = ((x - k * PIO2_1) - k * PIO2_2) - k * PIO2_3;
    kernel(r, &ks, &kc);
    quadrant = (int)((int64_t)k & 3);
    switch (quadrant) {
        case 0: *s = ks; *c = kc; break;
        case 1: *s = kc; *c = -ks; break;
        case 2: *s = -ks; *c = -kc; break;
        default: *s = -kc; *c = ks; break;
    }
}

double pm_sin(double x) {
    double s, c;
    pm_sincos(x, &s, &c);
    return s;
}

double pm_cos(double x) {
    double s, c;
    pm_sincos(x, &s, &c);
    return c;
}

static double two_to(int k) { /* 2^k for -1022 <= k <= 1023 */
    const uint64_t bits = (uint64_t)(k + 1023) << 52;
    double out;
    memcpy(&out, &bits, sizeof(out));
    return out;
}

/* e^r - 1 for |r| <= ln2 / 2 (either sign): Taylor to r^14, the first omitted term below 1e-19 */
static double expm1_small(double r) {
    return r * (1.0 + r * (1.0 / 2 + r * (1.0 / 6 + r * (1.0 / 24 + r * (1.0 / 120 + r * (1.0 / 720 + r * (1.0 / 5040
           + r * (1.0 / 40320 + r * (1.0 / 362880 + r * (1.0 / 3628800 + r * (1.0 / 39916800
           + r * (1.0 / 479001600 + r * (1.0 / 6227020800.0 + r * (1.0 / 87178291200.0))))))))))))));
}

/* e^y - 1 for 0 <= y <= 40, without cancellation near 0 */
static double expm1_pos(double y) {
    double k, r;
    if (y <= 0.34657359027997264) return expm1_small(y);  /* ln2 / 2 */
    k = round_half_away(y * INV_LN2);
    r = (y - k * LN2_HI) - k * LN2_LO;
    return two_to((int)k) * (1.0 + expm1_small(r)) - 1.0;
}

double pm_tanh(double x) {
    const double a = pm_fabs(x);
    double em, t;
    if (a != a) return x;
    if (a > 20.0) t = 1.0;  /* 1 - tanh(20) < 1e-17: 1 in double */
    else {
        em = expm1_pos(2.0 * a);
        t = em / (em + 2.0);
    }
    return x < 0.0 ? -t : t;
}

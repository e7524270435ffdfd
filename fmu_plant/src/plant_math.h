/* The few elementary functions the plant needs, written here so that the FMU's binary depends on
 * no library at all, not even libm: an importer that rebuilds it from sources/ with a plain C
 * compiler (fmpy's build links nothing) gets a binary that loads anywhere. Accurate to a few
 * units in the last place (tests/test_fmu_standards.py compares them with the C library's). */
#ifndef ACV_PLANT_MATH_H
#define ACV_PLANT_MATH_H

double pm_sin(double x);
double pm_cos(double x);
/* sin and cos of one angle, from one argument reduction */
void pm_sincos(double x, double *s, double *c);
double pm_tanh(double x);
double pm_fabs(double x);
double pm_fmax(double a, double b);
/* floor for 0 <= x < 2^62 (the only range the model asks for) */
double pm_floor_nonneg(double x);
/* non-zero when x is neither NaN nor infinite */
int pm_isfinite(double x);

#endif

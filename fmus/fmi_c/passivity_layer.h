/*
 * What the passivity layers (docs/design.md §3.9: PSPM, TDPA, WaveVariables, and a layer from
 * `telecosim new layer`) share, once: the energy of the device spring, the damping a step harvests,
 * the most a held force can take over the next step, and the budget parameters' rule. Included after
 * fmu.h by a layer's model.c; the contract's vectors are SIZE_x_M long.
 */
#ifndef PASSIVITY_LAYER_H
#define PASSIVITY_LAYER_H

#include <math.h>
#include "fmu.h"

/* 1/2 |a - b|^2_K = sum_i K_i (a_i - b_i)^2 / 2 */
static inline double layer_spring_energy(const double *k, const double *a, const double *b)
{
    double s = 0.0;
    int i;
    for (i = 0; i < SIZE_x_M; i++)
        s += 0.5 * k[i] * (a[i] - b[i]) * (a[i] - b[i]);
    return s;
}

/* The damping harvest of the device's step from x_prev to x: sum_i B_i dx_i^2 / h, a lower bound of its
 * true loss int B v^2 dt (Cauchy-Schwarz: (int v dt)^2 <= h int v^2 dt; §3.2). */
static inline double layer_harvest(const double *damping, const double *x, const double *x_prev, double h)
{
    double s = 0.0;
    int i;
    for (i = 0; i < SIZE_x_M; i++) {
        const double dx = x[i] - x_prev[i];
        s += damping[i] * dx * dx / h;
    }
    return s;
}

/* The most a force f held over the next step of length h can take out of E_L whatever the displacement,
 * the harvest counted: per axis -f dx + B dx^2 / h >= -h f^2 / (4 B), so sum_i h f_i^2 / (4 B_i)
 * (INFINITY for a force on an axis without damping; §3.10). */
static inline double layer_step_cost(const double *f, const double *damping, double h)
{
    double s = 0.0;
    int i;
    for (i = 0; i < SIZE_x_M; i++) {
        if (f[i] == 0.0)
            continue;
        if (damping[i] <= 0.0)
            return INFINITY;
        s += h * f[i] * f[i] / (4.0 * damping[i]);
    }
    return s;
}

/* The budget parameters: 0 <= E_min <= E_init <= E_max (a layer without a cap passes INFINITY). */
static inline int layer_check_budget(ModelInstance *inst, double E_min, double E_init, double E_max)
{
    int ok = fmu_check(inst, E_min >= 0, "parameter E_min = %g must be >= 0", E_min);
    ok &= fmu_check(inst, E_init >= E_min, "parameter E_init = %g must be >= E_min = %g", E_init, E_min);
    ok &= fmu_check(inst, E_max >= E_init, "parameter E_max = %g must be >= E_init = %g", E_max, E_init);
    return ok;
}

#endif

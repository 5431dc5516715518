/*
 * MasterDevice: 4 decoupled axes  m x'' = -b x' - k (x - y_bar) + tau_h + f_layer   (eqs 7, 11 with C = 0;
 * f_layer: the additive force of a passivity layer, docs/design.md §3.9)
 *
 * Per axis the state z = (x, v) obeys z' = A z + g u with u = tau_h + k y_bar + f_layer held over the step,
 * A = [[0, 1], [-k/m, -b/m]], g = [0, 1/m]. The exact discretization is
 *   z(t+h) = Phi z(t) + Gamma u,   [[Phi, Gamma], [0, 1]] = expm([[A, g], [0, 0]] h),
 * the 3x3 exponential computed by scaling and squaring with a Taylor series, once per step size.
 */
#include <math.h>
#include <string.h>
#include "fmu.h"

#define N SIZE_x_M

typedef struct {
    double h;               /* step size the matrices below are for (0: not computed) */
    double phi[N][2][2];
    double gamma[N][2];
} ModelState;

const size_t model_state_size = sizeof(ModelState);

static void matmul3(const double a[3][3], const double b[3][3], double c[3][3])
{
    int i, j, k;
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++) {
            double s = 0.0;
            for (k = 0; k < 3; k++)
                s += a[i][k] * b[k][j];
            c[i][j] = s;
        }
}

static double norm_inf3(const double a[3][3])
{
    double best = 0.0;
    int i;
    for (i = 0; i < 3; i++) {
        double row = fabs(a[i][0]) + fabs(a[i][1]) + fabs(a[i][2]);
        if (row > best)
            best = row;
    }
    return best;
}

/* e = expm(a): scale so that ||a / 2^s|| <= 1/2, Taylor series to machine precision, square s times. */
static void expm3(const double a[3][3], double e[3][3])
{
    double x[3][3], term[3][3], tmp[3][3];
    double norm = norm_inf3(a), scale;
    int i, j, k, s = 0;
    if (norm > 0.5)
        s = (int)ceil(log2(norm / 0.5));
    scale = ldexp(1.0, -s);
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++) {
            x[i][j] = a[i][j] * scale;
            term[i][j] = e[i][j] = (i == j) ? 1.0 : 0.0;
        }
    for (k = 1; k <= 30; k++) {
        matmul3(term, x, tmp);
        for (i = 0; i < 3; i++)
            for (j = 0; j < 3; j++) {
                term[i][j] = tmp[i][j] / k;
                e[i][j] += term[i][j];
            }
        if (norm_inf3(term) <= 1e-18 * norm_inf3(e))
            break;
    }
    for (k = 0; k < s; k++) {
        matmul3(e, e, tmp);
        memcpy(e, tmp, sizeof tmp);
    }
}

static void discretize(ModelInstance *inst, double h)
{
    ModelState *st = (ModelState *)inst->model;
    int i;
    for (i = 0; i < N; i++) {
        const double m = inst->v.M[i], b = inst->v.B_M[i], k = inst->v.K_M[i];
        const double a[3][3] = {{0.0, h, 0.0}, {-k / m * h, -b / m * h, h / m}, {0.0, 0.0, 0.0}};
        double e[3][3];
        expm3(a, e);
        st->phi[i][0][0] = e[0][0];
        st->phi[i][0][1] = e[0][1];
        st->phi[i][1][0] = e[1][0];
        st->phi[i][1][1] = e[1][1];
        st->gamma[i][0] = e[0][2];
        st->gamma[i][1] = e[1][2];
    }
    st->h = h;
}

/* Outputs that are functions of the state and the current inputs. */
static void update_outputs(Variables *v)
{
    double ke = 0.0, spring = 0.0, power = 0.0;
    int i;
    for (i = 0; i < N; i++) {
        const double dx = v->x_M[i] - v->y_bar[i];
        v->lambda[i] = v->K_lambda[i] * v->x_M[i];
        v->tau[i] = -v->B_M[i] * v->v_M[i] - v->K_M[i] * dx;
        if (v->f_layer[i] != 0.0)   /* not + 0.0: that turns a recorded -0 into 0 */
            v->tau[i] += v->f_layer[i];
        ke += 0.5 * v->M[i] * v->v_M[i] * v->v_M[i];
        spring += 0.5 * v->K_M[i] * dx * dx;
        power += v->tau_h[i] * v->v_M[i];
    }
    v->kinetic_energy = ke;
    v->spring_energy = spring;
    v->power_human = power;
}

void model_update_outputs(ModelInstance *inst) { update_outputs(&inst->v); }

fmi2Status model_initialize(ModelInstance *inst)
{
    Variables *v = &inst->v;
    int i, ok = 1;
    for (i = 0; i < N; i++) {
        ok &= fmu_check(inst, v->M[i] > 0, "parameter M[%d] = %g must be > 0", i + 1, v->M[i]);
        ok &= fmu_check(inst, v->B_M[i] >= 0, "parameter B_M[%d] = %g must be >= 0", i + 1,
                        v->B_M[i]);
        ok &= fmu_check(inst, v->K_M[i] >= 0, "parameter K_M[%d] = %g must be >= 0", i + 1,
                        v->K_M[i]);
    }
    if (!ok)
        return fmi2Error;
    for (i = 0; i < N; i++) {
        v->x_M[i] = v->x0[i];
        v->v_M[i] = v->v0[i];
    }
    v->work_human = 0.0;
    v->work_layer = 0.0;
    v->energy_dissipated = 0.0;
    ((ModelState *)inst->model)->h = 0.0;
    update_outputs(v);
    return fmi2OK;
}

fmi2Status model_do_step(ModelInstance *inst, double t, double h)
{
    ModelState *st = (ModelState *)inst->model;
    Variables *v = &inst->v;
    double work = 0.0, work_layer = 0.0, dissipated = 0.0;
    int i;
    (void)t;
    if (h != st->h)
        discretize(inst, h);
    for (i = 0; i < N; i++) {
        const double m = v->M[i], k = v->K_M[i], yb = v->y_bar[i], th = v->tau_h[i], fl = v->f_layer[i];
        /* + fl is exact for fl = 0: PSPM's runs are unchanged bit for bit */
        const double x = v->x_M[i], vel = v->v_M[i], u = th + k * yb + fl;
        const double x1 = st->phi[i][0][0] * x + st->phi[i][0][1] * vel + st->gamma[i][0] * u;
        const double v1 = st->phi[i][1][0] * x + st->phi[i][1][1] * vel + st->gamma[i][1] * u;
        /* energy balance of the step (exact for held tau_h, y_bar, f_layer): dKE = W_h + W_layer + W_spring - D */
        const double d_kinetic = 0.5 * m * (v1 - vel) * (v1 + vel);
        const double w_human = th * (x1 - x);
        const double w_layer = fl * (x1 - x);
        const double w_spring = -0.5 * k * (x1 - x) * (x1 + x - 2.0 * yb);
        if (!isfinite(x1) || !isfinite(v1)) {
            fmu_log(inst, fmi2Error, "axis %d diverged at t = %g (x_M = %g, v_M = %g)", i + 1,
                    t + h, x1, v1);
            return fmi2Error;
        }
        work += w_human;
        work_layer += w_layer;
        dissipated += w_human + w_layer + w_spring - d_kinetic;
        v->x_M[i] = x1;
        v->v_M[i] = v1;
    }
    v->work_human += work;
    v->work_layer += work_layer;
    v->energy_dissipated += dissipated;
    update_outputs(v);
    return fmi2OK;
}

/* The spec's closed loop on a Cortex-M4F: the generated float controller against the
 * spec's simulated tissue on the unit-mass axis, integrated exactly (ZOH) in double.
 * CONTROLLER names the generated controller; plant.h (written by firmware/run.py) holds
 * the axis transition, the start and the reference, and tissue.c the tissue's force,
 * printed by CasADi from the law's one definition. Prints every sample as hex bit
 * patterns (exact), then instructions per controller step measured with SysTick under
 * -icount. */
#include <math.h>
#include <stdint.h>
#include "plant.h"

#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)
#define CTL(x) CAT(CONTROLLER, x)
#include CONTROLLER_HEADER

void semihost_write(const char *text);

static void put_hex(char *out, uint64_t v, int digits)
{
    int i;
    for (i = digits - 1; i >= 0; --i) {
        out[i] = "0123456789abcdef"[v & 0xFu];
        v >>= 4;
    }
}

/* the tissue's force at the plant state s = [x, xd(, lag force)] at sample k: indented
 * relative to the surface (hcsynth.physics.surface; SURFACE 0: at rest at 0) */
static double force(const double *s, int k)
{
    const double zero = 0.0;
    const double *arg[3];
    double f = 0.0;
    double *res[1];
    const double x = SURFACE ? s[0] - plant_surface[k][0] : s[0];
    const double xd = SURFACE ? s[1] - plant_surface[k][1] : s[1];
    arg[0] = &x;
    arg[1] = &xd;
    arg[2] = LAG ? &s[2] : &zero;
    res[0] = &f;
    (void)tissue_force(arg, res, 0, 0, 0);
    return f;
}

/* a strain law's elastic response g(x) (qlv: max(x, 0)^beta) */
static double strain(double x)
{
    const double *arg[1];
    double g = 0.0;
    double *res[1];
    arg[0] = &x;
    res[0] = &g;
    (void)tissue_strain(arg, res, 0, 0, 0);
    return g;
}

#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)

static float ys[TIMING_STEPS], rs[TIMING_STEPS];

int main(void)
{
    CTL(_state) s;
    double ps[NS];
    double hist[DELAY + 1];  /* the commands applied, newest at k % (DELAY + 1) */
    char line[40];
    int k, i, j;
    uint32_t t0, t1, t2;
    for (i = 0; i < NS; ++i) {
        ps[i] = plant_s0[i];
    }
    for (i = 0; i <= DELAY; ++i) {
        hist[i] = 0.0;
    }
    for (k = 0; k < STEPS; ++k) {
        const double t = k * TS;
        const double r = t >= STEP_TIME ? R_FINAL : R_INITIAL;
        const double f = force(ps, k);
        float u;
        uint32_t ub;
        uint64_t fb;
        const double y = f + SENSOR_BIAS;
        if (k == 0) {
            CTL(_init)(&s, (float)y);
        }
        u = CTL(_step)(&s, (float)y, (float)r);
        if (k < TIMING_STEPS) {
            ys[k] = (float)y;
            rs[k] = (float)r;
        }
        hist[k % (DELAY + 1)] = (double)u;
        {
            /* exact ZOH over the sample, U held: s = E s + e U, summed in the order of
             * hcsynth.physics.axis.advance; the plant receives the command of DELAY samples ago */
            const double U = ROBOT_GAIN * hist[(k + 1) % (DELAY + 1)];
            double next[NS];
            for (i = 0; i < NS; ++i) {
                double acc = plant_E[i][0] * ps[0];
                for (j = 1; j < NS; ++j) {
                    acc += plant_E[i][j] * ps[j];
                }
                next[i] = acc + plant_e[i] * U;
            }
            if (STRAIN) {  /* the strain's share, as hcsynth.physics.axis.StrainInput adds it (at the indentation) */
                const double x0 = SURFACE ? ps[0] - plant_surface[k][0] : ps[0];
                const double x1 = SURFACE ? next[0] - plant_surface[k + 1][0] : next[0];
                next[NS - 1] = next[NS - 1] + (STRAIN_A0 * strain(x0) + STRAIN_A1 * strain(x1));
            }
            if (LAG_SURFACE) {  /* a moving surface's share of the force state (hcsynth.physics.axis.SurfaceInput) */
                next[NS - 1] = next[NS - 1] - (SURF_A0 * plant_surface[k][0] + SURF_A1 * plant_surface[k + 1][0]);
            }
            for (i = 0; i < NS; ++i) {
                ps[i] = next[i];
            }
        }
        __builtin_memcpy(&ub, &u, sizeof ub);
        __builtin_memcpy(&fb, &f, sizeof fb);
        put_hex(line, fb, 16);
        line[16] = ' ';
        put_hex(line + 17, ub, 8);
        line[25] = '\n';
        line[26] = '\0';
        semihost_write(line);
    }
    /* instructions per step: SysTick counts the 25 MHz CPU clock of the virtual time, and
     * under -icount shift=0 every instruction takes 1 ns: 40 instructions a tick */
    SYST_RVR = 0xFFFFFFu;
    SYST_CVR = 0u;
    SYST_CSR = 5u;
    CTL(_init)(&s, ys[0]);
    t0 = SYST_CVR;
    for (k = 0; k < TIMING_STEPS; ++k) {
        __asm__ volatile("" ::: "memory");
    }
    t1 = SYST_CVR;
    for (k = 0; k < TIMING_STEPS; ++k) {
        volatile float sink = CTL(_step)(&s, ys[k], rs[k]);
        (void)sink;
    }
    t2 = SYST_CVR;
    put_hex(line, (uint64_t)((t0 - t1) & 0xFFFFFFu), 8);
    line[8] = ' ';
    put_hex(line + 9, (uint64_t)((t1 - t2) & 0xFFFFFFu), 8);
    line[17] = ' ';
    put_hex(line + 18, (uint64_t)TIMING_STEPS, 8);
    line[26] = '\n';
    line[27] = '\0';
    semihost_write("ticks ");
    semihost_write(line);
    return 0;
}

/* The paper's closed loop on a Cortex-M4F: the generated float controller against a
 * Hunt-Crossley tissue on the unit-mass axis, integrated exactly (ZOH) in double.
 * CONTROLLER names the generated controller; plant.h (written by the test) holds the
 * tissue, the ZOH matrix and the reference. Prints every sample as hex bit patterns
 * (exact), then instructions per controller step measured with SysTick under -icount. */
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

static double force(double x, double xd)
{
    double f;
    if (x <= 0.0) {
        return 0.0;
    }
    f = TISSUE_K * pow(x, TISSUE_BETA) + TISSUE_LAMBDA * pow(x, TISSUE_BETA) * xd;
    return f > 0.0 ? f : 0.0;
}

#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)

static float ys[TIMING_STEPS], rs[TIMING_STEPS];

int main(void)
{
    CTL(_state) s;
    double x = X0, xd = 0.0;
    char line[40];
    int k;
    uint32_t t0, t1, t2;
    for (k = 0; k < STEPS; ++k) {
        const double t = k * TS;
        const double r = t >= STEP_TIME ? R_FINAL : R_INITIAL;
        const double f = force(x, xd);
        float u;
        uint32_t ub;
        uint64_t fb;
        if (k == 0) {
            CTL(_init)(&s, (float)f);
        }
        u = CTL(_step)(&s, (float)f, (float)r);
        if (k < TIMING_STEPS) {
            ys[k] = (float)f;
            rs[k] = (float)r;
        }
        {
            const double x1 = E00 * x + E01 * xd + E02 * (double)u;
            const double v1 = E10 * x + E11 * xd + E12 * (double)u;
            x = x1;
            xd = v1;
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

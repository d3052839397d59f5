/* Minimal Cortex-M4F start-up for QEMU's mps2-an386: vector table, .data/.bss set-up,
 * FPU enable, semihosting output and exit. No vendor SDK. */
#include <stdint.h>

extern uint32_t _stack_top, _data_load, _data_start, _data_end, _bss_start, _bss_end;
int main(void);
void reset_handler(void);
static void fault_handler(void);

__attribute__((section(".vectors"), used)) static const void *const vectors[16] = {
    &_stack_top, (const void *)reset_handler, (const void *)fault_handler, (const void *)fault_handler,
    (const void *)fault_handler, (const void *)fault_handler, (const void *)fault_handler, 0, 0, 0, 0,
    (const void *)fault_handler, (const void *)fault_handler, 0, (const void *)fault_handler,
    (const void *)fault_handler,
};

static int semihost(int op, const void *arg)
{
    register int r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

void semihost_write(const char *text)
{
    semihost(0x04, text); /* SYS_WRITE0 */
}

void semihost_exit(int ok)
{
    semihost(0x18, (const void *)(ok ? 0x20026 : 0x20024)); /* SYS_EXIT: ApplicationExit / RunTimeErrorUnknown */
    for (;;) {
    }
}

static void fault_handler(void)
{
    semihost_write("fault\n");
    semihost_exit(0);
}

void reset_handler(void)
{
    uint32_t *src = &_data_load, *dst = &_data_start;
    while (dst < &_data_end) {
        *dst++ = *src++;
    }
    for (dst = &_bss_start; dst < &_bss_end; ++dst) {
        *dst = 0u;
    }
    *(volatile uint32_t *)0xE000ED88u |= 0xFu << 20; /* CPACR: full access to CP10, CP11 (the FPU) */
    __asm__ volatile("dsb\n\tisb");
    semihost_exit(main() == 0);
}

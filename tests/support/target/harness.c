/* fogen bare-metal harness: fault reporting, stack measurement, exit. */
#include <stdint.h>

#include "fogen_target.h"
#include "semihost.h"

void fgt_fault_report(const uint32_t *frame, uint32_t ipsr) __attribute__((noreturn));

extern uint32_t __stack_limit__[];
extern uint32_t __stack_top[];
extern char __stack_size[];

#define FGT_STACK_PAINT 0xDEADBEEFu

/* System Control Block fault status registers. */
#define FGT_SCB_CFSR  (*(volatile const uint32_t *)0xE000ED28u)
#define FGT_SCB_HFSR  (*(volatile const uint32_t *)0xE000ED2Cu)
#define FGT_SCB_MMFAR (*(volatile const uint32_t *)0xE000ED34u)
#define FGT_SCB_BFAR  (*(volatile const uint32_t *)0xE000ED38u)

uint32_t fgt_stack_high_water(void)
{
    const uint32_t *p = __stack_limit__;
    while (p < __stack_top && *p == FGT_STACK_PAINT) {
        ++p;
    }
    return (uint32_t)((uintptr_t)__stack_top - (uintptr_t)p);
}

uint32_t fgt_stack_size(void)
{
    return (uint32_t)(uintptr_t)__stack_size;
}

void fgt_exit(int status)
{
    fgt_semihost_exit(status);
}

static char *fgt_put_str(char *out, const char *s)
{
    while (*s != '\0') {
        *out++ = *s++;
    }
    return out;
}

static char *fgt_put_hex(char *out, const char *label, uint32_t v)
{
    static const char digits[] = "0123456789abcdef";
    out = fgt_put_str(out, label);
    *out++ = '0';
    *out++ = 'x';
    for (int shift = 28; shift >= 0; shift -= 4) {
        *out++ = digits[(v >> shift) & 0xFu];
    }
    return out;
}

static const char *fgt_exception_name(uint32_t n)
{
    switch (n) {
    case 2: return "NMI";
    case 3: return "HardFault";
    case 4: return "MemManage";
    case 5: return "BusFault";
    case 6: return "UsageFault";
    case 11: return "SVCall";
    case 12: return "DebugMonitor";
    case 14: return "PendSV";
    case 15: return "SysTick";
    default: return n >= 16 ? "IRQ" : "reserved";
    }
}

/* Called from fgt_fault_entry (startup.S) with the stacked exception frame
 * {r0, r1, r2, r3, r12, lr, pc, xpsr}. Does not use stdio: the fault may
 * have come from inside it. */
void fgt_fault_report(const uint32_t *frame, uint32_t ipsr)
{
    char line[256];
    char *p = line;
    uint32_t n = ipsr & 0x1FFu;
    p = fgt_put_str(p, "\nFGT FAULT ");
    p = fgt_put_str(p, fgt_exception_name(n));
    p = fgt_put_hex(p, " exception=", n);
    p = fgt_put_hex(p, " pc=", frame[6]);
    p = fgt_put_hex(p, " lr=", frame[5]);
    p = fgt_put_hex(p, " xpsr=", frame[7]);
    p = fgt_put_hex(p, " cfsr=", FGT_SCB_CFSR);
    p = fgt_put_hex(p, " hfsr=", FGT_SCB_HFSR);
    p = fgt_put_hex(p, " mmfar=", FGT_SCB_MMFAR);
    p = fgt_put_hex(p, " bfar=", FGT_SCB_BFAR);
    *p++ = '\n';
    *p = '\0';
    (void)fgt_semihost(FGT_SYS_WRITE0, line);
    fgt_semihost_exit(FGT_EXIT_FAULT);
}

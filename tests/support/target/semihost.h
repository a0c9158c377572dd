/* fogen bare-metal harness: Arm semihosting calls (target side only).
 *
 * A semihosting call on M-profile is `bkpt 0xAB` with the operation in r0
 * and a pointer to the argument block in r1; the result comes back in r0.
 * QEMU services it when started with
 *   -semihosting-config enable=on,target=native
 */
#ifndef FGT_SEMIHOST_H
#define FGT_SEMIHOST_H

#include <stdint.h>

#define FGT_SYS_OPEN           0x01u
#define FGT_SYS_WRITEC         0x03u
#define FGT_SYS_WRITE0         0x04u
#define FGT_SYS_WRITE          0x05u
#define FGT_SYS_EXIT           0x18u
#define FGT_SYS_EXIT_EXTENDED  0x20u

#define FGT_ADP_STOPPED_APPLICATION_EXIT  0x20026u
#define FGT_ADP_STOPPED_RUNTIME_ERROR     0x20023u

static inline int32_t fgt_semihost(uint32_t op, const void *arg)
{
    register uint32_t r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    return (int32_t)r0;
}

/* Leave the emulator with `status` as the host process exit status.
 * SYS_EXIT_EXTENDED carries the status on AArch32 (QEMU >= 5.x). If the
 * host does not implement it, the call returns and plain SYS_EXIT reports
 * success or failure only (QEMU then exits 0 or 1). */
static inline void fgt_semihost_exit(int status) __attribute__((noreturn));
static inline void fgt_semihost_exit(int status)
{
    uint32_t block[2];
    block[0] = FGT_ADP_STOPPED_APPLICATION_EXIT;
    block[1] = (uint32_t)status;
    (void)fgt_semihost(FGT_SYS_EXIT_EXTENDED, block);
    (void)fgt_semihost(FGT_SYS_EXIT,
                       (const void *)(uintptr_t)(status == 0
                           ? FGT_ADP_STOPPED_APPLICATION_EXIT
                           : FGT_ADP_STOPPED_RUNTIME_ERROR));
    for (;;) {
        __asm__ volatile("wfi");
    }
}

#endif /* FGT_SEMIHOST_H */

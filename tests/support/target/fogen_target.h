/* fogen bare-metal harness: helpers shared by host and target programs.
 *
 * A comparison program includes this header and prints its results with
 * fgt_print_f64 / fgt_print_f32 / fgt_print_int. Each call writes one line
 *
 *     FGT <name> f64 <16 hex digits> <%.17g>
 *     FGT <name> f32 <8 hex digits> <%.9g>
 *     FGT <name> int <decimal>
 *
 * The hex field is the raw IEEE-754 bit pattern, so host and target output
 * can be compared bit for bit (fogen.target.parse_values reads it back).
 * 64-bit values are printed as two 32-bit halves because newlib-nano's
 * printf has no long long support.
 *
 * The same source builds on the host (any C99 compiler) and on the target;
 * the target-only part is guarded by FGT_BARE_METAL, which the harness
 * build defines.
 */
#ifndef FOGEN_TARGET_H
#define FOGEN_TARGET_H

#include <stdint.h>
#include <stdio.h>
#include <string.h>

/* Exit status of a program that took a fault (HardFault etc.). */
#define FGT_EXIT_FAULT 125

static inline uint64_t fgt_bits_f64(double x)
{
    uint64_t u;
    memcpy(&u, &x, sizeof u);
    return u;
}

static inline uint32_t fgt_bits_f32(float x)
{
    uint32_t u;
    memcpy(&u, &x, sizeof u);
    return u;
}

static inline void fgt_print_f64(const char *name, double x)
{
    uint64_t u = fgt_bits_f64(x);
    printf("FGT %s f64 %08lx%08lx %.17g\n", name,
           (unsigned long)(u >> 32), (unsigned long)(u & 0xffffffffu), x);
}

static inline void fgt_print_f32(const char *name, float x)
{
    printf("FGT %s f32 %08lx %.9g\n", name,
           (unsigned long)fgt_bits_f32(x), (double)x);
}

static inline void fgt_print_int(const char *name, long v)
{
    printf("FGT %s int %ld\n", name, v);
}

#ifdef FGT_BARE_METAL
/* Bytes of the main stack touched since reset (the reset handler paints
 * the stack; this finds the deepest overwritten word). */
uint32_t fgt_stack_high_water(void);
/* Size of the stack region in bytes (linker symbol __stack_size). */
uint32_t fgt_stack_size(void);
/* Exit immediately (no stdio flush) with `status` as QEMU's exit status. */
void fgt_exit(int status) __attribute__((noreturn));
#endif

#endif /* FOGEN_TARGET_H */

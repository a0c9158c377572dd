/* fogen bare-metal harness: vector table and reset handler for the QEMU
 * machine mps2-an386 (Cortex-M4 with FPv4-SP FPU).
 *
 * Reset_Handler, in order:
 *   1. loads the main stack pointer (the core already did, from vector 0),
 *   2. enables the FPU (CPACR.CP10/CP11 = full access), dsb/isb, and sets
 *      FPSCR = 0 (round to nearest even, no flush-to-zero, no default NaN:
 *      the same IEEE environment as the host),
 *   3. paints the stack with FGT_STACK_PAINT (for fgt_stack_high_water()),
 *   4. copies .data from its load address in SSRAM1 and zeroes .bss,
 *   5. runs static constructors (__libc_init_array), calls main(0, 0) and
 *      passes its return value to exit(), which flushes stdio and leaves
 *      QEMU through semihosting SYS_EXIT_EXTENDED (see syscalls.c).
 *
 * Every other exception goes to fgt_fault_entry, which hands the stacked
 * frame and IPSR to fgt_fault_report (fault.c): it prints a diagnostic and
 * exits with status FGT_EXIT_FAULT.
 */
        .syntax unified
        .cpu    cortex-m4
        .fpu    fpv4-sp-d16
        .thumb

        .equ    FGT_CPACR, 0xE000ED88
        .equ    FGT_STACK_PAINT, 0xDEADBEEF

/* ---- vector table: 16 system exceptions + 32 external interrupts ---- */
        .section .isr_vector, "a", %progbits
        .align  7
        .global fgt_vectors
        .type   fgt_vectors, %object
fgt_vectors:
        .word   __stack_top             /* 0  initial MSP       */
        .word   Reset_Handler           /* 1  reset             */
        .rept   14                      /* 2..15 NMI .. SysTick */
        .word   fgt_fault_entry
        .endr
        .rept   32                      /* 16..47 IRQ0..IRQ31   */
        .word   fgt_fault_entry
        .endr
        .size   fgt_vectors, . - fgt_vectors

/* ---- reset ---- */
        .section .text.Reset_Handler, "ax", %progbits
        .global Reset_Handler
        .type   Reset_Handler, %function
        .thumb_func
Reset_Handler:
        ldr     r0, =__stack_top
        mov     sp, r0

        /* FPU on: CPACR |= 0xF << 20, then barriers before any FP use */
        ldr     r0, =FGT_CPACR
        ldr     r1, [r0]
        orr     r1, r1, #(0xF << 20)
        str     r1, [r0]
        dsb
        isb
        movs    r0, #0
        vmsr    fpscr, r0

        /* paint [__stack_limit__, sp) */
        ldr     r0, =__stack_limit__
        ldr     r1, =FGT_STACK_PAINT
        mov     r2, sp
1:      cmp     r0, r2
        bhs     2f
        str     r1, [r0], #4
        b       1b
2:
        /* copy .data: [__data_start__, __data_end__) <- __data_load__ */
        ldr     r0, =__data_start__
        ldr     r1, =__data_end__
        ldr     r2, =__data_load__
3:      cmp     r0, r1
        bhs     4f
        ldr     r3, [r2], #4
        str     r3, [r0], #4
        b       3b
4:
        /* zero .bss: [__bss_start__, __bss_end__) */
        ldr     r0, =__bss_start__
        ldr     r1, =__bss_end__
        movs    r2, #0
5:      cmp     r0, r1
        bhs     6f
        str     r2, [r0], #4
        b       5b
6:
        bl      __libc_init_array
        movs    r0, #0                  /* argc */
        movs    r1, #0                  /* argv */
        bl      main
        bl      exit                    /* does not return */
7:      b       7b
        .size   Reset_Handler, . - Reset_Handler
        .ltorg

/* ---- every other exception ---- */
        .section .text.fgt_fault_entry, "ax", %progbits
        .global fgt_fault_entry
        .type   fgt_fault_entry, %function
        .thumb_func
fgt_fault_entry:
        tst     lr, #4                  /* which stack holds the frame? */
        ite     eq
        mrseq   r0, msp
        mrsne   r0, psp
        mrs     r1, ipsr
        b       fgt_fault_report
        .size   fgt_fault_entry, . - fgt_fault_entry

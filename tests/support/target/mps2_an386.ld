/* fogen bare-metal harness: linker script for QEMU mps2-an386.
 *
 * QEMU's AN385/AN386 memory map (hw/arm/mps2.c):
 *   0x00000000 .. 0x003fffff  ZBT SSRAM1   (4 MiB)  code, rodata, .data image
 *   0x20000000 .. 0x203fffff  ZBT SSRAM2&3 (4 MiB)  .data, .bss, heap, stack
 *   0x21000000 .. 0x21ffffff  PSRAM (16 MiB, unused here)
 * The core boots from the vector table at 0x00000000 (VTOR reset value).
 * SSRAM1 is treated as flash: .data is loaded there and copied at reset,
 * as on a real part.
 *
 * The stack sits at the top of SSRAM2&3 and is __stack_size bytes long
 * (default 64 KiB; override with -Wl,--defsym=__stack_size=N). The heap
 * (newlib's malloc, used by stdio) runs from the end of .bss up to the
 * stack limit.
 */
MEMORY
{
    SSRAM1  (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
    SSRAM23 (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}

ENTRY(Reset_Handler)

__stack_size = DEFINED(__stack_size) ? __stack_size : 0x10000;

SECTIONS
{
    .isr_vector :
    {
        KEEP(*(.isr_vector))
    } > SSRAM1

    .text :
    {
        *(.text .text.* .gnu.linkonce.t.*)
        KEEP(*(.init))
        KEEP(*(.fini))
        *(.rodata .rodata.* .gnu.linkonce.r.*)
        . = ALIGN(4);
    } > SSRAM1

    .ARM.extab :
    {
        *(.ARM.extab* .gnu.linkonce.armextab.*)
    } > SSRAM1

    .ARM.exidx :
    {
        __exidx_start = .;
        *(.ARM.exidx* .gnu.linkonce.armexidx.*)
        __exidx_end = .;
    } > SSRAM1

    .preinit_array :
    {
        PROVIDE_HIDDEN(__preinit_array_start = .);
        KEEP(*(.preinit_array*))
        PROVIDE_HIDDEN(__preinit_array_end = .);
    } > SSRAM1

    .init_array :
    {
        PROVIDE_HIDDEN(__init_array_start = .);
        KEEP(*(SORT(.init_array.*)))
        KEEP(*(.init_array*))
        PROVIDE_HIDDEN(__init_array_end = .);
    } > SSRAM1

    .fini_array :
    {
        PROVIDE_HIDDEN(__fini_array_start = .);
        KEEP(*(SORT(.fini_array.*)))
        KEEP(*(.fini_array*))
        PROVIDE_HIDDEN(__fini_array_end = .);
        . = ALIGN(4);
    } > SSRAM1

    .data : ALIGN(4)
    {
        __data_start__ = .;
        *(.data .data.* .gnu.linkonce.d.*)
        . = ALIGN(4);
        __data_end__ = .;
    } > SSRAM23 AT > SSRAM1
    __data_load__ = LOADADDR(.data);

    .bss (NOLOAD) : ALIGN(4)
    {
        __bss_start__ = .;
        *(.bss .bss.* .gnu.linkonce.b.*)
        *(COMMON)
        . = ALIGN(8);
        __bss_end__ = .;
    } > SSRAM23

    __heap_start__ = __bss_end__;
    __stack_top = ORIGIN(SSRAM23) + LENGTH(SSRAM23);
    __stack_limit__ = __stack_top - __stack_size;
    __heap_end__ = __stack_limit__;
    ASSERT(__heap_start__ <= __stack_limit__, "fogen harness: .data + .bss + stack exceed SSRAM2&3")
    PROVIDE(end = __heap_start__);

    /DISCARD/ :
    {
        *(.note.GNU-stack)
    }

    .ARM.attributes 0 : { KEEP(*(.ARM.attributes)) }
}

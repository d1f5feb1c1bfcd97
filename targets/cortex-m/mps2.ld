/* mps2.ld - linker script of the Cortex-M test images for QEMU's mps2-an386 (Cortex-M4F) and mps2-an500
 * (Cortex-M7) boards (targets/README.md). Both boards have 4 MB SSRAM1 at 0x00000000, where QEMU loads
 * the image and the core fetches its vector table (here: the "flash"), and 4 MB SSRAM2/3 at 0x20000000
 * (here: the RAM). The RAM holds .data, .bss (the solver struct) and the stack; no heap. */
ENTRY(reset_handler)

MEMORY
{
    FLASH (rx) : ORIGIN = 0x00000000, LENGTH = 4M
    RAM (rwx)  : ORIGIN = 0x20000000, LENGTH = 4M
}

STACK_SIZE = DEFINED(STACK_SIZE) ? STACK_SIZE : 0x10000; /* 64 kB, painted and measured by startup.c */

SECTIONS
{
    .text : {
        KEEP(*(.vectors))
        *(.text .text.*)
        *(.glue_7 .glue_7t .vfp11_veneer .v4_bx)
    } > FLASH
    .rodata : ALIGN(8) {
        *(.rodata .rodata.*)
    } > FLASH
    .ARM.exidx : { *(.ARM.exidx* .gnu.linkonce.armexidx.*) } > FLASH

    .data : ALIGN(8) {
        __data_start = .;
        *(.data .data.*)
        . = ALIGN(8);
        __data_end = .;
    } > RAM AT > FLASH
    __data_load = LOADADDR(.data);

    .bss (NOLOAD) : ALIGN(8) {
        __bss_start = .;
        *(.bss .bss.* COMMON)
        . = ALIGN(8);
        __bss_end = .;
    } > RAM

    .stack (NOLOAD) : ALIGN(8) {
        __stack_limit = .;
        . += STACK_SIZE;
        __stack_top = .;
    } > RAM

    /DISCARD/ : { *(.init .fini .ctors .dtors .init_array .fini_array .preinit_array) }
}

/* Memory of a typical Cortex-M4F part (256 KiB flash, 64 KiB SRAM), placed where QEMU's
 * mps2-an386 has memory: flash at 0 (ZBT SSRAM1), RAM at 0x20000000. */
MEMORY
{
  FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 256K
  RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 64K
}
ENTRY(Reset_Handler)
__stack_size__ = 8K;

SECTIONS
{
  .text : {
    KEEP(*(.vectors))
    *(.text*)
    *(.rodata*)
    KEEP(*(.init)) KEEP(*(.fini))
    . = ALIGN(4);
  } > FLASH
  .ARM.exidx : { *(.ARM.exidx*) } > FLASH
  __data_load__ = LOADADDR(.data);
  .data : { . = ALIGN(4); __data_start__ = .; *(.data*) . = ALIGN(4); __data_end__ = .; } > RAM AT > FLASH
  .bss (NOLOAD) : { . = ALIGN(4); __bss_start__ = .; *(.bss*) *(COMMON) . = ALIGN(4); __bss_end__ = .; } > RAM
  /* newlib's heap (printf's buffers) runs from `end` up to the stack. */
  . = ALIGN(8);
  end = .;
  __stack_top__ = ORIGIN(RAM) + LENGTH(RAM);
  ASSERT(end + __stack_size__ <= __stack_top__, "gaitcast: RAM overflow (data + bss + 8 KiB stack > 64 KiB)")
}

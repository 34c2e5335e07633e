/* Minimal Cortex-M4F start-up for the vector tests on an emulated board (QEMU mps2-an386) or any
 * M4F whose flash is at 0 and RAM at 0x20000000: vector table, .data copy, .bss clear, FPU on,
 * main, then a semihosting exit that carries the result to the host. Board bring-up for real
 * hardware (clocks, UART, the joint's sensors) belongs to the actuator's own project. */
#include <stdint.h>

extern uint32_t __data_load__, __data_start__, __data_end__, __bss_start__, __bss_end__, __stack_top__;
extern int main(void);
extern void initialise_monitor_handles(void); /* newlib's librdimon: stdout over semihosting */

/* ARM semihosting call (BKPT 0xAB on M-profile): op in r0, argument in r1. */
static int semihost(int op, const void *arg) {
  register int r0 __asm__("r0") = op;
  register const void *r1 __asm__("r1") = arg;
  __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
  return r0;
}

/* SYS_EXIT with ADP_Stopped_ApplicationExit (QEMU exits 0) or RunTimeErrorUnknown (QEMU exits 1). */
static void exit_to_host(int ok) {
  semihost(0x18, (const void *)(uintptr_t)(ok ? 0x20026u : 0x20023u));
  for (;;) {
  }
}

void Reset_Handler(void) {
  uint32_t *src = &__data_load__, *dst = &__data_start__;
  while (dst < &__data_end__) *dst++ = *src++;
  for (dst = &__bss_start__; dst < &__bss_end__;) *dst++ = 0;
  /* CPACR: full access to CP10/CP11, the FPU, before the first floating-point instruction. */
  *(volatile uint32_t *)0xE000ED88u |= 0xFu << 20;
  __asm__ volatile("dsb\n\tisb" ::: "memory");
  initialise_monitor_handles();
  exit_to_host(main() == 0);
}

static void Fault_Handler(void) {
  static const char msg[] = "FAIL: processor fault (HardFault/MemManage/BusFault/UsageFault)\n";
  semihost(0x04, msg); /* SYS_WRITE0 */
  exit_to_host(0);
}

__attribute__((section(".vectors"), used)) static void (*const vectors[16])(void) = {
    (void (*)(void))(uintptr_t)&__stack_top__, Reset_Handler, Fault_Handler, Fault_Handler,
    Fault_Handler, Fault_Handler, Fault_Handler, 0, 0, 0, 0, Fault_Handler, Fault_Handler, 0,
    Fault_Handler, Fault_Handler};

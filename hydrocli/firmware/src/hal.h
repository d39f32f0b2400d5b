/* The hardware-abstraction layer: the only board-specific interface of the firmware.
 * A port implements these functions (hal/host: Linux with a plant model in the loop;
 * hal/stm32f4: an STM32F405/407 board) and calls fw_run() from its main. */
#ifndef HYDROCLI_HAL_H
#define HYDROCLI_HAL_H

#include <stddef.h>
#include <stdint.h>

/* Free-running microsecond clock of the device's timer (wraps at 2^32). */
uint32_t hal_micros(void);

/* Wait until `until_us` (hal_micros) or until link bytes arrive, whichever is first; with
 * `tx_pending` also until the link can take more bytes. */
void hal_idle(uint32_t until_us, int tx_pending);

/* Link (UART): non-blocking; each returns the bytes moved (0 if none). */
size_t hal_uart_read(uint8_t *buf, size_t n);
size_t hal_uart_write(const uint8_t *buf, size_t n);

/* 1 once when the link went away (UART break, USB suspend, TCP client gone). */
int hal_link_lost(void);

/* A run starts (START): the tick period it will keep [s]. */
void hal_run_start(double period);

/* Read the four channels at a tick as voltages at the ADC inputs, in channel order (force,
 * p1, p2, p_s) [V]; a channel that cannot be read is NaN. */
void hal_adc_read(double volts[4]);

/* Set the servo amplifier's input [V] (the core has clamped it to the valve limit). */
void hal_valve_write(double volts);

/* Connect (1) or disconnect (0) the amplifier input: 0 is the hardware half of the safe
 * state (a relay or the amplifier's enable line holds the input at 0 V, also unpowered). */
void hal_valve_enable(int on);

/* The board's own health at a tick: 0, or a FAULT code (4 sensor, 6 internal) to trip. */
int hal_self_check(void);

/* Every frame the device is about to send passes through here; a board leaves it alone
 * (returns its length).  The host build injects link faults (drop, corrupt, ...): it may
 * rewrite the frame in place (up to `room` bytes) and returns the length to send. */
size_t hal_tap_frame(uint8_t *frame, size_t len, size_t room, uint8_t type);

#endif

/* The device side of the hydrocli DAQ protocol v1/v2 (docs/daq-protocol.md): the command
 * state machine, the host-run and device-run ticks, the watchdog and limits, the setpoint
 * table and the send FIFO.  Bytes in (device_rx), one device_tick per timer tick, bytes out
 * (device_drain) -- the board is reached only through hal.h. */
#ifndef HYDROCLI_DEVICE_H
#define HYDROCLI_DEVICE_H

#include <stddef.h>
#include <stdint.h>

#include "control.h"
#include "fifo.h"
#include "frame.h"
#include "hydrocli_config.h"

#define DEV_VERSION 2
#define NO_SEQ 0xFFFFFFFFu

enum { MODE_HOST_RUN = 0, MODE_DEVICE_RUN = 1 };
enum { FAULT_WATCHDOG = 1, FAULT_FORCE = 2, FAULT_PRESSURE = 3, FAULT_SENSOR = 4,
       FAULT_OVERRUN = 5, FAULT_INTERNAL = 6 };
enum { NACK_BAD_VERSION = 1, NACK_BAD_CONFIG = 2, NACK_NOT_CONFIGURED = 3, NACK_BAD_STATE = 4,
       NACK_UNKNOWN_TYPE = 5, NACK_BAD_PAYLOAD = 6 };
enum { FLAG_SAFE = 1, FLAG_HELD = 2 };
enum { CAP_PID = 1, CAP_BPPID = 2, CAP_PROFILE = 4 };

typedef struct {
    float rate;
    uint8_t mask, nch;
    double force_limit, pressure_limit, valve_limit;
    uint16_t watchdog_ms;
} dev_config_t;

typedef struct {
    uint8_t version, configured, streaming, safe, mode, start_pending;
    dev_config_t cfg;
    uint32_t k, cmd_ref, last_cmd_k, last_host_k;
    double u; /* the valve command in the DAC [V] */
    uint16_t overruns, overrun_streak;
    ctrl_settings_t ctrl;
    ctrl_state_t cs;
    float table[HYDROCLI_TABLE_SIZE];
    uint32_t table_len;
    uint16_t tx_seq;
    decoder_t dec;
    fifo_t fifo;
    uint8_t tx[FRAME_MAX + 128];
    size_t tx_len, tx_off;
} device_t;

void device_init(device_t *d);

/* Bytes from the host: every complete frame is handled at once. */
void device_rx(device_t *d, const uint8_t *data, size_t n);

/* One tick of a run; `stamp` is the device clock at the tick [us since tick 0]. */
void device_tick(device_t *d, uint32_t stamp);

/* The link went away: safe state, the run ends. */
void device_link_lost(device_t *d);

/* Send what the FIFO holds, as far as the link takes it. */
void device_drain(device_t *d);

int device_tx_pending(const device_t *d);

/* When tick k is due [us after tick 0] on the absolute schedule. */
uint32_t device_tick_time(const device_t *d, uint32_t k);

#endif

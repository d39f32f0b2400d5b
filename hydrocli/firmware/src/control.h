/* The device-run controllers (docs/daq-protocol.md section 5): the incremental PID with
 * conditional integration and a filtered derivative, and the 4-H-3 BP-PID with frozen
 * weights.  The arithmetic is hydrocli/control/kernels.py's (_pid_step, _bppid_output,
 * _delayed), operation for operation, in double precision; the settings come from the
 * CONTROLLER payload (float32 on the wire). */
#ifndef HYDROCLI_CONTROL_H
#define HYDROCLI_CONTROL_H

#include <stdint.h>

#define CTRL_PID 1
#define CTRL_BPPID 2
#define CTRL_MAX_HIDDEN 14

typedef struct {
    uint8_t kind;   /* CTRL_PID, CTRL_BPPID (0: none downloaded) */
    uint8_t hidden; /* BP-PID hidden neurons */
    uint8_t delay;  /* one-tick computation delay (options bit 0) */
    double kp, ki, kd;
    double lo[3], span[3];
    double output_limit, alpha, signal_scale, sensor_gain;
    double w1[CTRL_MAX_HIDDEN][4], b1[CTRL_MAX_HIDDEN];
    double w2[3][CTRL_MAX_HIDDEN], b2[3];
} ctrl_settings_t;

typedef struct {
    double lim; /* min(output_limit, valve_limit): the clamp and the anti-windup limit */
    double v, u, u2, e1, d1, held;
    double gains[3];
    double a1[CTRL_MAX_HIDDEN];
} ctrl_state_t;

/* Parse and check a CONTROLLER payload; returns 0 if it is valid (else NACK bad payload). */
int ctrl_parse(ctrl_settings_t *c, const uint8_t *p, uint16_t len);

/* All signal state 0 (START). */
void ctrl_reset(ctrl_state_t *s, const ctrl_settings_t *c, double valve_limit);

/* One tick: reference and measurement in sensor volts; returns the output to apply now
 * [V] (with the computation delay, the one computed at the tick before). */
double ctrl_step(const ctrl_settings_t *c, ctrl_state_t *s, double r, double y);

#endif

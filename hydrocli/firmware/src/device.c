#include "device.h"

#include <math.h>
#include <string.h>

#include "hal.h"
#include "wire.h"

static const double channel_gain[4] = HYDROCLI_SENSOR_GAIN;
static const double channel_offset[4] = HYDROCLI_SENSOR_OFFSET;

void device_init(device_t *d)
{
    memset(d, 0, sizeof *d);
    d->version = 1;
    d->cmd_ref = NO_SEQ;
    decoder_init(&d->dec);
    fifo_init(&d->fifo);
    hal_valve_write(0.0);
    hal_valve_enable(0);
}

/* The safe state: valve command 0 V, the amplifier input disconnected. */
static void go_safe(device_t *d)
{
    d->u = 0.0;
    hal_valve_write(0.0);
    hal_valve_enable(0);
}

/* ------------------------------------------------------------------ replies */
static void send(device_t *d, uint8_t type, const uint8_t *p, uint8_t len)
{
    fifo_push(&d->fifo, type, p, len);
}

static void ack(device_t *d, const frame_t *f)
{
    uint8_t p[3];
    put_u16(p, f->seq);
    p[2] = f->type;
    send(d, MSG_ACK, p, 3);
}

static void nack(device_t *d, const frame_t *f, uint8_t reason)
{
    uint8_t p[4];
    put_u16(p, f->seq);
    p[2] = f->type;
    p[3] = reason;
    send(d, MSG_NACK, p, 4);
}

static void fault(device_t *d, uint8_t code, float value, const char *text)
{
    uint8_t p[5 + 128];
    size_t n = strlen(text);
    if (n > 128)
        n = 128;
    p[0] = code;
    put_f32(p + 1, value);
    memcpy(p + 5, text, n);
    send(d, MSG_FAULT, p, (uint8_t)(5 + n));
}

static uint8_t ident_payload(const device_t *d, uint8_t *p)
{
    const char *id = HYDROCLI_IDENTITY;
    size_t n = strlen(id), h = 5;
    if (n > 128)
        n = 128;
    p[0] = d->version;
    put_f32(p + 1, (float)HYDROCLI_MAX_RATE);
    if (d->version >= 2) {
        put_u32(p + 5, CAP_PID | CAP_BPPID | CAP_PROFILE);
        put_u32(p + 9, fifo_capacity(48)); /* DSAMPLE with the four channels */
        put_u32(p + 13, HYDROCLI_TABLE_SIZE);
        h = 17;
    }
    memcpy(p + h, id, n);
    return (uint8_t)(h + n);
}

/* ------------------------------------------------------------------ commands */
static void on_hello(device_t *d, const frame_t *f)
{
    if (f->payload[0] < 1) {
        nack(d, f, NACK_BAD_VERSION);
        return;
    }
    d->version = f->payload[0] < DEV_VERSION ? f->payload[0] : DEV_VERSION;
    uint8_t p[17 + 128];
    send(d, MSG_IDENT, p, ident_payload(d, p));
}

static int config_ok(const dev_config_t *c)
{
    return isfinite(c->rate) && c->rate > 0.0f && c->rate <= (float)HYDROCLI_MAX_RATE &&
           (c->mask & 1u) && !(c->mask & ~(unsigned)HYDROCLI_CHANNELS) &&
           isfinite(c->force_limit) && c->force_limit > 0.0 && isfinite(c->pressure_limit) &&
           c->pressure_limit > 0.0 && isfinite(c->valve_limit) && c->valve_limit > 0.0 &&
           c->valve_limit <= HYDROCLI_VALVE_MAX && c->watchdog_ms > 0;
}

static void on_configure(device_t *d, const frame_t *f)
{
    const uint8_t *p = f->payload;
    dev_config_t c;
    c.rate = get_f32(p);
    c.mask = p[4];
    c.force_limit = get_f32(p + 5);
    c.pressure_limit = get_f32(p + 9);
    c.valve_limit = get_f32(p + 13);
    c.watchdog_ms = get_u16(p + 17);
    c.nch = 0;
    for (int i = 0; i < 4; i++)
        c.nch += (c.mask >> i) & 1u;
    if (d->streaming)
        nack(d, f, NACK_BAD_STATE);
    else if (!config_ok(&c))
        nack(d, f, NACK_BAD_CONFIG);
    else {
        d->cfg = c;
        d->configured = 1;
        ack(d, f);
    }
}

static void start_run(device_t *d, uint8_t mode)
{
    d->k = 0;
    d->u = 0.0;
    d->cmd_ref = NO_SEQ;
    d->last_cmd_k = d->last_host_k = 0;
    d->streaming = 1;
    d->safe = 0;
    d->mode = mode;
    d->overruns = d->overrun_streak = 0;
    d->fifo.dropped = 0;
    d->start_pending = 1;
    if (mode == MODE_DEVICE_RUN)
        ctrl_reset(&d->cs, &d->ctrl, d->cfg.valve_limit);
    hal_valve_write(0.0);
    hal_valve_enable(1);
    hal_run_start(1.0 / d->cfg.rate);
}

static void on_start(device_t *d, const frame_t *f)
{
    uint8_t mode = f->len ? f->payload[0] : MODE_HOST_RUN;
    if (!d->configured)
        nack(d, f, NACK_NOT_CONFIGURED);
    else if (d->streaming)
        nack(d, f, NACK_BAD_STATE);
    else if (mode == MODE_DEVICE_RUN &&
             (d->version < 2 || d->ctrl.kind == 0 || d->table_len == 0))
        nack(d, f, NACK_NOT_CONFIGURED);
    else if (mode > MODE_DEVICE_RUN)
        nack(d, f, NACK_BAD_PAYLOAD);
    else {
        ack(d, f); /* the ACK goes out before SAMPLE 0 */
        start_run(d, mode);
    }
}

static void stop_run(device_t *d)
{
    d->streaming = 0;
    go_safe(d);
}

static void on_controller(device_t *d, const frame_t *f)
{
    if (d->version < 2)
        nack(d, f, NACK_UNKNOWN_TYPE);
    else if (d->streaming)
        nack(d, f, NACK_BAD_STATE);
    else if (ctrl_parse(&d->ctrl, f->payload, f->len))
        nack(d, f, NACK_BAD_PAYLOAD);
    else
        ack(d, f);
}

static void on_setpoints(device_t *d, const frame_t *f)
{
    uint32_t first = get_u32(f->payload), n = (uint32_t)(f->len - 4) / 4;
    if (d->version < 2) {
        nack(d, f, NACK_UNKNOWN_TYPE);
        return;
    }
    if ((f->len - 4) % 4 || first > d->table_len || n > HYDROCLI_TABLE_SIZE - first) {
        nack(d, f, NACK_BAD_PAYLOAD); /* a gap, or beyond the table */
        return;
    }
    if (n == 0 && first == 0) { /* clears the table */
        if (d->streaming)
            nack(d, f, NACK_BAD_STATE);
        else {
            d->table_len = 0;
            ack(d, f);
        }
        return;
    }
    for (uint32_t i = 0; i < n; i++)
        if (!isfinite(get_f32(f->payload + 4 + 4 * i))) {
            nack(d, f, NACK_BAD_PAYLOAD);
            return;
        }
    for (uint32_t i = 0; i < n; i++)
        d->table[first + i] = get_f32(f->payload + 4 + 4 * i);
    if (first + n > d->table_len)
        d->table_len = first + n;
    ack(d, f);
}

static double clamp(double v, double lim) { return v > lim ? lim : (v < -lim ? -lim : v); }

static void on_valve(device_t *d, const frame_t *f)
{
    double v = get_f32(f->payload + 4);
    if (!isfinite(v)) {
        nack(d, f, NACK_BAD_PAYLOAD);
        return;
    }
    if (d->streaming && !d->safe && d->mode == MODE_HOST_RUN) {
        d->u = clamp(v, d->cfg.valve_limit);
        hal_valve_write(d->u);
        d->cmd_ref = get_u32(f->payload);
        d->last_cmd_k = d->k;
    }
}

static void on_frame(device_t *d, const frame_t *f)
{
    d->last_host_k = d->k; /* any valid frame shows the host is alive */
    switch (f->type) {
    case MSG_HELLO: on_hello(d, f); break;
    case MSG_CONFIGURE: on_configure(d, f); break;
    case MSG_START: on_start(d, f); break;
    case MSG_STOP:
        stop_run(d);
        ack(d, f);
        break;
    case MSG_CONTROLLER: on_controller(d, f); break;
    case MSG_SETPOINTS: on_setpoints(d, f); break;
    case MSG_HEARTBEAT: break;
    case MSG_VALVE: on_valve(d, f); break;
    default: nack(d, f, NACK_UNKNOWN_TYPE); break;
    }
}

void device_rx(device_t *d, const uint8_t *data, size_t n)
{
    frame_t f;
    while (n) {
        size_t took = decoder_feed(&d->dec, data, n);
        data += took;
        n -= took;
        while (decoder_next(&d->dec, &f))
            on_frame(d, &f);
        if (!took && d->dec.n == sizeof d->dec.buf)
            decoder_init(&d->dec); /* cannot happen with the type bounds; never spin */
    }
}

void device_link_lost(device_t *d)
{
    if (d->streaming)
        stop_run(d);
    decoder_init(&d->dec);
    d->tx_len = d->tx_off = 0;
    fifo_init(&d->fifo);
}

/* ------------------------------------------------------------------ tick */
static uint8_t check(device_t *d, const float *v, float *value, const char **text)
{
    double wd = d->cfg.watchdog_ms * (double)d->cfg.rate;
    uint32_t since = d->mode == MODE_DEVICE_RUN ? d->last_host_k : d->last_cmd_k;
    if ((double)(d->k - since) * 1000.0 > wd) {
        *value = 0.0f;
        *text = d->mode == MODE_DEVICE_RUN ? "no host frame within the watchdog"
                                           : "no valve command within the watchdog";
        return FAULT_WATCHDOG;
    }
    for (int i = 0; i < d->cfg.nch; i++)
        if (!isfinite(v[i])) {
            *value = NAN;
            *text = "a channel reads NaN";
            return FAULT_SENSOR;
        }
    if (fabs(v[0]) > d->cfg.force_limit) {
        *value = v[0];
        *text = "force beyond the force limit";
        return FAULT_FORCE;
    }
    for (int i = 1; i < d->cfg.nch; i++)
        if (v[i] > d->cfg.pressure_limit) {
            *value = v[i];
            *text = "pressure beyond the pressure limit";
            return FAULT_PRESSURE;
        }
    uint8_t code = (uint8_t)hal_self_check();
    if (code) {
        *value = 0.0f;
        *text = "board self-check";
    }
    return code;
}

static int measure(const device_t *d, float *v)
{
    double volts[4];
    hal_adc_read(volts);
    int n = 0;
    for (int i = 0; i < 4; i++)
        if (d->cfg.mask & (1u << i))
            v[n++] = (float)(channel_gain[i] * volts[i] + channel_offset[i]);
    return n;
}

static uint8_t sample_payload(device_t *d, uint8_t *p, uint32_t stamp, double held,
                              const float *v)
{
    put_u32(p, d->k);
    put_u32(p + 4, stamp);
    put_u32(p + 8, d->cmd_ref);
    put_f32(p + 12, (float)held);
    for (int i = 0; i < d->cfg.nch; i++)
        put_f32(p + 16 + 4 * i, v[i]);
    d->cmd_ref = NO_SEQ;
    return (uint8_t)(16 + 4 * d->cfg.nch);
}

/* The device-run loop at tick k: the controller on the setpoint and the reading it reports
 * (float32), the output applied at once. */
static uint8_t dsample_payload(device_t *d, uint8_t *p, uint32_t stamp, const float *v)
{
    int held = d->k >= d->table_len;
    float r = d->table[held ? d->table_len - 1 : d->k];
    double g[3] = {0.0, 0.0, 0.0};
    if (d->safe)
        go_safe(d);
    else {
        double kf = d->ctrl.sensor_gain;
        double u = ctrl_step(&d->ctrl, &d->cs, (double)r * kf, (double)v[0] * kf);
        d->u = isfinite(u) ? clamp(u, d->cfg.valve_limit) : 0.0;
        memcpy(g, d->cs.gains, sizeof g);
    }
    if (!d->safe)
        hal_valve_write(d->u);
    put_u32(p, d->k);
    put_u32(p + 4, stamp);
    put_f32(p + 8, r);
    put_f32(p + 12, (float)d->u);
    for (int i = 0; i < 3; i++)
        put_f32(p + 16 + 4 * i, (float)g[i]);
    put_u16(p + 28, (uint16_t)((d->safe ? FLAG_SAFE : 0) | (held ? FLAG_HELD : 0)));
    put_u16(p + 30, d->overruns);
    for (int i = 0; i < d->cfg.nch; i++)
        put_f32(p + 32 + 4 * i, v[i]);
    return (uint8_t)(32 + 4 * d->cfg.nch);
}

static void count_overrun(device_t *d, uint32_t c0)
{
    uint32_t period_us = (uint32_t)(1e6 / d->cfg.rate);
    if (hal_micros() - c0 <= period_us) {
        d->overrun_streak = 0;
        return;
    }
    if (d->overruns < 0xFFFF)
        d->overruns++;
    if (++d->overrun_streak >= HYDROCLI_OVERRUN_FAULT_TICKS && !d->safe) {
        d->safe = 1;
        go_safe(d);
        fault(d, FAULT_OVERRUN, (float)d->overrun_streak, "the device cannot keep its rate");
    }
}

void device_tick(device_t *d, uint32_t stamp)
{
    if (!d->streaming)
        return;
    double held = d->safe ? 0.0 : d->u; /* what the valve held over the period just ended */
    float v[4];
    measure(d, v);
    uint32_t c0 = hal_micros();
    float value = 0.0f;
    const char *text = "";
    uint8_t code = d->safe ? 0 : check(d, v, &value, &text);
    if (code) {
        d->safe = 1;
        go_safe(d);
    }
    uint8_t p[48];
    if (d->mode == MODE_DEVICE_RUN)
        send(d, MSG_DSAMPLE, p, dsample_payload(d, p, stamp, v));
    else
        send(d, MSG_SAMPLE, p, sample_payload(d, p, stamp, held, v));
    if (code)
        fault(d, code, value, text); /* after the sample that showed it */
    count_overrun(d, c0);
    d->k++;
}

/* ------------------------------------------------------------------ link */
int device_tx_pending(const device_t *d) { return d->tx_off < d->tx_len || d->fifo.used > 0; }

void device_drain(device_t *d)
{
    uint8_t type, len, p[255];
    for (;;) {
        if (d->tx_off == d->tx_len) {
            if (!fifo_pop(&d->fifo, &type, p, &len))
                return;
            size_t n = frame_encode(d->tx, d->version, type, d->tx_seq++, p, len);
            d->tx_len = hal_tap_frame(d->tx, n, sizeof d->tx, type);
            d->tx_off = 0;
            continue;
        }
        size_t w = hal_uart_write(d->tx + d->tx_off, d->tx_len - d->tx_off);
        d->tx_off += w;
        if (d->tx_off < d->tx_len)
            return;
    }
}

uint32_t device_tick_time(const device_t *d, uint32_t k)
{
    return (uint32_t)(uint64_t)((double)k * 1e6 / (double)d->cfg.rate + 0.5);
}

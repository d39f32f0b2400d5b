#include "control.h"

#include <math.h>
#include <string.h>

#include "wire.h"

static int finite_all(const double *v, int n)
{
    for (int i = 0; i < n; i++)
        if (!isfinite(v[i]))
            return 0;
    return 1;
}

static int parse_options(ctrl_settings_t *c, const uint8_t *p, int n)
{
    if (n == 0)
        return 0;
    if (n != 1 || (p[0] & ~1u))
        return -1;
    c->delay = p[0] & 1u;
    return 0;
}

static int common_ok(const ctrl_settings_t *c)
{
    return c->output_limit > 0.0 && c->sensor_gain > 0.0 && c->alpha >= 0.0 && c->alpha < 1.0;
}

static int parse_pid(ctrl_settings_t *c, const uint8_t *p, uint16_t len)
{
    if (len != 25 && len != 26)
        return -1;
    c->kp = get_f32(p + 1);
    c->ki = get_f32(p + 5);
    c->kd = get_f32(p + 9);
    c->output_limit = get_f32(p + 13);
    c->alpha = get_f32(p + 17);
    c->sensor_gain = get_f32(p + 21);
    double all[6] = {c->kp, c->ki, c->kd, c->output_limit, c->alpha, c->sensor_gain};
    if (parse_options(c, p + 25, len - 25) || !finite_all(all, 6))
        return -1;
    if (c->kp < 0.0 || c->ki < 0.0 || c->kd < 0.0 || !common_ok(c))
        return -1;
    return 0;
}

static int parse_bppid(ctrl_settings_t *c, const uint8_t *p, uint16_t len)
{
    if (len < 42)
        return -1;
    int h = p[1];
    int n = 8 * h + 3;
    if (h < 1 || h > CTRL_MAX_HIDDEN || (len != 42 + 4 * n && len != 43 + 4 * n))
        return -1;
    double head[10];
    for (int i = 0; i < 10; i++)
        head[i] = get_f32(p + 2 + 4 * i);
    if (!finite_all(head, 10))
        return -1;
    c->hidden = (uint8_t)h;
    for (int i = 0; i < 3; i++) {
        c->lo[i] = head[i];
        c->span[i] = head[3 + i];
        if (c->lo[i] < 0.0 || c->span[i] <= 0.0)
            return -1;
    }
    c->output_limit = head[6];
    c->alpha = head[7];
    c->signal_scale = head[8];
    c->sensor_gain = head[9];
    if (!common_ok(c) || c->signal_scale <= 0.0)
        return -1;
    const uint8_t *w = p + 42;
    double x;
    for (int i = 0; i < n; i++) {
        x = get_f32(w + 4 * i);
        if (!isfinite(x))
            return -1;
        if (i < 4 * h)
            c->w1[i / 4][i % 4] = x;
        else if (i < 5 * h)
            c->b1[i - 4 * h] = x;
        else if (i < 8 * h)
            c->w2[(i - 5 * h) / h][(i - 5 * h) % h] = x;
        else
            c->b2[i - 8 * h] = x;
    }
    return parse_options(c, w + 4 * n, len - (42 + 4 * n));
}

int ctrl_parse(ctrl_settings_t *c, const uint8_t *p, uint16_t len)
{
    ctrl_settings_t t;
    memset(&t, 0, sizeof t);
    t.kind = len ? p[0] : 0;
    int bad = -1;
    if (t.kind == CTRL_PID)
        bad = parse_pid(&t, p, len);
    else if (t.kind == CTRL_BPPID)
        bad = parse_bppid(&t, p, len);
    if (!bad)
        *c = t;
    return bad;
}

void ctrl_reset(ctrl_state_t *s, const ctrl_settings_t *c, double valve_limit)
{
    memset(s, 0, sizeof *s);
    s->lim = c->output_limit < valve_limit ? c->output_limit : valve_limit;
    if (c->kind == CTRL_PID) {
        s->gains[0] = c->kp;
        s->gains[1] = c->ki;
        s->gains[2] = c->kd;
    }
}

static double clamp(double v, double lim) { return v > lim ? lim : (v < -lim ? -lim : v); }

static double delayed(const ctrl_settings_t *c, ctrl_state_t *s, double u)
{
    if (!c->delay)
        return u;
    double held = s->held;
    s->held = u;
    return held;
}

/* kernels._pid_step */
static double pid_step(const ctrl_settings_t *c, ctrl_state_t *s, double r, double y)
{
    double e = r - y;
    double a = c->alpha;
    double e1 = s->e1, d1 = s->d1;
    double d = a * d1 + (1.0 - a) * (e - e1);
    double v = s->v + c->kp * (e - e1) + c->kd * (d - d1);
    double vi = v + c->ki * e;
    double lim = s->lim;
    if (!((vi > lim && e > 0.0) || (vi < -lim && e < 0.0)))
        v = vi;
    double u = clamp(v, lim);
    s->v = v;
    s->e1 = e;
    s->d1 = d;
    s->u2 = s->u;
    s->u = u;
    return delayed(c, s, u);
}

/* kernels._bppid_output with learning off */
static double bppid_step(const ctrl_settings_t *c, ctrl_state_t *s, double r, double y)
{
    int h = c->hidden;
    double lim = s->lim, scale = c->signal_scale, al = c->alpha;
    double e = r - y;
    double p0 = r / scale, p1 = y / scale, p2 = e / scale, p3 = s->u / lim;
    for (int i = 0; i < h; i++) {
        double z = c->w1[i][0] * p0 + c->w1[i][1] * p1 + c->w1[i][2] * p2 + c->w1[i][3] * p3;
        s->a1[i] = tanh(z + c->b1[i]);
    }
    double o[3];
    for (int m = 0; m < 3; m++) {
        double z = 0.0;
        for (int i = 0; i < h; i++)
            z += c->w2[m][i] * s->a1[i];
        o[m] = 1.0 / (1.0 + exp(-(z + c->b2[m])));
    }
    double kp = c->lo[0] + c->span[0] * o[0];
    double ki = c->lo[1] + c->span[1] * o[1];
    double kd = c->lo[2] + c->span[2] * o[2];
    double e1 = s->e1, d1 = s->d1;
    double d = al * d1 + (1.0 - al) * (e - e1);
    double du0 = e - e1, du2 = d - d1;
    double v = s->v + kp * du0 + kd * du2;
    double vi = v + ki * e;
    if (!((vi > lim && e > 0.0) || (vi < -lim && e < 0.0)))
        v = vi;
    double u = fabs(v) >= lim ? copysign(lim, v) : v;
    s->v = v;
    s->u2 = s->u;
    s->u = u;
    s->e1 = e;
    s->d1 = d;
    s->gains[0] = kp;
    s->gains[1] = ki;
    s->gains[2] = kd;
    return delayed(c, s, u);
}

double ctrl_step(const ctrl_settings_t *c, ctrl_state_t *s, double r, double y)
{
    return c->kind == CTRL_PID ? pid_step(c, s, r, y) : bppid_step(c, s, r, y);
}

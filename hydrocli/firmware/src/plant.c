#include "plant.h"

#include <math.h>

enum { AP, XMAX, V0, BETA, M, B, K, CTP, KV, CL, DPTR, TAUV, IN, IMAX, KA, KFF, QP, CP, PREL,
       KRV, VS, BETAS, KS, KR, KSTOP, BSTOP };

static double f(double dp, double dp_tr) { return dp / sqrt(sqrt(dp * dp + dp_tr * dp_tr)); }

static double series(double kx, double k_line) { return kx / sqrt(1.0 + k_line * kx * kx); }

static void rhs(const double *s, double cmd, const double *par, double *out)
{
    double xv = s[0], p1 = s[1], p2 = s[2], x = s[3], v = s[4], ps = s[5];
    double ap = par[AP], dptr = par[DPTR], cl = par[CL], tau = par[TAUV];
    double qp, q1, q2;
    if (tau > 0.0)
        out[0] = (cmd - xv) / tau;
    else {
        out[0] = 0.0;
        xv = cmd;
    }
    double kx = par[KV] * fabs(xv);
    double ks = series(kx, par[KS]);
    double kr = series(kx, par[KR]);
    if (xv >= 0.0) {
        qp = ks * f(ps - p1, dptr);
        q1 = qp;
        q2 = -kr * f(p2, dptr);
    } else {
        qp = ks * f(ps - p2, dptr);
        q2 = qp;
        q1 = -kr * f(p1, dptr);
    }
    q1 += cl * (ps - p1) - cl * p1;
    q2 += cl * (ps - p2) - cl * p2;
    qp += cl * (2.0 * ps - p1 - p2);
    double qx = par[CTP] * (p1 - p2);
    double v1 = par[V0] + ap * x;
    double v2 = par[V0] - ap * x;
    out[1] = par[BETA] / v1 * (q1 - ap * v - qx);
    out[2] = par[BETA] / v2 * (q2 + ap * v + qx);
    double f_stop = 0.0;
    if (x > par[XMAX])
        f_stop = -par[KSTOP] * (x - par[XMAX]) - par[BSTOP] * v;
    else if (x < -par[XMAX])
        f_stop = -par[KSTOP] * (x + par[XMAX]) - par[BSTOP] * v;
    out[3] = v;
    out[4] = (ap * (p1 - p2) - par[B] * v - par[K] * x + f_stop) / par[M];
    double q_rv = ps > par[PREL] ? par[KRV] * (ps - par[PREL]) : 0.0;
    out[5] = par[BETAS] / par[VS] * (par[QP] - par[CP] * ps - q_rv - qp);
}

static double opening(double u, const double *par)
{
    double i = par[KA] * u, imax = par[IMAX];
    i = i < -imax ? -imax : (i > imax ? imax : i);
    double o = i / par[IN];
    return o < -1.0 ? -1.0 : (o > 1.0 ? 1.0 : o);
}

void plant_advance(plant_t *p, double volts, double h, int n_steps)
{
    double k1[PLANT_NSTATE], k2[PLANT_NSTATE], k3[PLANT_NSTATE], k4[PLANT_NSTATE];
    double tmp[PLANT_NSTATE], cmd = opening(volts, p->par);
    double *s = p->s;
    for (int n = 0; n < n_steps; n++) {
        rhs(s, cmd, p->par, k1);
        for (int j = 0; j < PLANT_NSTATE; j++)
            tmp[j] = s[j] + 0.5 * h * k1[j];
        rhs(tmp, cmd, p->par, k2);
        for (int j = 0; j < PLANT_NSTATE; j++)
            tmp[j] = s[j] + 0.5 * h * k2[j];
        rhs(tmp, cmd, p->par, k3);
        for (int j = 0; j < PLANT_NSTATE; j++)
            tmp[j] = s[j] + h * k3[j];
        rhs(tmp, cmd, p->par, k4);
        for (int j = 0; j < PLANT_NSTATE; j++)
            s[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
    }
    if (p->par[TAUV] <= 0.0)
        s[0] = cmd;
}

void plant_read(const plant_t *p, double out[4])
{
    out[0] = p->par[AP] * (p->s[1] - p->s[2]);
    out[1] = p->s[1];
    out[2] = p->s[2];
    out[3] = p->s[5];
}

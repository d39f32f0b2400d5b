/* The nonlinear force-servo plant of hydrocli/plant/nonlinear.py (rhs, classic RK4,
 * opening_command), for builds with the plant in the loop (hal/host, a QEMU board): the
 * same parameter vector (nonlinear.pack) and the same operations, in double precision. */
#ifndef HYDROCLI_PLANT_H
#define HYDROCLI_PLANT_H

#define PLANT_NPAR 26
#define PLANT_NSTATE 6

typedef struct {
    double par[PLANT_NPAR];
    double s[PLANT_NSTATE]; /* x_v, p1, p2, x, v, p_s */
} plant_t;

/* Hold `volts` at the amplifier input for n_steps RK4 steps of h [s]. */
void plant_advance(plant_t *p, double volts, double h, int n_steps);

/* Force [N] and pressures [Pa] now: force, p1, p2, p_s. */
void plant_read(const plant_t *p, double out[4]);

#endif

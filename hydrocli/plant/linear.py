"""Linear model of the force servo (paper Eq. 8/12/13) and exact ZOH simulation.

The aggregate model from the controller output voltage to the force-sensor voltage is

    G(s) = K_a K_sv (K_q / K_ce) A_p K_fF (s^2/w_m^2 + 1)
           / ((s/w_r + 1)(s^2/w_h^2 + 2 xi_h s / w_h + 1))

Units used here: the spool opening x_v is normalised (-1..1), so K_sv = 1/i_n [1/A] and
K_q is the flow per unit opening [m^3/s]; K_ce [m^3/s/Pa]; A_p [m^2]; K_a [A/V]; K_fF [V/N].
G is then dimensionless (V/V).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import control
import numpy as np
from scipy.optimize import fsolve

from hydrocli.plant import nonlinear as nl
from hydrocli.plant.nonlinear import settled_supply_pressure
from hydrocli.plant.params import PlantParams

__all__ = ["LinearModel", "from_physical", "zoh", "simulate_zoh", "operating_point", "linearise"]

#: Largest scaled residual of an accepted equilibrium (:func:`operating_point`): 1 Pa/s of
#: pressure rate, 1 um/s^2 of acceleration, 1 Pa of load-pressure error.
EQUILIBRIUM_TOLERANCE = 1e-6


@dataclass(frozen=True)
class LinearModel:
    """Structured transfer function of Eq. 12 (one parameter per physical quantity).

    G(s) = K_a K_sv (K_q/K_ce) A_p K_fF (s^2/omega_m^2 + 2 xi_m s/omega_m + 1)
    / ((s/omega_r + 1)(s^2/omega_h^2 + 2 xi_h s/omega_h + 1)), amplifier input [V] to
    sensor output [V].

    Parameters
    ----------
    K_a : float
        Servo-amplifier gain [A/V].
    K_sv : float
        Valve gain, spool opening per current [1/A].
    K_q : float
        Flow gain per unit opening [m^3/s].
    K_ce : float
        Total flow-pressure coefficient [m^3/s/Pa].
    A_p : float
        Piston area [m^2].
    K_fF : float
        Force-sensor gain [V/N].
    omega_m : float
        Load (mechanical) natural frequency of the numerator [rad/s].
    omega_r : float
        Real pole, the hydraulic-spring / leakage corner [rad/s].
    omega_h : float
        Hydraulic natural frequency [rad/s].
    xi_h : float
        Hydraulic damping ratio [-].
    xi_m : float, optional
        Load damping ratio in the numerator [-]; the paper's Eq. 12 drops it (0).
    tau_v : float, optional
        Spool first-order lag [s]: ``tau_v > 0`` multiplies the denominator by
        ``(tau_v s + 1)``; the paper's Eq. 12 treats the valve as a pure gain (0).
    """

    K_a: float
    K_sv: float
    K_q: float
    K_ce: float
    A_p: float
    K_fF: float
    omega_m: float
    omega_r: float
    omega_h: float
    xi_h: float
    xi_m: float = 0.0  # load damping in the numerator; the paper's Eq. 12 drops it (0)
    tau_v: float = 0.0  # spool lag; the paper's Eq. 12 has none (0)

    @property
    def gain(self) -> float:
        """DC gain K_a K_sv (K_q/K_ce) A_p K_fF [V/V]."""
        return self.K_a * self.K_sv * self.K_q / self.K_ce * self.A_p * self.K_fF

    def num_den(self) -> tuple[np.ndarray, np.ndarray]:
        """Numerator and denominator coefficients (highest power first)."""

        num = self.gain * np.array([1.0 / self.omega_m**2, 2.0 * self.xi_m / self.omega_m, 1.0])
        # np.convolve is what np.polymul computes (without its poly1d wrapping: the Monte
        # Carlo builds a model per draw); the leading coefficients here are never zero
        den = np.convolve(
            [1.0 / self.omega_r, 1.0],
            [1.0 / self.omega_h**2, 2.0 * self.xi_h / self.omega_h, 1.0],
        )
        if self.tau_v > 0:
            den = np.convolve(den, [self.tau_v, 1.0])
        return num, den

    def tf(self) -> control.TransferFunction:
        """The model as a python-control transfer function."""

        num, den = self.num_den()
        return control.tf(num, den)

    def with_(self, **changes: float) -> LinearModel:
        """A copy with some parameters changed.

        Parameters
        ----------
        **changes : float
            Field name -> new value (SI).
        """
        return replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        """The parameters as a plain dict (field name -> SI value)."""
        return asdict(self)


def from_physical(
    params: PlantParams, p_s: float | None = None, p_L: float = 0.0, valve_lag: bool = False
) -> LinearModel:
    """Linearise the physics (Eq. 1-7) at an operating point and factor it into Eq. 12.

    Parameters
    ----------
    params : PlantParams
    p_s : float, optional
        Supply pressure at the valve [Pa]; default the settled supply pressure of the
        relief setting (cracking pressure plus the override at the pump's flow), i.e. the
        pressure the nonlinear simulator starts from.
    p_L : float
        Load pressure p_1 - p_2 at the operating point [Pa].
    valve_lag : bool, optional
        Keep the bench's spool lag (``tau_v = params.tau_v``) so that the model matches
        :func:`linearise` of the nonlinear plant; default False: Eq. 12's pure-gain valve.

    Returns
    -------
    LinearModel
        The denominator cubic of F/x_v is factored exactly: its real root gives omega_r,
        its complex pair omega_h and xi_h.  K_q = K_v sqrt((p_s - p_L)/2) per unit opening,
        K_ce = C_l + C_tp (null leakage of a critically centred valve plus cross leakage) plus,
        away from p_L = 0, the orifice term of Eq. 3 at the opening that holds p_L.
    """

    p = params
    if p_s is None:
        p_s = float(settled_supply_pressure(p))
    if p_s <= abs(p_L):
        raise ValueError(f"supply pressure {p_s} Pa must exceed |p_L| = {abs(p_L)} Pa")
    K_q = p.K_v * np.sqrt((p_s - abs(p_L)) / 2.0)
    # Eq. 3 at the operating opening x_v0 that holds p_L against the leakage
    # (K_q x_v0 = (C_l + C_tp) |p_L|): K_c = C_l + K_q x_v0 / (2 (p_s - |p_L|)); 0 at p_L = 0
    x_v0 = (p.C_l + p.C_tp) * abs(p_L) / K_q
    K_ce = p.C_l + p.C_tp + K_q * x_v0 / (2.0 * (p_s - abs(p_L)))
    c = p.V_t / (4.0 * p.beta_e)
    cubic = [c * p.m_t, K_ce * p.m_t + c * p.B_p, K_ce * p.B_p + c * p.K + p.A_p**2, K_ce * p.K]
    roots = np.roots(cubic)
    real = roots[np.argmin(np.abs(roots.imag))].real
    pair = roots[np.argmax(roots.imag)]
    omega_h = float(abs(pair))
    return LinearModel(
        K_a=p.K_a,
        K_sv=1.0 / p.i_n,
        K_q=float(K_q),
        K_ce=K_ce,
        A_p=p.A_p,
        K_fF=p.K_fF,
        omega_m=float(np.sqrt(p.K / p.m_t)),
        omega_r=float(-real),
        omega_h=omega_h,
        xi_h=float(-pair.real / omega_h),
        xi_m=float(p.B_p / (2.0 * np.sqrt(p.K * p.m_t))),
        tau_v=float(p.tau_v) if valve_lag else 0.0,
    )


def zoh(sys: control.TransferFunction | control.StateSpace, dt: float) -> control.StateSpace:
    """Exact zero-order-hold discretisation (as a state-space system).

    Parameters
    ----------
    sys : control.TransferFunction or control.StateSpace
        Continuous-time system.
    dt : float
        Sample period [s].

    Returns
    -------
    control.StateSpace
        The discrete system, sample time ``dt``.
    """

    return control.c2d(control.ss(sys), dt, method="zoh")


def simulate_zoh(
    sys: control.TransferFunction | control.StateSpace,
    u: np.ndarray,
    dt: float,
    x0: np.ndarray | None = None,
) -> np.ndarray:
    """Response of a continuous system to a sampled input held constant between samples.

    Exact for piecewise-constant inputs (do not fit with a simulator that interpolates the
    input linearly between samples: it biases K_q and omega_r by tens of percent).

    Parameters
    ----------
    sys : control.TransferFunction or control.StateSpace
        Continuous-time SISO system.
    u : numpy.ndarray
        Input per sample (unit of the system's input, e.g. V).
    dt : float
        Sample period [s].
    x0 : numpy.ndarray, optional
        Initial state of the discretised system (default zero).

    Returns
    -------
    numpy.ndarray
        Output per sample, same length as ``u``.
    """

    d = zoh(sys, dt)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (d.A, d.B, d.C, d.D))
    x = np.zeros(A.shape[0]) if x0 is None else np.asarray(x0, dtype=float)
    u = np.asarray(u, dtype=float)
    y = np.empty_like(u)
    b, c, dd = B[:, 0], C[0], D[0, 0]
    for k in range(u.size):
        y[k] = c @ x + dd * u[k]
        x = A @ x + b * u[k]
    return y


# --------------------------------------------------------------------------- numerical
def operating_point(
    params: PlantParams, p_s: float | None = None, p_L: float = 0.0
) -> tuple[np.ndarray, float, np.ndarray]:
    """Equilibrium of the nonlinear plant holding the load pressure ``p_L``.

    The relief is set (:func:`~hydrocli.plant.nonlinear.cracking_for_supply`) so that the
    valve-closed supply pressure is ``p_s``; the opening that balances the leakage, the
    chamber pressures, piston position and supply pressure are solved with
    ``scipy.optimize.fsolve``.

    Parameters
    ----------
    params : PlantParams
        The plant (SI units).
    p_s : float, optional
        Valve-closed supply pressure [Pa] (default ``params.p_relief``).
    p_L : float, optional
        Load pressure p_1 - p_2 to hold [Pa].

    Returns
    -------
    state : ndarray
        ``[x_v, p1, p2, x, v, p_s]`` at equilibrium.
    cmd : float
        Opening command holding it (equal to ``x_v``).
    par : ndarray
        The packed parameter row used (with the chosen relief setting).
    """

    p = params
    p_s = p.p_relief if p_s is None else float(p_s)
    par = nl.pack(p, float(nl.cracking_for_supply(p, p_s)), 1)[0]
    # unknowns scaled to O(1): opening, pressures [MPa], position [mm]
    scale = np.array([1e-3, 1e6, 1e6, 1e-3, 1e6])
    out = np.empty(6)

    def residual(z: np.ndarray) -> np.ndarray:
        xv, p1, p2, x, ps = z * scale
        nl.rhs(np.array([xv, p1, p2, x, 0.0, ps]), xv, par, out)
        return np.array(
            [out[1] * 1e-9, out[2] * 1e-9, out[4] * 1e-3, out[5] * 1e-9, (p1 - p2 - p_L) * 1e-6]
        )

    leak = (p.C_l + p.C_tp) * p_L / (p.K_v * np.sqrt(max(p_s - abs(p_L), 1.0) / 2.0))
    z0 = np.array([leak, (p_s + p_L) / 2, (p_s - p_L) / 2, p.A_p * p_L / p.K, p_s]) / scale
    z, _, ok, msg = fsolve(residual, z0, full_output=True, xtol=1e-13)
    if ok != 1 and not np.max(np.abs(residual(z))) <= EQUILIBRIUM_TOLERANCE:
        # "not making good progress" also ends a solve stuck at rounding level: accept a
        # solution whose residual is that small, else fail
        raise ValueError(f"no equilibrium at p_s={p_s} Pa, p_L={p_L} Pa: {msg}")
    xv, p1, p2, x, ps = z * scale
    return np.array([xv, p1, p2, x, 0.0, ps]), float(xv), par


def linearise(
    params: PlantParams, p_s: float | None = None, p_L: float = 0.0
) -> control.StateSpace:
    """Numerical (central-difference) linearisation of the nonlinear simulator.

    Parameters
    ----------
    params : PlantParams
    p_s : float, optional
        Valve-closed supply pressure at the operating point [Pa] (default ``params.p_relief``).
    p_L : float
        Load pressure held at the operating point [Pa].

    Returns
    -------
    control.StateSpace
        From the amplifier input [V] to the sensor output [V], unsaturated, states
        ``[x_v, p1, p2, x, v, p_s]`` (``x_v`` dropped when ``tau_v = 0``).  With
        ``tau_v = 0`` it is comparable to :meth:`LinearModel.tf` of :func:`from_physical`
        plus the slow common-mode and supply-node poles the Eq. 12 structure leaves out.
    """

    s0, cmd, par = operating_point(params, p_s, p_L)
    h = np.array([1e-7, 10.0, 10.0, 1e-9, 1e-8, 10.0])
    if cmd != 0.0:
        h[0] = min(h[0], abs(cmd) / 10.0)  # stay on one side of the valve's null

    def f(s: np.ndarray, c: float) -> np.ndarray:
        out = np.empty(6)
        nl.rhs(s, c, par, out)
        return out

    n = 6
    A = np.empty((n, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = h[j]
        A[:, j] = (f(s0 + e, cmd) - f(s0 - e, cmd)) / (2 * h[j])
    B = ((f(s0, cmd + h[0]) - f(s0, cmd - h[0])) / (2 * h[0]))[:, None]
    C = np.array([[0.0, params.A_p, -params.A_p, 0.0, 0.0, 0.0]])
    if params.tau_v <= 0:
        # x_v follows the command: the derivative w.r.t. the command is the x_v column
        B = ((f(s0, cmd + h[0]) - f(s0, cmd - h[0])) / (2 * h[0]))[1:, None]
        A, C = A[1:, 1:], C[:, 1:]
    gain_in = params.K_a / params.i_n  # volts -> opening, below the current limit
    return control.ss(A, B * gain_in, C * params.K_fF, 0.0)

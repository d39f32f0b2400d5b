"""Flat SI parameter sets of the force-servo plant and of the PID that closes its loop.

Names follow the paper's nomenclature (A_p, V_t, beta_e, C_tp, K_q, ...).  The nonlinear
simulator, the linear model and the sizing stage all start from :class:`PlantParams`.  Both
are plain frozen dataclasses: the physics never sees the manifest's (pydantic) models; the
stages build these from the manifest (:mod:`hydrocli.stages.physics`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import Any

__all__ = ["PIDSettings", "PlantParams", "annulus_area"]

#: Parameters of :class:`LinearModel`, in the order of its fields.
PARAMETERS = (
    "K_a",
    "K_sv",
    "K_q",
    "K_ce",
    "A_p",
    "K_fF",
    "omega_m",
    "omega_r",
    "omega_h",
    "xi_h",
    "xi_m",
    "tau_v",
)
#: Parameters that enter G(s) only through its static gain K_a K_sv K_q A_p K_fF / K_ce.
GAIN_PARAMETERS = ("K_a", "K_sv", "K_q", "K_ce", "A_p", "K_fF")


@dataclass(frozen=True)
class PlantParams:
    """Physical parameters of the bench, SI units.

    Parameters
    ----------
    A_p : float
        Piston annulus area [m^2].
    x_max : float
        Stroke each side of centre [m].
    V_0 : float
        Chamber volume at mid stroke, incl. line [m^3]; V_t = 2 V_0.
    beta_e : float
        Effective bulk modulus [Pa].
    m_t, B_p, K : float
        Moving mass [kg], viscous damping [N s/m], load stiffness [N/m].
    C_tp : float
        Cross-piston leakage [m^3/s/Pa].
    Q_n, dp_n : float
        Valve rated flow [m^3/s] at rated drop [Pa] (both edges).
    K_v : float
        Per-edge flow coefficient at full opening [m^3/s/sqrt(Pa)] = Q_n / sqrt(dp_n/2).
    C_l : float
        Per-edge laminar null leakage [m^3/s/Pa].
    dp_tr : float
        Laminar/turbulent transition pressure for the sqrt regularisation [Pa].
    tau_v : float
        Spool time constant [s] (0 = pure gain).
    i_n, i_max : float
        Rated valve current [A]; amplifier current limit [A].
    K_a, K_fF : float
        Amplifier gain [A/V]; force-sensor gain [V/N].
    Q_pump, C_pump : float
        Theoretical pump flow [m^3/s]; pump loss coefficient [m^3/s/Pa].
    p_relief, K_rv : float
        Relief cracking pressure [Pa]; relief override gradient [m^3/s/Pa].
    V_s, beta_s : float
        Supply-node volume [m^3] and bulk modulus [Pa].
    k_s, k_r : float
        Supply / return line loss coefficients [Pa s^2/m^6].
    """

    A_p: float
    x_max: float
    V_0: float
    beta_e: float
    m_t: float
    B_p: float
    K: float
    C_tp: float
    Q_n: float
    dp_n: float
    K_v: float
    C_l: float
    dp_tr: float
    tau_v: float
    i_n: float
    i_max: float
    K_a: float
    K_fF: float
    Q_pump: float
    C_pump: float
    p_relief: float
    K_rv: float
    V_s: float
    beta_s: float
    k_s: float
    k_r: float

    @property
    def V_t(self) -> float:
        """Total compressed volume [m^3]."""
        return 2.0 * self.V_0

    @property
    def K_h(self) -> float:
        """Hydraulic stiffness 4 beta_e A_p^2 / V_t [N/m]."""
        return 4.0 * self.beta_e * self.A_p**2 / self.V_t

    def with_(self, **changes: float) -> PlantParams:
        """A copy with some parameters changed (field name -> SI value, e.g. ``p_relief``)."""
        return replace(self, **changes)

    def as_dict(self) -> dict[str, Any]:
        """The parameters as a plain dict (field name -> SI value)."""
        return asdict(self)


@dataclass(frozen=True)
class PIDSettings:
    """The discrete incremental PID (paper Eq. 19) that closes the loop in the simulator.

    Attributes
    ----------
    kp, ki, kd : per-sample gains of the incremental form, on the sensor-volt error [V/V]
    sample_time : controller sample time [s]
    output_limit : +/- limit on the controller output (amplifier input) [V]
    derivative_filter : first-order filter time constant on the derivative [s] (0 = none)
    """

    kp: float
    ki: float
    kd: float
    sample_time: float
    output_limit: float
    derivative_filter: float = 0.0


def annulus_area(bore: float, rod: float) -> float:
    """Effective area of a double-rod cylinder of bore D and rod d [m], pi/4 (D^2 - d^2) [m^2]."""
    return math.pi / 4.0 * (bore**2 - rod**2)

"""Flat SI parameter set of the force-servo plant, built from the manifest's bench section.

Names follow the paper's nomenclature (A_p, V_t, beta_e, C_tp, K_q, ...).  The nonlinear
simulator, the linear model and the sizing stage all start from :class:`PlantParams`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import Any

from hydrocli.manifest import Bench

__all__ = ["PlantParams", "annulus_area", "from_bench"]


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
        """A copy with some parameters changed (e.g. ``p_relief``).

        Parameters
        ----------
        **changes : float
            Field name -> new value (SI).

        Returns
        -------
        PlantParams
        """
        return replace(self, **changes)

    def as_dict(self) -> dict[str, Any]:
        """The parameters as a plain dict (field name -> SI value).

        Returns
        -------
        dict of str to float
        """
        return asdict(self)


def annulus_area(bore: float, rod: float) -> float:
    """Effective area of a double-rod cylinder, pi/4 (D^2 - d^2) [m^2].

    Parameters
    ----------
    bore : float
        Bore diameter D [m].
    rod : float
        Rod diameter d [m].

    Returns
    -------
    float
        Annulus area [m^2].
    """
    return math.pi / 4.0 * (bore**2 - rod**2)


def from_bench(bench: Bench) -> PlantParams:
    """Build :class:`PlantParams` from the manifest's bench section.

    Parameters
    ----------
    bench : hydrocli.manifest.Bench
        The bench hardware (SI units); the cylinder's bore and rod must be given.

    Returns
    -------
    PlantParams

    Raises
    ------
    hydrocli.errors.ManifestError
        If the bore or rod is not given (left to the sizing stage).
    """
    cyl, valve = bench.cylinder, bench.valve
    if cyl.bore is None or cyl.rod is None:
        from hydrocli.errors import ManifestError

        raise ManifestError(
            "manifest",
            "bench.cylinder.bore",
            "not given: the sizing stage proposes an ISO 3320 pair; write it into the manifest",
        )
    A_p = annulus_area(cyl.bore, cyl.rod)
    return PlantParams(
        A_p=A_p,
        x_max=cyl.stroke,
        V_0=A_p * cyl.stroke + cyl.line_volume,
        beta_e=bench.fluid.bulk_modulus,
        m_t=bench.load.mass,
        B_p=bench.load.damping,
        K=bench.load.stiffness,
        C_tp=cyl.cross_leakage,
        Q_n=valve.rated_flow,
        dp_n=valve.rated_pressure_drop,
        K_v=valve.rated_flow / math.sqrt(valve.rated_pressure_drop / 2.0),
        C_l=valve.null_leakage,
        dp_tr=valve.transition_pressure,
        tau_v=valve.time_constant,
        i_n=valve.rated_current,
        i_max=bench.amplifier.max_current,
        K_a=bench.amplifier.gain,
        K_fF=bench.sensor.gain,
        Q_pump=bench.pump.displacement * bench.pump.motor_speed,
        C_pump=bench.pump.leakage,
        p_relief=bench.relief.pressure,
        K_rv=bench.relief.override,
        V_s=bench.lines.supply_volume,
        beta_s=bench.lines.supply_bulk_modulus,
        k_s=bench.lines.supply_loss,
        k_r=bench.lines.return_loss,
    )

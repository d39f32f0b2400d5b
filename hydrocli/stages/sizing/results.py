"""The ``sizing`` stage's ``results`` keys: one spelling each, with its SI unit and meaning."""

from __future__ import annotations

from hydrocli.outputs import declare_checks
from hydrocli.stages.base import ResultKey as _K

__all__ = ["RESULT_KEYS"]

RESULT_KEYS: dict[str, _K] = {
    "bore": _K("m", "piston diameter D (given, or chosen from ISO 3320)"),
    "rod": _K("m", "rod diameter d (given, or chosen)"),
    "annulus_area": _K("m^2", "A_p = pi/4 (D^2 - d^2)"),
    "max_load_pressure": _K("Pa", "load pressure p_L at the max load, F_max / A_p"),
    "required_supply_pressure": _K("Pa", "p_L / load_pressure_ratio: supply the rule asks"),
    "flow_demand": _K("m^3/s", "A_p v_max"),
    "pump_flow_theoretical": _K("m^3/s", "pump displacement x motor speed"),
    "pump_flow": _K("m^3/s", "theoretical pump flow x eta_v"),
    "pump_displacement_needed": _K("m^3/rev", "flow demand / (n eta_v)"),
    "motor_power_needed": _K("W", "max(p_s, p_L / (2/3)) Q_th / eta_m (eta_v cancels)"),
    "valve_pressure_drop": _K("Pa", "p_s - p_L: the valve's drop at the max load"),
    "valve_flow_at_drop": _K("m^3/s", "valve flow at that drop, q_N sqrt(dp / dp_N)"),
    "pressure_line_diameter": _K("m", "sqrt(4 Q / (pi v)), pressure line"),
    "return_line_diameter": _K("m", "return line"),
    "suction_line_diameter": _K("m", "suction line"),
    "hydraulic_stiffness": _K("N/m", "K_h = 4 beta_e A_p^2 / V_t"),
    "omega_h": _K("rad/s", "hydraulic natural frequency sqrt(K_h / m_t)"),
    "omega_h_with_load_spring": _K("rad/s", "sqrt((K_h + K) / m_t)"),
    "force_bandwidth_valve_allows": _K(
        "Hz", "1.4 / tau_v / 3: the force loop's bandwidth the valve allows (absent: tau_v 0)"
    ),
    "sensor_gain": _K("V/N", "K_fF = sensor output span / sensor range"),
    "amplifier_gain": _K("A/V", "K_a = max current / input span"),
    "pipe_wall_needed": _K("m", "Barlow wall thickness for the pressure line"),
    "pipe_velocity": _K("m/s", "mean velocity in the chosen pipe (if a pipe is given)"),
    "cylinder_chosen": _K("", "true if the cylinder was chosen rather than given"),
    "requirements": _K(
        "",
        "max_load, rated_pressure, stroke, max_piston_speed: value (SI), unit, from "
        "(manifest, or the bench key it was derived from)",
    ),
    "checks": _K(
        "", "design checks: name, value, limit, unit, kind (<=, >=), margin, passed, message"
    ),
    "checks_failed": _K("", "names of the failed checks"),
}

#: The checks this stage registers, each with the cause it stands for (the report's overview
#: groups failures by it; tests/test_checks_fail.py makes every one fail).
CHECKS: tuple[str, ...] = declare_checks(
    {
        "load_pressure_within_2/3_supply": "bench design",
        "force_reachable_at_rated_pressure": "bench design",
        "sensor_range_covers_max_load": "bench design",
        "cylinder_stroke_covers_requirement": "bench design",
        "pump_flow_covers_demand": "bench design",
        "motor_power_sufficient": "bench design",
        "valve_flow_covers_demand": "manifest assumption",
        "relief_rated_flow_covers_pump": "bench design",
        "relief_range_covers_working_pressure": "bench design",
        "pipe_diameter_keeps_velocity": "bench design",
        "pipe_wall_holds_pressure": "bench design",
        "valve_drop_positive_at_max_load": "bench design",
        "valve_bandwidth_covers_force_bandwidth": "bench design",
    }
)

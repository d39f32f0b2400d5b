# Miniature rig: 25/12 mm cylinder, 21 MPa, 4 L/min valve, 5 kg load.
# A bench a new user brings (issue 25): no controller section -- the PID is designed from the
# bench's linearisation at the operating point to the default margins.  Stage parameters are
# short for CI; data-sheet values where given, DERIVED ones say from what.
experiment: miniature
description: >
  Miniature rig: 25/12 mm cylinder, 21 MPa, 4 L/min valve, 5 kg load.
seed: 3

bench:
  cylinder:
    bore: 25 mm
    rod: 12 mm
    stroke: 25 mm
    line_volume: 2e-05 m^3
    cross_leakage: 1e-13 m^3/s/Pa
  fluid:
    bulk_modulus: 700 MPa
    density: 870 kg/m^3
  load:
    mass: 5 kg
    damping: 2651 N*s/m     # DERIVED: xi = 0.2 at sqrt((K_h + K) / m) = 1326 rad/s
    stiffness: 2e+06 N/m
  valve:
    rated_flow: 4 L/min
    rated_pressure_drop: 7 MPa
    rated_current: 10 mA
    time_constant: 1.5 ms
    null_leakage: 2e-13 m^3/s/Pa
    transition_pressure: 0.1 MPa
  amplifier:
    gain: 1 mA/V             # DERIVED: rated current over a 10 V command
    max_current: 10 mA
    supply_voltage: 24 V
  sensor:
    gain: 2 mV/N           # DERIVED: 10 V over the range
    range: 5 kN
    noise: 0 N
  pump:
    displacement: 2.905 mL/rev   # DERIVED: the valve's flow at its max-load drop, at 1450 rpm
    motor_speed: 1450 rpm
    motor_power: 2.2 kW             # DERIVED: next motor above p Q / 0.85 + 15 %
    leakage: 2.675e-13 m^3/s/Pa     # DERIVED: eta_v = 0.92 at the relief setting
  relief:
    pressure: 21 MPa
    override: 2.106e-10 m^3/s/Pa   # DERIVED: 1.5 x the pump flow over 0.5 MPa
    rated_flow: 10 L/min
    max_pressure: 31.5 MPa
  lines:
    supply_volume: 1 L
    supply_bulk_modulus: 700 MPa
    supply_loss: 4.5e+13 Pa*s^2/m^6    # DERIVED: 0.2 MPa at the valve's rated flow
    return_loss: 1.575e+13 Pa*s^2/m^6    # DERIVED: 0.07 MPa at the valve's rated flow

artefacts:
  sizing: sizing.h5
  pressure_sweep: pressure_sweep.h5
  orthogonal: orthogonal.h5
  datagen: datagen.h5
  identify: identify.h5
  tune: tune.h5
  bench: bench.h5

stages:
  sizing:
    writes: sizing
    requirements: {}
  pressure_sweep:
    reads: [sizing]
    writes: pressure_sweep
    points: 4
    force_points: 2
    duration: 0.3 s
    late_window: 0.1 s
    fit_degrees: [2]
    degree: 2
  orthogonal:
    writes: orthogonal
    array: auto
    factors:
      K_q: {scale: [0.8, 1.0, 1.2]}
      omega_r: {scale: [0.7, 1.0, 1.3]}
      omega_h: {scale: [0.9, 1.0, 1.1]}
      xi_h: {scale: [0.8, 1.0, 1.2]}
    duration: 0.3 s
  datagen:
    writes: datagen
    noise_std: 5 N           # DERIVED: 0.1 % of the range
  identify:
    reads: [datagen, orthogonal]
    writes: identify
  tune:
    reads: [identify]
    writes: tune
    duration: 0.3 s
    optimiser: {maxiter: 4, popsize: 4}
    bppid: {credit_seeds: 2}
    scenarios:
      - {name: unit_step}
      - {name: force_half, force: 2.5 kN}   # DERIVED: half the range
  bench:
    reads: [tune]
    writes: bench
    watchdog: 0.5 s
    sample_timeout: 0.25 s
    force_limit: 5.25 kN
    profile:
      - {force: 0 N, duration: 0.05 s}
      - {force: 2.5 kN, duration: 0.3 s}

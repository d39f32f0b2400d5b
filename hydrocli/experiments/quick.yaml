# A small, fast variant of the paper manifest (for CI and a first look).
# Hydraulic Pressure Test Bench".  Components from the paper's Table 1; physical values the
# paper does not give are the reasoned set of docs/plant-parameters.md (marked "assumed").
# Output: ./results/paper/ (relative to where hydrocli runs) unless `output:` is set.
experiment: quick
description: >
  Servo-valve-controlled symmetric cylinder, closed-loop force control; 6 MPa rated,
  10 kN maximum load, +/-100 mm stroke.
seed: 20240201

bench:
  cylinder:
    bore: 63 mm                 # Table 1
    rod: 35 mm                  # Table 1
    stroke: 100 mm              # each side of centre
    line_volume: 1.13e-4 m^3    # assumed: ~1 m of 12 mm bore hose per side
    cross_leakage: 1e-13 m^3/s/Pa   # assumed
  fluid:
    bulk_modulus: 300 MPa       # assumed: effective, with hose compliance and air
    density: 870 kg/m^3
  load:
    mass: 159 kg                # chosen so the linearised pole pair is at 244 rad/s (paper)
    damping: 1.55e4 N*s/m       # chosen so that pair has xi = 0.2 (paper: 2 xi/w = 1.64e-3)
    stiffness: 1e6 N/m          # assumed: 10 kN at 10 mm
  valve:
    model: 4WSE2EM6-2X
    rated_flow: 20 L/min        # Table 1
    rated_pressure_drop: 7 MPa  # usual servo-valve rating convention (35 bar per edge)
    rated_current: 810 mA       # taken equal to the amplifier maximum
    time_constant: 2 ms         # assumed; 0 reproduces the paper's pure gain
    null_leakage: 2e-13 m^3/s/Pa
    transition_pressure: 0.1 MPa
  amplifier:
    model: NB2000
    gain: 33.75 mA/V            # paper Eq. 11
    max_current: 810 mA
    supply_voltage: 24 V
  sensor:
    gain: 1 mV/N                # paper Eq. 10: 10 V per 10 kN
    range: 10 kN
    noise: 0 N
  pump:
    model: CBGF1018
    displacement: 18 mL/rev
    motor_speed: 1440 rpm       # Y2-132S-4
    motor_power: 5.5 kW
    leakage: 5.76e-12 m^3/s/Pa  # assumed: eta_v = 0.92 at 6 MPa
  relief:
    model: DBDS6G10/200
    pressure: 6 MPa
    override: 1e-9 m^3/s/Pa     # assumed: 30 L/min over 0.5 MPa
    rated_flow: 30 L/min
    max_pressure: 20 MPa
  lines:
    supply_volume: 0.5 L
    supply_bulk_modulus: 300 MPa
    supply_loss: 2.7e12 Pa*s^2/m^6   # 0.3 MPa at 20 L/min
    return_loss: 9e11 Pa*s^2/m^6     # 0.1 MPa at 20 L/min

controller:          # the paper's empirically tuned PID (Eq. 19, per-sample gains)
  kp: 9
  ki: 0.9
  kd: 0.2
  sample_time: 1 ms
  output_limit: 24 V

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
    requirements:
      max_load: 10 kN
      rated_pressure: 6 MPa
      stroke: 100 mm
      max_piston_speed: 0.08 m/s      # assumed: the paper gives none
      pipe_inner_diameter: 16 mm      # Table 1
      pipe_wall: 2 mm                 # Table 1
  pressure_sweep:             # small grid for CI
    writes: pressure_sweep
    pressures: [4.3 MPa, 5 MPa, 5.7 MPa, 6.4 MPa]
    forces: [2 kN, 6 kN, 10 kN]
    duration: 0.5 s
    criterion: iae
    late_window: 0.1 s
    fit_degrees: [2, 3]
    degree: 2
  orthogonal:                 # small design for CI: four factors at three levels, L9(3^4)
    writes: orthogonal
    array: auto
    factors:
      K_q: {scale: [0.8, 1.0, 1.2]}
      omega_r: {scale: [0.7, 1.0, 1.3]}
      omega_h: {levels: [214 rad/s, 244 rad/s, 274 rad/s]}
      xi_h: {scale: [0.8, 1.0, 1.2]}
    duration: 0.5 s
    rank_by: overshoot
    select: 2
  datagen:                    # short record for CI
    writes: datagen
    configuration: closed_loop
    duration: 3 s
    sample_time: 10 ms
    excitation: {kind: random_steps, n_steps: 300, low: 0 N, high: 10 kN}
    noise_std: 10 N
  identify:
    reads: [datagen, orthogonal]
    writes: identify
    estimation: {start: 0 s, stop: 1.5 s}
    validation: {start: 1.5 s, stop: 3 s}
    svf: {kind: poisson, cutoff: 30 rad/s}
  tune:                       # short scenarios, small optimiser search
    reads: [identify]
    writes: tune
    duration: 0.3 s
    optimiser: {maxiter: 5, popsize: 5}
    scenarios:
      - {name: unit_step}
      - {name: force_5kN, force: 5 kN}
      - {name: plant_change, change_at: 0.15 s, change_gain: 0.5, after: 2.0}
  bench:                      # short profile on the simulator
    reads: [tune]
    writes: bench
    watchdog: 0.5 s             # generous: CI machines are loaded (real benches: 100 ms)
    sample_timeout: 0.25 s
    profile:
      - {force: 0 N, duration: 0.05 s}
      - {force: 5 kN, duration: 0.5 s}
      - {force: 2 kN, duration: 0.3 s}

# The study as published: Fang, Wang & Zhang, "Design and Control System Research of
# Hydraulic Pressure Test Bench".  Components from the paper's Table 1; physical values the
# paper does not give are the reasoned set of docs/plant-parameters.md (marked "assumed").
# Output: ./results/paper/ (relative to where hydrocli runs) unless `output:` is set.
experiment: paper
description: >
  Servo-valve-controlled symmetric cylinder, closed-loop force control; 6 MPa rated,
  10 kN maximum load, +/-100 mm stroke.
seed: 20240201
reference: paper              # the report compares this run with the paper's numbers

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
  sample_time: 1 ms           # hydrocli's choice: the paper states no controller rate
  output_limit: 24 V          # hydrocli's choice: the amplifier's supply; no limit stated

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
  pressure_sweep:             # paper Figs 2-3: relief pressure x step force on the nonlinear plant
    writes: pressure_sweep
    pressures: [4.246 MPa, 4.468 MPa, 4.684 MPa, 4.904 MPa, 5.122 MPa, 5.34 MPa, 5.558 MPa,
                5.776 MPa, 5.994 MPa, 6.225 MPa, 6.375 MPa]   # the paper's 11 points
    pressure_is: supply         # relief "operating pressure" = settled supply (gauge) pressure
    forces: [1 kN, 2 kN, 3 kN, 4 kN, 5 kN, 6 kN, 7 kN, 8 kN, 9 kN, 10 kN]
    duration: 1 s
    criterion: iae              # also computed: late_mean_abs, peak
    late_window: 0.2 s
    fit_degrees: [2, 3, 4]
    degree: 3
  orthogonal:                 # Tables 2-4: five factors at four levels in L16(4^5)
    writes: orthogonal
    array: L16(4^5)
    # The paper's level numbers are in unstated scaled units; here each factor keeps the
    # paper's spread relative to its level 2, applied to our nominal model (scale: x nominal),
    # except omega_h, whose levels are absolute (our nominal 244 rad/s is the paper's level 2).
    factors:
      K_sv: {scale: [0.7201, 1.0, 1.2601, 1.5302]}       # paper A: 8, 11.11, 14, 17
      K_q: {scale: [0.7, 1.0, 1.3, 1.6]}                 # paper B: 7, 10, 13, 16
      K_ce: {scale: [0.6809, 1.0, 1.3191, 1.6383]}       # paper C: 6.4, 9.4, 12.4, 15.4
      omega_r: {scale: [0.6269, 1.0, 1.3731, 1.7463]}    # paper D: 0.168 ... 0.468 (Table 2)
      omega_h: {levels: [214 rad/s, 244 rad/s, 274 rad/s, 304 rad/s]}  # paper E ("30" = 304)
    response: closed_loop_step  # unit step through the manifest's PID, as the paper
    amplitude: 1 V              # sensor volts: 1 kN
    duration: 2 s
    rank_by: overshoot          # the paper's evaluation index
    select: 2                   # parameters handed to identify
  datagen:                    # paper Figs 6-8: the paper's "random" source through the nonlinear plant
    writes: datagen
    configuration: closed_loop  # with the manifest's PID, as the paper's AMESim model
    duration: 10 s
    sample_time: 10 ms          # the paper's; a multiple of controller.sample_time
    excitation: {kind: random_steps, n_steps: 1002, low: 0 N, high: 10 kN}
    noise_std: 10 N             # assumed: 0.1 % of the 10 kN range
    adc: {bits: 12, low: -12 V, high: 12 V}   # assumed: 12-bit +-12 V input (no clipping at 10 V)
  identify:                   # Eq. 13-15, Figs 9-11: the parameters the orthogonal stage selected
    reads: [datagen, orthogonal]
    writes: identify
    estimation: {start: 0 s, stop: 5 s}     # the paper's "select range": first 5 s
    validation: {start: 5 s, stop: 10 s}    # ... and last 5 s
    offset: none
    svf: {kind: poisson, cutoff: 30 rad/s}  # equation-error start values
    initial: estimated          # initial-condition convention of the output-error fit
    plain_tf: {nb: 2, na: 4}    # unstructured comparison, same orders as the structure
    # valve_time_constant: default bench.valve.time_constant (2 ms) -> Eq. 13 x 1/(tau s + 1);
    # 0 s gives Eq. 13 exactly (the paper's pure-gain valve, Eq. 9)
  tune:                       # Figs 12-16: the manifest's PID, BP-PID 4-12-3, and an optimised PID
    reads: [identify]
    writes: tune
    model: identified           # the identify artefact's model/num, model/den
    duration: 1 s
    controllers: [pid, optimised, bppid]
    # hidden 12 is the paper's (Fig. 14); learning_rate, momentum and the gain ranges are
    # hydrocli's choices: the paper states none of them (default ranges: 0 to 2 x the PID)
    bppid: {hidden: 12, learning_rate: 5, momentum: 0.05, sensitivity: model, export: trained,
            kp_range: [0, 20], ki_range: [0, 2], kd_range: [0, 1]}
    optimiser: {overshoot_max: 5, damping_min: 0.3}
    # scenarios (default): unit_step, force_2kN/5kN/8kN, plant_change (K_q x 0.5 half-way), noise
    # Monte Carlo over manufacturing/operating spreads (relative std, truncated normal): how the
    # BP-PID's adaptivity claim holds up against fixed gains on plants that are not the model
    # (draws: the default 1000, enough for +/-1.4 percentile points on the p5/p95)
    robustness: {spreads: {K_q: 0.1, omega_r: 0.2, omega_h: 0.1, xi_h: 0.2}}
  bench:                      # "Experiment", Figs 17-18: the tuned controllers in closed loop
    reads: [tune]
    writes: bench
    target: simulator           # a real bench: hydrocli bench --target serial --port /dev/ttyUSB0
    # rate: the tuned controllers' sample rate (controller.sample_time: 1 ms -> 1 kHz, hydrocli's
    # choice); the paper states no bench or controller rate (its identification data were
    # sampled at 10 ms)
    profile:                    # the paper's 5 kN step (Fig. 18), then a few other levels
      - {force: 0 N, duration: 0.1 s}
      - {force: 5 kN, duration: 1.5 s}
      - {force: 2 kN, duration: 1 s}
      - {force: 8 kN, duration: 1 s}
      - {force: 5 kN, duration: 1 s}
    force_noise: 10 N           # assumed, as datagen: 0.1 % of the 10 kN range
    force_limit: 10.5 kN        # interlocks (host and device)
    watchdog: 100 ms            # device: valve to 0 V without commands

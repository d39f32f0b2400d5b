# Small bench: 40 mm bore, 16 MPa, 10 L/min valve, 50 kg moving mass.
# One of the six bench manifests that CI runs end to end (tests/test_benches.py).  Stage
# parameters are sized for a short run (short sweeps, tuning and bench profile; the
# identification record is the bench-derived one); remove them to get the bench defaults.  Keys marked REQUIREMENT say what the bench must do; DERIVED ones
# follow from other values (the comment says from what); the rest are data-sheet values.
experiment: small
description: >
  Small bench: 40 mm bore, 16 MPa, 10 L/min valve, 50 kg moving mass.
seed: 1
# operating_pressure: sweep     # default: datagen, identify, tune and bench run at the
#                               # pressure the sweep chooses; or pin one, e.g. 8 MPa

bench:
  cylinder:
    bore: 40 mm
    rod: 22 mm                    # ISO 3320, d/D ~ 0.56
    stroke: 50 mm              # each side of centre
    line_volume: 3e-05 m^3      # valve-to-chamber hose, per side
    cross_leakage: 1e-13 m^3/s/Pa
  fluid:
    bulk_modulus: 700 MPa        # effective, hoses included
    density: 870 kg/m^3
  load:
    mass: 50 kg
    damping: 1.116e+04 N*s/m      # DERIVED: xi = 0.2 at sqrt((K_h + K) / m) = 558 rad/s
    stiffness: 1e+06 N/m        # the load spring (8 kN at 8 mm)
  valve:
    rated_flow: 10 L/min
    rated_pressure_drop: 7 MPa    # data-sheet convention (both edges)
    rated_current: 40 mA
    time_constant: 2 ms
    null_leakage: 2e-13 m^3/s/Pa
    transition_pressure: 0.1 MPa
  amplifier:
    gain: 4 mA/V             # DERIVED: rated current over a 10 V command
    max_current: 40 mA
    supply_voltage: 24 V
  sensor:
    gain: 1.25 mV/N            # DERIVED: 10 V over the range
    range: 8 kN              # REQUIREMENT (via sizing's default max_load): the largest force
    noise: 0 N
  pump:
    displacement: 8.276 mL/rev      # DERIVED: 1.2 x the valve's rated flow at 1450 rpm
    motor_speed: 1450 rpm
    motor_power: 5.5 kW        # DERIVED: next motor above p Q_th / eta_m + 15 %
    leakage: 1e-12 m^3/s/Pa   # DERIVED: eta_v = 0.92 at the relief setting
  relief:
    pressure: 16 MPa            # REQUIREMENT (via sizing's default rated_pressure)
    override: 6e-10 m^3/s/Pa   # DERIVED: 1.5 x the pump flow over 0.5 MPa
    rated_flow: 18 L/min
    max_pressure: 25.6 MPa
  lines:
    supply_volume: 0.5 L
    supply_bulk_modulus: 700 MPa
    supply_loss: 7.2e+12 Pa*s^2/m^6    # DERIVED: 0.2 MPa at the valve's rated flow
    return_loss: 2.52e+12 Pa*s^2/m^6    # DERIVED: 0.07 MPa at the valve's rated flow

controller:         # this bench's PID (per-sample gains of the incremental form)
  kp: 0.6492
  ki: 0.00325
  kd: 0
  sample_time: 1 ms
  output_limit: 10 V

artefacts:
  sizing: sizing.h5
  pressure_sweep: pressure_sweep.h5
  orthogonal: orthogonal.h5
  datagen: datagen.h5
  identify: identify.h5
  tune: tune.h5
  bench: bench.h5

stages:
  sizing:                     # requirements default to the bench: max_load = sensor range,
    writes: sizing            # rated_pressure = relief setting, stroke = cylinder stroke,
    requirements: {}          # piston speed = the pump's flow / A_p (no load)
  pressure_sweep:             # band and forces default from the bench (short grid for CI)
    reads: [sizing]
    writes: pressure_sweep
    points: 5
    force_points: 3
    duration: 0.4 s
    late_window: 0.1 s
    fit_degrees: [2, 3]
    degree: 2
  orthogonal:                 # levels relative to this bench's nominal model
    writes: orthogonal
    array: auto
    factors:
      K_q: {scale: [0.8, 1.0, 1.2]}
      omega_r: {scale: [0.7, 1.0, 1.3]}
      omega_h: {scale: [0.9, 1.0, 1.1]}
      xi_h: {scale: [0.8, 1.0, 1.2]}
    amplitude: 1 V            # DERIVED: 10 % of the sensor range (0.8 kN)
    duration: 0.5 s
  datagen:                    # the bench's own experiment: open loop around the valve's
    writes: datagen           # null, record >= 10 x the slowest time constant, sample
                              # time, hold and small-signal levels from the linearisation
    noise_std: 8 N            # DERIVED: 0.1 % of the range
  identify:                   # estimation / validation: the record's halves
    reads: [datagen, orthogonal]
    writes: identify
  tune:
    reads: [identify]
    writes: tune
    duration: 0.5 s             # the bench profile's first step lasts as long
    optimiser: {maxiter: 5, popsize: 5}
    bppid: {credit_seeds: 2}
    scenarios:
      - {name: unit_step}
      - {name: force_half, force: 4 kN}         # DERIVED: half the range
      - {name: plant_change, change_at: 0.25 s, change_gain: 0.5, after: 2.0}
  bench:                      # short profile on the simulator
    reads: [tune]
    writes: bench
    watchdog: 0.5 s
    sample_timeout: 0.25 s
    force_limit: 8.4 kN          # DERIVED: 105 % of the range
    profile:
      - {force: 0 N, duration: 0.05 s}
      - {force: 4 kN, duration: 0.5 s}
      - {force: 1.6 kN, duration: 0.3 s}

# The paper's bench, its study designed from the bench: every stage default derived from the
# bench (Fang, Wang & Zhang, Table 1 and the reasoned set of docs/plant-parameters.md), with
# the paper as the reference.  The report then shows what the paper's study gives when its
# experiment is designed from its own bench rather than copied from the paper: the pressure
# band from the load and the relief valve, the forces from the sensor range, the orthogonal
# levels relative to the bench's model, an identification record long enough to see the
# static gain and sampled above the loop's crossover, the controllers tuned on it.
# Compare with `paper` (the paper's experiment as printed).  CI runs it end to end
# (tests/test_paper_derived.py).
experiment: paper-derived
description: >
  The paper's bench (servo-valve-controlled symmetric cylinder, 6 MPa rated, 10 kN, +/-100 mm)
  with every stage's experiment derived from the bench.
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

stages:                       # no experiment keys: each stage's defaults come from the bench
  sizing:
    writes: sizing
    requirements:
      max_load: 10 kN               # the paper's requirements (section 2)
      rated_pressure: 6 MPa
      stroke: 100 mm
      pipe_inner_diameter: 16 mm    # Table 1
      pipe_wall: 2 mm               # Table 1
  pressure_sweep:
    reads: [sizing]
    writes: pressure_sweep
  orthogonal:
    writes: orthogonal
  datagen:
    writes: datagen
  identify:
    reads: [datagen, orthogonal]
    writes: identify
  tune:
    reads: [identify]
    writes: tune
  bench:
    reads: [tune]
    writes: bench

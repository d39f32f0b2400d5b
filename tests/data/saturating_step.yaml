# A saturating step (issue 25, item 3): the long-hose rig with a PID that asks 24 V of an
# amplifier that saturates at 10 V (max_current / gain) and a 4.8 kN step that drives it there.
# tune's model clamps where the valve does, so tune and the bench agree on the overshoot.
experiment: saturating-step
seed: 3
operating_pressure: 5 MPa
controller:
  kp: 3
  ki: 0.06
  kd: 0
  output_limit: 24 V      # more than the valve takes: clamped to 10 V, and a failed check
bench:
  amplifier:
    gain: 4 mA/V
    max_current: 40 mA
    supply_voltage: 24 V
  cylinder:
    bore: 63 mm
    cross_leakage: 1e-13 m^3/s/Pa
    line_volume: 0.0015 m^3
    rod: 36 mm
    stroke: 100 mm
  fluid:
    bulk_modulus: 300 MPa
    density: 870 kg/m^3
  lines:
    return_loss: 1.575e+11 Pa*s^2/m^6
    supply_bulk_modulus: 300 MPa
    supply_loss: 4.5e+11 Pa*s^2/m^6
    supply_volume: 1 L
  load:
    damping: 1.065e+04 N*s/m
    mass: 200 kg
    stiffness: 2e+06 N/m
  pump:
    displacement: 15.26 mL/rev
    leakage: 5.901e-12 m^3/s/Pa
    motor_power: 3 kW
    motor_speed: 1450 rpm
  relief:
    max_pressure: 10 MPa
    override: 1.106e-09 m^3/s/Pa
    pressure: 5 MPa
    rated_flow: 60 L/min
  sensor:
    gain: 1.667 mV/N
    noise: 0 N
    range: 6 kN
  valve:
    null_leakage: 2e-13 m^3/s/Pa
    rated_current: 40 mA
    rated_flow: 40 L/min
    rated_pressure_drop: 7 MPa
    time_constant: 3 ms
    transition_pressure: 0.1 MPa

artefacts:
  datagen: datagen.h5
  identify: identify.h5
  tune: tune.h5
  bench: bench.h5

stages:
  datagen:
    writes: datagen
    noise_std: 6 N
  identify:
    reads: [datagen]
    writes: identify
    parameters: [K_q, omega_h]
  tune:
    reads: [identify]
    writes: tune
    model: nominal
    controllers: [pid]
    duration: 0.5 s
    scenarios:
      - {name: big, force: 4.8 kN}
  bench:
    reads: [tune]
    writes: bench
    watchdog: 0.5 s
    sample_timeout: 0.25 s
    force_limit: 6.3 kN
    profile:
      - {force: 0 N, duration: 0.05 s}
      - {force: 4.8 kN, duration: 0.5 s}

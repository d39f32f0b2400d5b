"""``datagen``: an identification data set -- simulated through the nonlinear plant, or imported.

Simulated: an excitation drives the **nonlinear** plant
(:mod:`hydrocli.plant.nonlinear`), not the linear model it is meant to identify, either in
closed loop with the manifest's controller (the excitation is the force command, in N) or in
open loop (the excitation is the valve command, in V).

Sampling.  The controller runs at ``controller.sample_time``; the data are recorded at
``sample_time``, which must be an integer multiple ``k`` of it.  The recorded
force is the sensor signal at each recording instant (with noise, then ADC quantisation); the
recorded plant input ``u`` is the mean of the controller output over the recording interval
that follows (the recorded force command likewise) -- its zero-order-hold equivalent (it
preserves the integral, which is what a near-integrating plant responds to), so a ZOH model
at ``sample_time`` applies.  Inside each
controller sample the plant is integrated with a fixed RK4 step (``integrator_step``), fine
enough that the record does not depend on it (tested).  Sensor noise is added inside the loop
(the controller sees it); ADC quantisation is applied to the recorded force only.

Imported: a CSV or HDF5 recording of the real bench (time, plant input in V, measured force,
optionally the force command), column names and units from the manifest, checked (columns
present, numeric, finite, time increasing, uniform sampling unless ``resample`` is set,
plausible units) and turned into the same artefact.
"""

__all__: list[str] = []

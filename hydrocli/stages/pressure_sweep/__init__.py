"""Stage ``pressure_sweep``: the optimal working (relief) pressure.

For each relief-valve operating pressure and each step force command the closed loop (the
manifest's controller on the nonlinear plant) is simulated from a preload; the force error is
measured three ways (IAE, mean |error| over a late window, peak error); one of them, summed over
the forces, is fitted by polynomials in the pressure, and the fitted minimum is the optimal
working pressure.  How robust that optimum is gets reported beside it: the raw best grid point,
the fitted minimum for every degree asked, whether each is interior or at an edge of the range,
and the design rule p_L(max load) <= 2/3 p_s at the optimum.

"Relief valve operating pressure" is read as the supply pressure the gauge shows with the
valve closed and the pump flow passing the relief (``pressure_is: supply``, the default), so
``A_p p_s`` is the largest force reachable at that pressure; ``pressure_is: cracking`` takes
the values as cracking settings instead (the supply then sits above them by the override).

Defaults come from the bench (:func:`.sweep.default_band`): the pressures span from the
lowest supply that reaches the max load, plus the lines' loss at the valve's rated flow, up to
the bench's ceiling (the least of the relief setting, the cylinder's rating and what the
motor drives); the forces are 10 %, 20 %, ... 100 % of the max load (sizing's, when the sweep
reads it, else the sensor range).

The error falls with pressure on every bench (a fixed-gain loop gets faster as K_q grows with
sqrt(p_s - p_L)), so the "minimum of the cumulative error" criterion picks the top of whatever
range is swept.  The pressure recommended and passed on (``operating_pressure``, run by the
later stages under ``operating_pressure: sweep``) is chosen by a stated trade-off instead
(``recommend``, :mod:`hydrocli.doe.optimum`): the lowest pressure within ``within`` (10 %) of
the best summed error, or the least error x hydraulic power (``p_s`` times the pump's delivery,
nearly all of it throttled to heat while a force servo holds).  The fitted-minimum criterion (the
fitted minimum if the data support it, else the raw best point) is reported beside it and
can be chosen (``recommend: fitted_minimum``).

Figures are in :mod:`.figures`, the Markdown summary in :mod:`.summary`.
"""

__all__: list[str] = []

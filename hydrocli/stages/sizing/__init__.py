"""Stage ``sizing``: size and check the bench's components from its requirements.

Every computed quantity is a dataset with units; every check is recorded as pass/fail with its
margin and a one-line message (:func:`hydrocli.outputs.check`).  Requirements the manifest does
not give come from the bench section (:func:`resolve`): the sensor range is the largest load,
the relief setting the rated pressure, the cylinder's stroke the stroke, and the piston speed
what the pump delivers over the piston area (never what the valve gives: the valve must pass
it with the whole supply across it; a stated speed is checked at the max load's drop).  The
valve's 90 deg phase frequency is checked against 3 x the force bandwidth the manifest asks
(the valve makers' rule); without one, sizing reports the bandwidth the valve allows.  A
failed check is reported, not hidden (the report's overview turns red); ``--strict`` makes it
exit 1.  Input that no bench can meet
(no ISO 3320 bore carries the load) is a one-line error, exit 2.

The figure and the Markdown summary are in :mod:`.figures` and :mod:`.summary`.
"""

__all__: list[str] = []

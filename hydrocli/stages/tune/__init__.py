"""Stage ``tune``: compare PID, BP-PID and an optimised PID on the identified model.

The plant is the identified
continuous transfer function (identify artefact, datasets ``model/num`` and ``model/den``,
highest power first, V -> V), sampled with a zero-order hold at the controller sample time; or,
with ``model: nominal``, the linearised physics of the manifest's bench.

Controllers
    ``pid``        the manifest's fixed gains (per sample, Eq. 19);
    ``optimised``  fixed gains minimising ITAE with overshoot and peak-|u| limits (scipy);
    ``bppid``      the 4-12-3 BP network tuning Eq. 19 online, from seeded initial weights.
Each runs every scenario (unit step, force levels, a plant-gain change part-way, sensor noise)
from rest; BP-PID starts every scenario from the same initial weights and learns online.

Artefact: per scenario ``<scenario>/t`` and ``<scenario>/<controller>/{r,y,u,e,gains}``; the
tuned controllers under ``controllers/`` (:mod:`hydrocli.control.store`; rebuild them with
:func:`load_controllers`); ``results`` has the metrics table, margins, the robustness summary
and the effect of the BP-PID's online learning.
"""

__all__: list[str] = []

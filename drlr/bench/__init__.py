"""``drlr bench``: drlr's training loop against a raw-PyTorch floor, side by side.

::

    drlr bench [env=HalfCheetah-v5,open_drawer] [algos=sac,drlr] [frames=600] [rounds=3]
               [warmup=<frames>] [cores=0,1] [seed=0] [ref_steps=N] [out=<file.json>]

Each round runs every program once, each in its own subprocess pinned to one core
(``os.sched_setaffinity``) with one torch thread; with two cores two programs run side by side and
the order rotates every round, so a floor and a drlr run meet each core and each neighbour in turn.
The programs, per env:

- the floor of each algo asked for (:mod:`drlr.bench.families`: read from the algorithm
  registry, the loss family and whether it holds a reference policy): ``floor_sac``
  (:mod:`drlr.bench.floors.sac`), ``floor_drlr`` (:mod:`drlr.bench.floors.drlr`: SAC plus
  DRLR's comparison and bootstrap), ``floor_td3`` and ``floor_ibrl``
  (:mod:`drlr.bench.floors.td3`, the latter with IBRL's work for a frozen reference policy);
- drlr's own loop (:class:`drlr.run.training.TrainingRun`) for each algo, or each variant of
  one (``drlr:rule=drlr_per_sample``: :func:`~drlr.bench.overrides.algo_overrides`): ``logger=csv``, no
  evaluation, checkpoint or progress bar; ``init_random_frames`` is one collector batch, then
  ``warmup`` frames with updates, then the timed ``frames`` (collection + updates, every hook
  included).

Demo algorithms get demos and a reference policy prepared once before the rounds: the task's
shipped demos, else (gymnasium tasks) 1000 transitions of a uniform random policy written to an
``.npz``; a BC reference trained on them (``ref=bc``, ``ref_steps`` steps) and passed as
``reference.checkpoint``.

Printed: env steps/s, process CPU ms per env step and the ratio to the algo's floor (medians over
rounds), and the per-part CPU ms per env step of every program. drlr's parts are measured from
outside, by wrapping the run's objects (:class:`LoopProbe`): acting (the collector's policy call),
env (``step_and_maybe_reset``, transforms included), collector (the rest of ``rollout``), replay
(extend, sample, priority update), loss forward, backward, optimiser (clip, step, zero_grad),
target update; ``other`` is the rest of the loop (trainer, hooks, logging).

The modules, one responsibility each: :mod:`~drlr.bench.plan` (options, frame budgets, the
programs' command lines), :mod:`~drlr.bench.families` (algo -> floor),
:mod:`~drlr.bench.inputs` (demos and the reference), :mod:`~drlr.bench.schedule` (pinned
subprocesses, rounds), :mod:`~drlr.bench.result` (the result line and the parts),
:mod:`~drlr.bench.tables` (medians, ratios, tables), :mod:`~drlr.bench.worker` (drlr's loop
timed from outside), :mod:`~drlr.bench.command` (the verb), :mod:`drlr.bench.floors` (the
raw-PyTorch floors).
"""

from drlr.bench.command import bench
from drlr.bench.families import FLOORS, floor_of, loss_family
from drlr.bench.plan import DEFAULTS, Job, Plan, build_jobs, make_plan
from drlr.bench.result import PARTS, RESULT_PREFIX
from drlr.bench.tables import format_tables, summarise
from drlr.bench.worker import LoopProbe, WindowMarker, run_worker

__all__ = [
    "DEFAULTS",
    "FLOORS",
    "PARTS",
    "RESULT_PREFIX",
    "Job",
    "LoopProbe",
    "Plan",
    "WindowMarker",
    "bench",
    "build_jobs",
    "floor_of",
    "format_tables",
    "loss_family",
    "make_plan",
    "run_worker",
    "summarise",
]

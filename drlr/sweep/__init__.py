"""Sweeps: ``drlr train -m <overrides>`` trains every cell of a grid, one process per core.

::

    drlr train -m env=open_drawer,bucket_loading algo=drlr,ibrl,sac seed=10,11,12 \
        total_frames=10000 sweep.dir=sweeps/study1 sweep.jobs=2

- **Grid.** Overrides use Hydra's grammar (:class:`hydra.core.override_parser.overrides_parser.OverridesParser`):
  ``key=a,b,c``, ``seed=range(10,13)``, ``choice(...)``; the cells are the cartesian product of the
  sweep overrides in command order, as Hydra's basic sweeper makes them. Every other override is
  common to all cells.
- **Cells.** Each cell is a plain ``drlr train`` run in ``<sweep dir>/<cell>``, where ``<cell>`` is
  the cell's swept values joined by ``-`` (``open_drawer-drlr-10``); its output goes to
  ``<sweep dir>/logs/<cell>.log``.
- **Local launcher.** ``sweep.jobs`` cells run at once (default: one per usable core), each its own
  process pinned to one core (``sweep.cores``, default: the cores this process may use) with one
  torch/OpenMP thread, and killed with the sweep if the sweep dies.
- **Resume.** The sweep dir records the command and the grid (``sweep.yaml``). Running the same
  command again skips complete cells (latest checkpoint at ``total_frames``), resumes incomplete
  ones from their latest checkpoint, restarts cells killed before their first checkpoint, and
  leaves alone cells another process is running (a lock per cell in ``.locks/``).
- ``sweep.plan_only=true`` writes ``sweep.yaml`` and prints the grid without training; ``drlr
  report`` lists such cells as pending, with their estimated cost.
"""

"""Training progress off a terminal: plain lines, a few per run, not one per bar refresh.

``drlr train`` runs in a fresh interpreter with stdout and stderr captured (pipes, as with
``drlr train > log.txt 2>&1`` or a scheduler's log), on the default run's frame budget and batch
size (3,000 frames, 10 frames per batch: 300 bar refreshes), shrunk only in its networks and
update count so that it takes seconds.
"""

from __future__ import annotations

import re

from conftest import run_cli

from drlr.config import compose
from drlr.run.progress import LINES

SHRUNK = [
    "env=pendulum",
    "algo=sac",
    "algo.utd=0.1",
    "algo.batch_size=32",
    "algo.actor_net.hidden=[32,32]",
    "algo.critic_net.hidden=[32,32]",
    "eval.episodes=1",
    "logger=csv",
]
LINE = re.compile(r"^drlr: (\d+)/(\d+) frames \(\d+%\), \d+ frames/s(, eval return \S+)?$")


def test_off_a_terminal_progress_is_a_few_plain_lines(tmp_path):
    default = compose([])
    assert default.progress and int(default.total_frames) == 3000
    assert int(default.collector.frames_per_batch) == 10
    res = run_cli("train", *SHRUNK, f"run_dir={tmp_path / 'run'}", cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-2000:]
    assert "\r" not in res.stdout + res.stderr  # no bar redraws anywhere
    assert "frames/s" not in res.stderr
    progress = [ln for ln in res.stdout.splitlines() if "frames/s" in ln]
    assert all(LINE.match(ln) for ln in progress), progress
    assert 10 <= len(progress) <= LINES < 50
    frames = [int(LINE.match(ln).group(1)) for ln in progress]
    assert frames == sorted(frames) and frames[-1] == 3000
    assert "eval return" in progress[-1]  # the last evaluation's return is in the line

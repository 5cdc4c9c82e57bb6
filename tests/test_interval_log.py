"""Training metrics are logged as their mean over the log interval (drlr.run.interval_log).

Hand-built sequences of batches whose interval mean differs from the last batch's value, through
the real trainer class and TorchRL's CSV logger.
"""

from __future__ import annotations

import csv

import pytest
import torch
from tensordict import TensorDict
from torchrl.record.loggers import CSVLogger

from drlr.run.hooks import phase_shares
from drlr.run.interval_log import IntervalMeanTrainer, Weighted


def _trainer(tmp_path, log_interval: int = 20) -> IntervalMeanTrainer:
    return IntervalMeanTrainer(
        collector=None,
        total_frames=1000,
        frame_skip=1,
        optim_steps_per_batch=1,
        loss_module=torch.nn.Linear(1, 1),
        optimizer=None,
        logger=CSVLogger("run", log_dir=str(tmp_path)),
        log_interval=log_interval,
        progress_bar=False,
        save_trainer_file=None,
    )


def _logged(tmp_path, key: str) -> list[tuple[int, float]]:
    (path,) = tmp_path.rglob(f"{key.split('/')[-1]}.csv")
    with path.open() as f:
        return [(int(float(step)), float(value)) for step, value in csv.reader(f)]


def _feed(trainer, frames_and_values) -> None:
    for frames, values in frames_and_values:
        trainer.collected_frames = frames
        trainer._log(**values)


def test_a_logged_value_is_the_frame_weighted_mean_of_the_interval(tmp_path):
    trainer = _trainer(tmp_path)
    _feed(trainer, [(10, {"acting/ref_selected": Weighted(torch.tensor(1.0), 10)})])
    _feed(trainer, [(20, {"acting/ref_selected": Weighted(torch.tensor(1.0), 10)})])
    _feed(trainer, [(30, {"acting/ref_selected": Weighted(torch.tensor(0.0), 10)})])
    _feed(trainer, [(40, {"acting/ref_selected": Weighted(torch.tensor(0.5), 10)})])
    # TorchRL's gate writes at 30 (> 20 frames since 0), then at 60 at the earliest
    assert _logged(tmp_path, "acting/ref_selected") == [(30, pytest.approx(2 / 3))]
    assert trainer.interval_state()["acting/ref_selected"] == [5.0, 10.0]


def test_episode_metrics_weigh_the_episodes_that_ended(tmp_path):
    trainer = _trainer(tmp_path)
    _feed(trainer, [(10, {"train/success": Weighted(torch.tensor(1.0), 3)})])
    _feed(trainer, [(20, {})])  # no episode ended: nothing to average
    _feed(trainer, [(30, {"train/success": Weighted(torch.tensor(0.0), 1)})])
    assert _logged(tmp_path, "train/success") == [(30, 0.75)]  # 3 of 4 episodes, not (1 + 0) / 2


def test_plain_values_weigh_one_and_levels_are_written_as_they_are(tmp_path):
    trainer = _trainer(tmp_path)
    for frames, loss, size in [(10, 4.0, 100), (20, 2.0, 110), (30, 0.0, 120)]:
        _feed(trainer, [(frames, {"loss_qvalue": torch.tensor(loss), "replay/size": size})])
    assert _logged(tmp_path, "loss_qvalue") == [(30, 2.0)]
    assert _logged(tmp_path, "replay/size") == [(30, 120.0)]


def test_a_resumed_trainer_logs_what_an_uninterrupted_one_does(tmp_path):
    values = [(f, {"loss_actor": torch.tensor(float(f))}) for f in (10, 20, 30, 40, 50, 60, 70)]
    straight = _trainer(tmp_path / "straight")
    _feed(straight, values)
    first = _trainer(tmp_path / "first")
    _feed(first, values[:4])
    resumed = _trainer(tmp_path / "resumed")
    resumed.load_interval_state(first.interval_state())
    resumed._last_log.update(first._last_log)
    _feed(resumed, values[4:])
    want = _logged(tmp_path / "straight", "loss_actor")
    assert want == [(30, 20.0), (60, 50.0)]  # 40 was summed before the checkpoint
    assert (
        _logged(tmp_path / "first", "loss_actor") + _logged(tmp_path / "resumed", "loss_actor")
        == want
    )


def test_mus_share_by_episode_phase():
    flat = TensorDict(
        {
            "step_count": torch.tensor([[0], [50], [99], [100], [150], [310]]),
            "ref_selected": torch.tensor([[True], [True], [False], [False], [True], [True]]),
        },
        batch_size=[6],
    )
    shares = phase_shares(flat)
    assert set(shares) == {
        "acting/ref_selected_by_step/000-099",
        "acting/ref_selected_by_step/100-199",
        "acting/ref_selected_by_step/300-399",
    }
    first = shares["acting/ref_selected_by_step/000-099"]
    assert float(first.value) == pytest.approx(2 / 3) and first.weight == 3
    assert float(shares["acting/ref_selected_by_step/100-199"].value) == 0.5
    assert shares["acting/ref_selected_by_step/300-399"].weight == 1

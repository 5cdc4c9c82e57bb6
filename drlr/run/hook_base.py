"""The base of drlr's Trainer hooks whose state the run's checkpoint holds."""

from __future__ import annotations

from torchrl.trainers import TrainerHookBase


class StatelessHook(TrainerHookBase):
    """A hook whose state lives elsewhere (the run's checkpoint): nothing to save or load."""

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state_dict: dict) -> None:
        return None

"""Scripted bucket-loading expert (penetrate, curl, lift) and its evaluation.

The expert plays the operator of the paper's demonstrations:

- P1, penetrate: bucket level (``q_d2`` at the level attitude), boom down until the edge is in
  the pile, then the boom reference follows the face so that the edge stays ``dig_depth`` below
  the surface (``q_d1 = q1 + depth_gain * (depth - dig_depth)``: the "lift as you go" technique
  that keeps the cutting force under the rimpull), and ``tau_d`` equal to the observed scaled load
  torque (the paper's demonstrations assign the scaled ``tau_e`` to ``tau_d``).
- switch when the bucket is ``switch_fill`` full: ``q_d2 = -1`` latches P2&P3.
- P2&P3, curl and lift: bucket fully racked back (``q_d2 = -1``) at once, boom to full lift
  (``q_d1 = +1``) once the bucket has racked back past ``lift_after`` rad, then hold the end pose.

Beyond the observation it reads the env's ``fill_rate``, ``phase`` and ``edge_depth`` entries
(what an operator sees of the bucket and the pile). Pure torch, batched, picklable; ``noise`` is the std of Gaussian noise added
to its actions (then clipped to [-1, 1]) from its own generator.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from drlr import DrlrError
from drlr.envs.bucket_dynamics import LoaderParams


class BucketLoadingExpert(TensorDictModuleBase):
    """Penetrate-curl-lift operator for :class:`~drlr.envs.bucket_loading.BucketLoadingEnv`."""

    in_keys = ["observation", "fill_rate", "phase", "edge_depth"]
    out_keys = ["action"]

    def __init__(
        self,
        env=None,
        noise: float = 0.0,
        seed: int = 0,
        switch_fill: float = 0.9,
        dig_depth: float = 0.5,
        depth_gain: float = 0.5,
        lift_after: float = 0.4,
    ) -> None:
        super().__init__()
        if noise < 0:
            raise DrlrError(f"BucketLoadingExpert: noise must be >= 0, got {noise}")
        p = LoaderParams()
        lo, hi = p.bucket_range
        self.level = 2.0 * (0.0 - lo) / (hi - lo) - 1.0  # normalised q_d2 of the level bucket
        self.boom_lo, self.boom_span = p.boom_min, p.boom_max - p.boom_min
        self.noise, self.switch_fill = float(noise), float(switch_fill)
        self.dig_depth, self.depth_gain, self.lift_after = (
            float(dig_depth),
            float(depth_gain),
            float(lift_after),
        )
        self.seed = int(seed)
        self._generator: torch.Generator | None = None  # built on first use, in the acting process

    @property
    def generator(self) -> torch.Generator:
        """The noise generator, seeded with ``seed`` (a copy sent to a worker restarts from it)."""
        if self._generator is None:
            self._generator = torch.Generator().manual_seed(self.seed)
        return self._generator

    def __getstate__(self) -> dict:
        # torch.Generator state does not travel through shared-memory pickling of spawned workers
        return {**self.__dict__, "_generator": None}

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        obs = tensordict.get("observation")
        fill, phase, depth = (
            tensordict.get("fill_rate"),
            tensordict.get("phase"),
            tensordict.get("edge_depth"),
        )
        q1, q2, tau = obs[..., 0:1], obs[..., 1:2], obs[..., 3:4]
        dig = ~(phase | (fill >= self.switch_fill))
        follow = q1 + self.depth_gain * (depth - self.dig_depth)
        boom_dig = (2.0 * (follow - self.boom_lo) / self.boom_span - 1.0).clamp(-1.0, 1.0)
        racked = -q2 >= self.lift_after
        boom = torch.where(dig, boom_dig, torch.where(racked, 1.0, -1.0))
        bucket = torch.where(dig, self.level, -1.0)
        action = torch.cat([boom, bucket, tau.clamp(-1.0, 1.0)], -1)
        if self.noise > 0:
            eps = torch.randn(action.shape, generator=self.generator).to(action.device)
            action = (action + self.noise * eps).clamp(-1.0, 1.0)
        tensordict.set("action", action)
        return tensordict


def evaluate_expert(
    setting: str, episodes: int = 200, seed: int = 0, noise: float = 0.0, **task_kwargs
) -> dict:
    """Run ``episodes`` seeded expert episodes (batched) and average their final-step outcomes.

    Returns ``{"success_rate", "mean_fill", "mean_end_pose_error", "mean_return", "episodes"}``.
    """
    from drlr.envs.bucket_loading import make_bucket_loading_env

    env = make_bucket_loading_env(num_envs=episodes, seed=seed, setting=setting, **task_kwargs)
    expert = BucketLoadingExpert(env, noise=noise, seed=seed)
    with torch.no_grad():
        roll = env.rollout(env.horizon, policy=expert, break_when_any_done=False)
    last = roll[:, -1]["next"]
    return {
        "success_rate": float(last["success"].float().mean()),
        "mean_fill": float(last["fill_rate"].mean()),
        "mean_end_pose_error": float(last["end_pose_error"].mean()),
        "mean_return": float(roll["next", "reward"].sum(1).mean()),
        "episodes": episodes,
    }


def main(argv: list[str] | None = None) -> None:
    """``python -m drlr.envs.bucket_loading_expert [episodes=200] [seed=0] [noise=0.0]``.

    Prints the expert's success rate, mean fill, end-pose error and return for ``sand`` and
    ``stone``.
    """
    import sys

    args = dict(a.split("=", 1) for a in (sys.argv[1:] if argv is None else argv))
    episodes, seed = int(args.get("episodes", 200)), int(args.get("seed", 0))
    noise = float(args.get("noise", 0.0))
    for setting in ("sand", "stone"):
        out = evaluate_expert(setting, episodes=episodes, seed=seed, noise=noise)
        print(
            f"{setting:5s} episodes={episodes} seed={seed} noise={noise}: "
            f"success={out['success_rate']:.3f} fill={out['mean_fill']:.4f} "
            f"end_pose_error={out['mean_end_pose_error']:.4f} rad return={out['mean_return']:.2f}"
        )


if __name__ == "__main__":
    main()

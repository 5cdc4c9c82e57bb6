"""Where a run's tensors live: the ``device`` key (``auto | cpu | cuda | cuda:N``).

The learner (actor, critics and their targets, the reference policy, the losses and the
optimisers' state) lives on ``device``; ``auto`` is the first CUDA device when PyTorch sees one,
else the CPU. The data path stays where TorchRL puts it:

- the replay and demo storages stay in host memory (on disk with ``replay.storage=disk``); the
  sampler moves each training batch onto the learner's device, and the priorities back;
- MuJoCo and gymnasium tasks step on the CPU, and the collector moves observations to the
  policy's device and actions back (its ``policy_device`` and ``env_device``); the bucket-loading
  task is pure batched torch and steps on the learner's device with ``env.device=auto``;
- the evaluation env is cast to the learner's device with TorchRL's ``DeviceCastTransform``.

On the CPU nothing of this runs: ``device=cpu`` (or ``auto`` on a machine without CUDA) builds
and trains exactly what drlr did before the key existed (the golden runs,
``tests/test_learning_unchanged.py``). Checkpoints are always read onto the CPU first, so a run
trained on a GPU resumes, evaluates and exports on a machine without one, and the reverse.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import torch
from torch import nn

from drlr import DrlrError
from drlr.modules.device import on_cpu

CPU = torch.device("cpu")
TORCH_NATIVE_TASKS = ("bucket_loading",)  # tasks whose physics is batched torch (env.device=auto)


def resolve_device(name: Any) -> torch.device:
    """The learner's device for a ``device`` setting; one line when it names no usable device."""
    text = "auto" if name is None else str(name).strip().lower()
    if text == "auto":
        return torch.device("cuda") if torch.cuda.is_available() else CPU
    if text == "cpu":
        return CPU
    if text == "cuda" or text.startswith("cuda:"):
        index = text.partition(":")[2]
        if index and not index.isdigit():
            raise DrlrError(f"device={name}: use cuda or cuda:N with N a device index")
        if not torch.cuda.is_available():
            raise DrlrError(
                f"device={name}, but PyTorch sees no CUDA device here: use device=cpu "
                "(or device=auto, which takes a GPU when there is one)"
            )
        count = torch.cuda.device_count()
        if index and int(index) >= count:
            raise DrlrError(
                f"device={name}: this machine has {count} CUDA device(s), cuda:0 to cuda:{count - 1}"
            )
        return torch.device(text)
    raise DrlrError(f"device={name}: choose auto, cpu, cuda or cuda:N")


def env_device(env_cfg: Mapping[str, Any], learner: torch.device) -> torch.device:
    """Where the task steps: ``env.device=auto`` puts a torch-native task on the learner's device;
    every other task (MuJoCo, gymnasium) steps on the CPU."""
    wanted = str(env_cfg.get("device") or "cpu")
    if wanted == "auto" and env_cfg.get("name") in TORCH_NATIVE_TASKS and "id" not in env_cfg:
        return learner
    return CPU


def place_modules(device: torch.device, *modules: nn.Module | None) -> None:
    """Move the modules to ``device`` in place (their parameters stay the same objects, so
    optimisers built over them keep working); nothing on the CPU."""
    if on_cpu(device):
        return
    for module in modules:
        if module is not None:
            module.to(device)


def place_algorithm(algorithm: Any, device: torch.device) -> None:
    """Every module of a :class:`~drlr.losses.Algorithm` on ``device``: the loss (networks,
    targets, reference, demo states), the exploration policy and the evaluation policies."""
    policies = list(algorithm.extras.get("eval_policies", {}).values())
    place_modules(
        device, algorithm.loss, algorithm.exploration_policy, algorithm.eval_policy, *policies
    )


def cast_env(env: Any, device: torch.device) -> Any:
    """``env`` seen from ``device``: TorchRL's ``DeviceCastTransform``, appended to its transforms,
    moves its outputs there and the actions back; the env unchanged when it already steps there."""
    if torch.device(env.device or CPU) == torch.device(device):
        return env
    from torchrl.envs import DeviceCastTransform, TransformedEnv

    cast = DeviceCastTransform(device, env.device)
    if isinstance(env, TransformedEnv):
        env.append_transform(cast)
        return env
    return TransformedEnv(env, cast)


def collector_devices(learner: torch.device, env: torch.device) -> dict[str, torch.device]:
    """The collector's device arguments: the policy on the learner's device, the envs on theirs,
    the batches stored on the CPU (where the replay lives); none on the CPU (TorchRL's defaults,
    as before the key existed)."""
    if on_cpu(learner) and on_cpu(env):
        return {}
    return {"policy_device": learner, "env_device": env, "storing_device": CPU}

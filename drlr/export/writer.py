"""``drlr export``: a trained policy as one standalone ONNX or TorchScript file (docs/deploy.md).

The file maps the raw observation (``observation`` ``[batch, obs_dim]`` in the env's own dtype,
or one input per entry of a Dict observation: :mod:`drlr.export.inputs`) to the action: the RL
policy's deterministic action (``policy=rl``) or the action selector's (``policy=hybrid``), with
the observation preprocessing inside (:mod:`drlr.export.nets`). Loading it needs onnxruntime (or
torch for TorchScript) and nothing of drlr, TorchRL or the training code.

The run is opened as ``drlr eval`` opens it (:func:`drlr.run.inference.load_agent`: nothing is
unpickled, config entries naming code need ``allow_code=true``; docs/security.md). Before the file
is put in place, it is loaded back and run on real observations (random-action rollouts of the
task, and the run's demo states); its actions must match the torch policy's within
:data:`TOLERANCE`, else the command stops with one line and writes nothing. It then reports the
file's latency at batch one.
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict
from torch import nn
from torchrl.envs.utils import ExplorationType, set_exploration_type

from drlr import DrlrError
from drlr.config.compose import plain
from drlr.envs import make_base_env, observation_layout
from drlr.export.inputs import FlattenInputs, Input, feed, observation_inputs, split_observation
from drlr.export.nets import RLPolicyNet, deterministic_net, hybrid_net
from drlr.files.output_files import atomic_output, check_output_file
from drlr.run.inference import load_agent

FORMATS = ("onnx", "torchscript")
TOLERANCE = 1e-5
LATENCY_CALLS = 1000
CHECK_ROLLOUT_STEPS = 64  # random-action env steps whose observations the check runs on
CHECK_DEMO_STATES = 64  # demo states added to them (hybrid: where the reference matters)
INSTALL_HINT = "install the export extra: pip install 'drlr[export]'"

Runner = Callable[[list[np.ndarray]], np.ndarray]


def export_policy(
    checkpoint: str,
    fmt: str,
    out: str,
    policy: str = "rl",
    allow_code: bool = False,
    reference: str | None = None,
) -> dict[str, Any]:
    """Write the exported file to ``out`` and return what was checked and measured.

    ``reference``: a reference policy file for a run without its own ``reference.pt``.

    Returns ``{"path", "format", "policy", "frames", "inputs" (descriptions), "act_dim",
    "n_check", "max_diff", "ref_chosen" (hybrid), "demo_value" (DRLR rules), "p50_us",
    "p99_us", "bytes"}``.
    """
    if fmt not in FORMATS:
        raise DrlrError(f"unknown format={fmt!r}: choose one of {', '.join(FORMATS)}")
    if policy not in ("rl", "hybrid"):
        raise DrlrError(f"unknown policy={policy!r}: choose rl or hybrid")
    if not out:
        raise DrlrError("out=<file> is required (e.g. out=policy.onnx)")
    check_output_file(out, f"policy.{'onnx' if fmt == 'onnx' else 'pt'}")
    if fmt == "onnx":
        _require_onnx()
    algorithm, cfg, _, state = load_agent(checkpoint, allow_code, reference)
    policies = algorithm.extras.get("eval_policies", {"rl": algorithm.eval_policy})
    if policy not in policies:
        raise DrlrError(
            f"policy={policy} is not available for algo={cfg.algo.name} (no reference policy): "
            f"choose {', '.join(policies)}"
        )
    obs, inputs = check_observations(cfg, policies.get("hybrid"))
    if policy == "hybrid":
        net: nn.Module = hybrid_net(policies["hybrid"], algorithm.eval_policy)
    else:
        net = RLPolicyNet(deterministic_net(algorithm.eval_policy))
    expected = torch_actions(policies[policy], obs, per_state=policy == "hybrid")
    exported = FlattenInputs(net) if len(inputs) > 1 else net
    outputs = ["action", "ref_selected"] if policy == "hybrid" else ["action"]
    arrays = [x.numpy() for x in split_observation(obs, inputs)]
    path, run, info = _write_checked(exported, fmt, Path(out), inputs, outputs, arrays, expected)
    p50, p99 = latency(run, [a[:1] for a in arrays])
    info.update(
        path=path,
        format=fmt,
        policy=policy,
        frames=int(state["frames"]),
        inputs=[i.describe() for i in inputs],
        act_dim=expected.shape[-1],
        p50_us=p50,
        p99_us=p99,
        bytes=path.stat().st_size,
    )
    if policy == "hybrid":
        info["ref_chosen"] = int(net(obs)[1].sum())
        info["demo_value"] = float(net.demo_value) if net.use_demo_value else None
    return info


def _require_onnx() -> None:
    try:
        import onnxruntime  # noqa: F401
        import onnxscript  # noqa: F401
    except ImportError as exc:
        raise DrlrError(f"format=onnx needs {exc.name}: {INSTALL_HINT}") from exc


# ------------------------------------------------------------------------ the check's inputs


def check_observations(cfg: Any, selector: nn.Module | None) -> tuple[torch.Tensor, list[Input]]:
    """(real flat observations in the env's raw dtype, the file's inputs): a random-action
    rollout of the task and the run's demo states."""
    env_cfg = plain(cfg.env)
    env = make_base_env(env_cfg, seed=int(cfg.seed) + 30_000)
    try:
        torch.manual_seed(int(cfg.seed) + 30_000)
        rollout = env.rollout(CHECK_ROLLOUT_STEPS, break_when_any_done=False)
        obs = rollout["observation"].reshape(-1, rollout["observation"].shape[-1])
        inputs = observation_inputs(env, observation_layout(env_cfg), obs)
    finally:
        env.close()
    demo = getattr(selector, "demo_states", None)
    if demo is not None and demo.numel():
        idx = torch.linspace(0, demo.shape[0] - 1, min(CHECK_DEMO_STATES, demo.shape[0])).long()
        obs = torch.cat([obs, demo[idx].to(obs.dtype)])
    return obs.detach().clone(), inputs


@torch.no_grad()
def torch_actions(policy: nn.Module, obs: torch.Tensor, per_state: bool) -> torch.Tensor:
    """The torch policy's deterministic actions on ``obs`` (the env's float32 observations).

    ``per_state``: one call per state (the selector's batch-of-one rule, as a controller runs it).
    """
    x = obs.to(torch.float32)
    rows = [x[i : i + 1] for i in range(x.shape[0])] if per_state else [x]
    out = []
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        for row in rows:
            out.append(policy(TensorDict({"observation": row}, row.shape[:1])).get("action"))
    return torch.cat(out)


# --------------------------------------------------------------------- writing and checking


def _write_checked(
    net: nn.Module,
    fmt: str,
    out: Path,
    inputs: list[Input],
    outputs: list[str],
    arrays: list[np.ndarray],
    expected: torch.Tensor,
) -> tuple[Path, Runner, dict[str, Any]]:
    """Export to a temporary file next to ``out``, check it, then move it into place (with the
    umask's mode, :mod:`drlr.files.output_files`)."""
    examples = tuple(torch.from_numpy(a[:2]) for a in arrays)
    with atomic_output(out) as tmp:
        try:
            if fmt == "onnx":
                write_onnx(net, examples, [i.name for i in inputs], outputs, tmp)
            else:
                write_torchscript(net, examples, tmp)
        except Exception as exc:
            first = next(iter(str(exc).strip().splitlines()), "")[:200]
            raise DrlrError(
                f"torch could not export this policy to {fmt} ({type(exc).__name__}: {first}); "
                "nothing was written: try the other format"
            ) from exc
        run = onnx_runner(tmp, inputs) if fmt == "onnx" else torchscript_runner(tmp)
        got = torch.as_tensor(run(arrays))
        diff = float((got - expected).abs().max()) if got.shape == expected.shape else float("inf")
        if not diff <= TOLERANCE:
            raise DrlrError(
                f"the exported {fmt} file's actions differ from the torch policy's by {diff:.3g} "
                f"(> {TOLERANCE:g}) on {expected.shape[0]} real observations; nothing was "
                "written: please report this with the run's config"
            )
    runner = onnx_runner(out, inputs) if fmt == "onnx" else torchscript_runner(out)
    return out, runner, {"n_check": expected.shape[0], "max_diff": diff}


def write_onnx(
    net: nn.Module,
    examples: tuple[torch.Tensor, ...],
    input_names: list[str],
    output_names: list[str],
    path: str | os.PathLike,
) -> None:
    """ONNX through torch's ``torch.export``-based exporter (needs onnxscript), batch dynamic."""
    batch = torch.export.Dim("batch", min=1)
    dims = tuple({0: batch} for _ in examples)
    onnx_log = logging.getLogger("torch.onnx")
    level = onnx_log.level
    onnx_log.setLevel(logging.ERROR)  # "torchvision is not installed", progress lines
    try:
        with contextlib.redirect_stdout(io.StringIO()), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            torch.onnx.export(
                net,
                examples,
                str(path),
                input_names=input_names,
                output_names=output_names,
                dynamic_shapes=(dims,) if isinstance(net, FlattenInputs) else dims,
                dynamo=True,
                external_data=False,
            )
    finally:
        onnx_log.setLevel(level)


def write_torchscript(
    net: nn.Module, examples: tuple[torch.Tensor, ...], path: str | os.PathLike
) -> None:
    """TorchScript by tracing (the modules have no data-dependent control flow), then frozen
    (weights folded into the graph as constants: about 10% faster at batch one)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        traced = torch.jit.trace(net.eval(), examples, check_trace=False)
        torch.jit.save(torch.jit.freeze(traced), str(path))


def onnx_runner(path: str | os.PathLike, inputs: list[Input]) -> Runner:
    """``inputs -> action`` through onnxruntime on one CPU thread."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads, opts.inter_op_num_threads = 1, 1
    session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    return lambda arrays: session.run(["action"], feed(inputs, arrays))[0]


def torchscript_runner(path: str | os.PathLike) -> Runner:
    """``inputs -> action`` through ``torch.jit.load``."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # torch 2.14: "torch.jit.load is deprecated"
        module = torch.jit.load(str(path))

    def run(arrays: list[np.ndarray]) -> np.ndarray:
        with torch.no_grad():
            out = module(*[torch.from_numpy(a) for a in arrays])
        return (out[0] if isinstance(out, tuple) else out).numpy()

    return run


def latency(run: Runner, obs: list[np.ndarray], calls: int = LATENCY_CALLS) -> tuple[float, float]:
    """(p50, p99) in microseconds of ``calls`` calls at batch one, on one thread."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        for _ in range(50):  # warm-up
            run(obs)
        times = np.empty(calls)
        for i in range(calls):
            start = time.perf_counter()
            run(obs)
            times[i] = time.perf_counter() - start
    finally:
        torch.set_num_threads(threads)
    p50, p99 = np.percentile(times * 1e6, [50, 99])
    return float(p50), float(p99)

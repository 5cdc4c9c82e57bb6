"""``drlr export``: a trained policy as one standalone ONNX or TorchScript file (docs/deploy.md).

The file maps the raw observation ``[batch, obs_dim]`` (the env's own dtype) to the action: the
RL policy's deterministic action (``policy=rl``) or the action selector's (``policy=hybrid``), with
the observation preprocessing inside (:mod:`drlr.export_nets`). Loading it needs onnxruntime (or
torch for TorchScript) and nothing of drlr, TorchRL or the training code.

The run is opened as ``drlr eval`` opens it (:func:`drlr.inference.load_agent`: nothing is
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
import tempfile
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
from drlr.envs.factory import make_base_env
from drlr.export_nets import RLPolicyNet, deterministic_net, hybrid_net
from drlr.inference import load_agent
from drlr.trainer import plain

FORMATS = ("onnx", "torchscript")
TOLERANCE = 1e-5
LATENCY_CALLS = 1000
CHECK_ROLLOUT_STEPS = 64  # random-action env steps whose observations the check runs on
CHECK_DEMO_STATES = 64  # demo states added to them (hybrid: where the reference matters)
INSTALL_HINT = "install the export extra: pip install 'drlr[export]'"

Runner = Callable[[np.ndarray], np.ndarray]


def export_policy(
    checkpoint: str,
    fmt: str,
    out: str,
    policy: str = "rl",
    allow_code: bool = False,
) -> dict[str, Any]:
    """Write the exported file to ``out`` and return what was checked and measured.

    Returns ``{"path", "format", "policy", "frames", "obs_dim", "act_dim", "dtype", "n_check",
    "max_diff", "ref_chosen" (hybrid), "demo_value" (DRLR rules), "p50_us", "p99_us", "bytes"}``.
    """
    if fmt not in FORMATS:
        raise DrlrError(f"unknown format={fmt!r}: choose one of {', '.join(FORMATS)}")
    if policy not in ("rl", "hybrid"):
        raise DrlrError(f"unknown policy={policy!r}: choose rl or hybrid")
    if not out:
        raise DrlrError("out=<file> is required (e.g. out=policy.onnx)")
    if fmt == "onnx":
        _require_onnx()
    algorithm, cfg, _, state = load_agent(checkpoint, allow_code)
    policies = algorithm.extras.get("eval_policies", {"rl": algorithm.eval_policy})
    if policy not in policies:
        raise DrlrError(
            f"policy={policy} is not available for algo={cfg.algo.name} (no reference policy): "
            f"choose {', '.join(policies)}"
        )
    obs = check_observations(cfg, policies.get("hybrid"))
    if policy == "hybrid":
        net: nn.Module = hybrid_net(policies["hybrid"], algorithm.eval_policy)
    else:
        net = RLPolicyNet(deterministic_net(algorithm.eval_policy))
    expected = torch_actions(policies[policy], obs, per_state=policy == "hybrid")
    path, run, info = _write_checked(net, fmt, Path(out), obs, expected)
    p50, p99 = latency(run, obs[:1].numpy())
    info.update(
        path=path,
        format=fmt,
        policy=policy,
        frames=int(state["frames"]),
        obs_dim=obs.shape[-1],
        act_dim=expected.shape[-1],
        dtype=str(obs.dtype).removeprefix("torch."),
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


def check_observations(cfg: Any, selector: nn.Module | None) -> torch.Tensor:
    """Real observations in the env's raw dtype: a random-action rollout and demo states."""
    env = make_base_env(plain(cfg.env), seed=int(cfg.seed) + 30_000)
    try:
        torch.manual_seed(int(cfg.seed) + 30_000)
        rollout = env.rollout(CHECK_ROLLOUT_STEPS, break_when_any_done=False)
    finally:
        env.close()
    obs = rollout["observation"].reshape(-1, rollout["observation"].shape[-1])
    demo = getattr(selector, "demo_states", None)
    if demo is not None and demo.numel():
        idx = torch.linspace(0, demo.shape[0] - 1, min(CHECK_DEMO_STATES, demo.shape[0])).long()
        obs = torch.cat([obs, demo[idx].to(obs.dtype)])
    return obs.detach().clone()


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
    net: nn.Module, fmt: str, out: Path, obs: torch.Tensor, expected: torch.Tensor
) -> tuple[Path, Runner, dict[str, Any]]:
    """Export to a temporary file next to ``out``, check it, then move it into place."""
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=f".{out.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write = write_onnx if fmt == "onnx" else write_torchscript
        try:
            write(net, obs[:2], tmp)
        except Exception as exc:
            first = next(iter(str(exc).strip().splitlines()), "")[:200]
            raise DrlrError(
                f"torch could not export this policy to {fmt} ({type(exc).__name__}: {first}); "
                "nothing was written: try the other format"
            ) from exc
        run = onnx_runner(tmp) if fmt == "onnx" else torchscript_runner(tmp)
        got = torch.as_tensor(run(obs.numpy()))
        diff = float((got - expected).abs().max()) if got.shape == expected.shape else float("inf")
        if not diff <= TOLERANCE:
            raise DrlrError(
                f"the exported {fmt} file's actions differ from the torch policy's by {diff:.3g} "
                f"(> {TOLERANCE:g}) on {obs.shape[0]} real observations; nothing was written: "
                "please report this with the run's config"
            )
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    runner = onnx_runner(out) if fmt == "onnx" else torchscript_runner(out)
    return out, runner, {"n_check": obs.shape[0], "max_diff": diff}


def _output_names(net: nn.Module) -> list[str]:
    return ["action", "ref_selected"] if not isinstance(net, RLPolicyNet) else ["action"]


def write_onnx(net: nn.Module, example: torch.Tensor, path: str | os.PathLike) -> None:
    """ONNX through torch's ``torch.export``-based exporter (needs onnxscript), batch dynamic."""
    onnx_log = logging.getLogger("torch.onnx")
    level = onnx_log.level
    onnx_log.setLevel(logging.ERROR)  # "torchvision is not installed", progress lines
    try:
        with contextlib.redirect_stdout(io.StringIO()), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            torch.onnx.export(
                net,
                (example,),
                str(path),
                input_names=["observation"],
                output_names=_output_names(net),
                dynamic_shapes=({0: torch.export.Dim("batch", min=1)},),
                dynamo=True,
                external_data=False,
            )
    finally:
        onnx_log.setLevel(level)


def write_torchscript(net: nn.Module, example: torch.Tensor, path: str | os.PathLike) -> None:
    """TorchScript by tracing (the modules have no data-dependent control flow)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        traced = torch.jit.trace(net, (example,), check_trace=False)
        torch.jit.save(traced, str(path))


def onnx_runner(path: str | os.PathLike) -> Runner:
    """``obs -> action`` through onnxruntime on one CPU thread."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads, opts.inter_op_num_threads = 1, 1
    session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    return lambda obs: session.run(["action"], {"observation": obs})[0]


def torchscript_runner(path: str | os.PathLike) -> Runner:
    """``obs -> action`` through ``torch.jit.load``."""
    module = torch.jit.load(str(path))

    def run(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            out = module(torch.from_numpy(obs))
        return (out[0] if isinstance(out, tuple) else out).numpy()

    return run


def latency(run: Runner, obs: np.ndarray, calls: int = LATENCY_CALLS) -> tuple[float, float]:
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

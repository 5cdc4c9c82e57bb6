"""``drlr export checkpoint=<run dir> format=onnx|torchscript [policy=rl|hybrid] out=<file>``."""

from __future__ import annotations

from collections.abc import Sequence

from drlr import DrlrError
from drlr.cli.args import parse_pairs

DEFAULTS = {
    "checkpoint": None,
    "format": None,
    "policy": "rl",
    "out": None,
    "allow_code": False,
    "reference.checkpoint": None,  # a reference policy for a run without its own
}


def export_command(args: Sequence[str]) -> int:
    from drlr.export.writer import FORMATS, LATENCY_CALLS, TOLERANCE, export_policy

    opts, _ = parse_pairs(args, DEFAULTS, "export", passthrough=())
    if not opts["checkpoint"]:
        raise DrlrError("checkpoint=<run dir or checkpoint dir> is required")
    if not opts["format"]:
        raise DrlrError(f"format=<{'|'.join(FORMATS)}> is required")
    info = export_policy(
        str(opts["checkpoint"]),
        str(opts["format"]),
        "" if opts["out"] is None else str(opts["out"]),
        str(opts["policy"]),
        allow_code=bool(opts["allow_code"]),
        reference=opts["reference.checkpoint"],
    )
    loader = "onnxruntime" if info["format"] == "onnx" else "torch.jit.load"
    outputs = f"action [batch, {info['act_dim']}]"
    if info["policy"] == "hybrid":
        outputs += ", ref_selected [batch] (bool)"
    print(
        f"drlr: wrote the {info['policy']} policy (checkpoint at {info['frames']} frames) to "
        f"{info['path']} ({info['format']}, {info['bytes'] / 1024:.1f} KiB): "
        f"{', '.join(info['inputs'])} -> {outputs}"
    )
    print(
        f"drlr: checked: {loader} gives the torch policy's actions on {info['n_check']} real "
        f"observations (max |difference| {info['max_diff']:.2g} <= {TOLERANCE:g})"
    )
    if info["policy"] == "hybrid":
        value = info["demo_value"]
        side = f"the stored demo-side value {value:.6g}" if value is not None else "Q'(s, mu(s))"
        print(
            f"drlr: hybrid: the reference acts where {side} > Q'(s, pi(s)); it did on "
            f"{info['ref_chosen']} of the {info['n_check']} observations"
        )
    print(
        f"drlr: latency at batch 1 over {LATENCY_CALLS} calls ({loader}, one thread): "
        f"p50 {info['p50_us']:.1f} us, p99 {info['p99_us']:.1f} us"
    )
    return 0

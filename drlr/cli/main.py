"""The ``drlr`` command.

::

    drlr train [hydra overrides]                 train (default: SAC on Pendulum-v1, a few minutes)
    drlr train -m env=a,b algo=x,y seed=10,11    a sweep: every cell of the grid, one process per core
    drlr eval checkpoint=<run dir> [episodes=N video=true policy=rl|hybrid|reference seed=N allow_code=false
                                    reference.checkpoint=<file>]
    drlr convert checkpoint=<run dir you trust>  rewrite an older run's checkpoints in the safe form
    drlr demos record env=<task> n=10 [out=<dir> noise=0.1 quality=expert seed=0 format=minari|lerobot
                      env.<key>=...]
    drlr expert env=<task> [episodes=50 noise=0 seed=0 video=<file.mp4> env.<key>=...]
    drlr ref train env=<task> demos=<dataset> [ref=bc|td3bc out=<file> seed=0]
    drlr report <sweep or run dirs>... [out=<dir> threshold=0.8 export=false]
    drlr bench [env=HalfCheetah-v5,open_drawer algos=sac,drlr frames=600 rounds=3 cores=0,1]
    drlr export checkpoint=<run dir> format=onnx|torchscript out=<file> [policy=rl|hybrid]

Errors in the input (unknown keys, bad files, bad values) end with one line on stderr and exit
status 2; nothing already on disk is modified. Opening a run (``eval``, ``train resume=``) never
executes code from it (docs/security.md).
"""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Callable, Sequence
from typing import Any

import yaml

from drlr import DrlrError, __version__
from drlr.cli.args import EXIT_BAD_INPUT, parse_pairs
from drlr.files.write_errors import SPACE_HINT, is_disk_full, write_failure_reason
from drlr.run.quiet import quiet_libraries


def _option_types() -> dict[str, dict[str, Any]]:
    """The types of each command's ``key=value`` options (:mod:`drlr.config.schema`)."""
    from drlr.config import schema as s

    seed = s.Int(0, 2**31 - 1)
    return {
        "eval": {
            "episodes": s.Int(1),
            "video": s.checked(lambda v: isinstance(v, bool | str), "true, false or a file", False),
            "seed": s.Int(0, 2**31 - 1, nullable=True),
            "allow_code": s.Bool(),
        },
        "demos record": {
            "n": s.Int(1),
            "noise": s.Float(0),
            "seed": seed,
            "max_frames": s.Int(1),
            "format": s.Choice("minari", "lerobot"),
        },
        "expert": {"episodes": s.Int(1), "noise": s.Float(0), "seed": seed},
        "ref train": {"seed": seed, "clip_actions": s.Bool()},
    }


def _check_options(command: str, opts: dict[str, Any]) -> None:
    from drlr.config.schema import validate_options

    validate_options(command, opts, _option_types()[command])


def _env_config(env: str | None, env_overrides: list[str], command: str) -> dict[str, Any]:
    from drlr.config import compose
    from drlr.config.compose import plain

    if not env:
        raise DrlrError("env=<task> is required (e.g. env=bucket_loading)")
    return plain(compose([f"env={env}", *env_overrides]).env)


def _allow_code(args: Sequence[str]) -> tuple[bool, list[str]]:
    """(``allow_code=`` given and true, the other arguments)."""
    flags = [a.partition("=")[2] for a in args if a.startswith("allow_code=")]
    return bool(flags and yaml.safe_load(flags[-1])), [
        a for a in args if not a.startswith("allow_code=")
    ]


def _check_resumed_config(args: Sequence[str], allow_code: bool) -> None:
    """``resume=<run>``: the run's saved config may import code only with allow_code=true
    (checked before composing, so nothing of it is resolved first)."""
    from drlr.config.run_config import require_resume_code_allowed

    resume = next((a.split("=", 1)[1] for a in args if a.startswith("resume=")), None)
    if resume:
        require_resume_code_allowed(resume, allow_code)


def cmd_train(args: Sequence[str]) -> int:
    from drlr.config import compose
    from drlr.run.training import TrainingRun

    if args and args[0] in ("-m", "--multirun"):
        from drlr.sweep.command import run_sweep

        return run_sweep(args[1:], ["drlr", "train", *args])
    allow_code, args = _allow_code(args)
    _check_resumed_config(args, allow_code)
    cfg = compose(args)
    run = TrainingRun(cfg, resume=cfg.get("resume"), allow_code=allow_code)
    print(f"drlr: run directory {run.run_dir}", flush=True)
    result = run.train()
    if result["stopped_by"]:
        print(
            f"drlr train: stopped by {result['stopped_by']} at {result['frames']} frames, checkpoint "
            f"{result['checkpoint']}; continue with: drlr train resume={run.run_dir}",
            file=sys.stderr,
        )
        return 128 + int(getattr(signal.Signals, result["stopped_by"]))
    from drlr.run.evaluation import format_evaluations

    print(f"drlr: finished at {result['frames']} frames; last evaluation:")
    if not result["eval"]:
        print("  none (eval.interval=0)")
    for line in format_evaluations(result["eval"]):
        name = line.split(":", 1)[0]
        what = {"rl": "the RL policy alone", "gap": "hybrid minus rl"}.get(
            name, "the action selector (pi or mu)"
        )
        print(f"  {line}   <- {what}")
    if result["train_episodes"] and result["train_successes"] is not None:
        print(
            f"drlr: {result['train_successes']} of {result['train_episodes']} training episodes "
            "succeeded (with the behaviour policy: for DRLR, the action selector)"
        )
    print(f"drlr: logs in {run.run_dir} (metrics/, wandb/), checkpoint {result['checkpoint']}")
    return 0


def cmd_eval(args: Sequence[str]) -> int:
    from drlr.run.evaluation import format_evaluations
    from drlr.run.inference import evaluate_checkpoint

    opts, env_overrides = parse_pairs(
        args,
        {
            "checkpoint": None,
            "episodes": 5,
            "video": False,
            "policy": None,
            "seed": None,
            "allow_code": False,
            "reference.checkpoint": None,  # a reference policy for a run without its own
        },
        "eval",
    )
    _check_options("eval", opts)
    if env_overrides:
        raise DrlrError("env.* overrides are not accepted; the checkpoint's env config is used")
    if not opts["checkpoint"]:
        raise DrlrError("checkpoint=<run dir or checkpoint dir> is required")
    metrics, video = evaluate_checkpoint(
        str(opts["checkpoint"]),
        int(opts["episodes"]),
        opts["video"],
        opts["policy"],
        opts["seed"],
        allow_code=bool(opts["allow_code"]),
        reference=opts["reference.checkpoint"],
    )
    print(f"drlr: checkpoint at {metrics.pop('frames')} frames, {opts['episodes']} episodes")
    for line in format_evaluations(metrics, prefix=""):
        print(line)
    for path in video or ():
        print(f"drlr: video written to {path}")
    return 0


def cmd_convert(args: Sequence[str]) -> int:
    from drlr.run.checkpoint import convert_run

    opts, _ = parse_pairs(args, {"checkpoint": None}, "convert", passthrough=())
    if not opts["checkpoint"]:
        raise DrlrError("checkpoint=<run dir you trust> is required")
    changed = convert_run(str(opts["checkpoint"]))
    for path in changed:
        print(f"drlr: converted {path}")
    print(
        f"drlr: {len(changed)} file(s) rewritten; every checkpoint of {opts['checkpoint']} "
        "now opens without unpickling code"
    )
    return 0


def cmd_demos(args: Sequence[str]) -> int:
    from drlr.demos import record_demos

    if not args or args[0] != "record":
        raise DrlrError("use `drlr demos record env=<task> n=<episodes> [out=<dir>]`")
    allowed = {
        "env": None,
        "n": 10,
        "out": None,
        "noise": 0.0,
        "quality": None,
        "seed": 0,
        "max_frames": 200_000,
        "expert": None,  # module:callable, a policy function (docs/envs/gym.md)
        "format": "minari",  # or lerobot: a LeRobot v3.0 dataset (README, Demonstrations)
    }
    opts, env_overrides = parse_pairs(args[1:], allowed, "demos record")
    _check_options("demos record", opts)
    env_cfg = _env_config(opts["env"], env_overrides, "demos record")
    expert_kwargs = {"noise": float(opts["noise"])}
    if opts["quality"] is not None:
        expert_kwargs["quality"] = opts["quality"]
    out = (
        opts["out"]
        or f"demos/{env_cfg['name']}-{opts['quality'] or 'expert'}-n{opts['n']}-s{opts['seed']}"
    )
    path, episodes = record_demos(
        env_cfg,
        int(opts["n"]),
        out,
        int(opts["seed"]),
        int(opts["max_frames"]),
        expert=opts["expert"],
        fmt=opts["format"],
        **expert_kwargs,
    )
    returns = [float(ep["next", "reward"].sum()) for ep in episodes]
    steps = sum(ep.shape[0] for ep in episodes)
    print(
        f"drlr: wrote {len(episodes)} episodes ({steps} transitions, mean return {sum(returns) / len(returns):.4g}) to {path}"
    )
    return 0


def cmd_expert(args: Sequence[str]) -> int:
    from drlr.demos import make_expert
    from drlr.envs import make_env
    from drlr.run.evaluation import evaluate, format_metrics

    allowed = {"env": None, "episodes": 50, "noise": 0.0, "quality": None, "seed": 0, "video": None}
    allowed["expert"] = None  # module:callable, a policy function (docs/envs/gym.md)
    opts, env_overrides = parse_pairs(args, allowed, "expert")
    _check_options("expert", opts)
    env_cfg = _env_config(opts["env"], env_overrides, "expert")
    kwargs = {"noise": float(opts["noise"]), "seed": int(opts["seed"])}
    if opts["quality"] is not None:
        kwargs["quality"] = opts["quality"]
    expert = make_expert(env_cfg, expert=opts["expert"], **kwargs)
    env = make_env(env_cfg, seed=int(opts["seed"]), render=opts["video"] is not None)
    try:
        metrics, _ = evaluate(
            expert,
            env,
            int(opts["episodes"]),
            success_on_termination=bool(env_cfg.get("success_on_termination")),
            video_path=opts["video"],
        )
    finally:
        env.close()
    print(
        f"expert on {env_cfg['name']} over {opts['episodes']} episodes: {format_metrics(metrics)}"
    )
    if opts["video"]:
        print(f"drlr: video written to {opts['video']}")
    return 0


def cmd_ref(args: Sequence[str]) -> int:
    from drlr.reference.command import train_reference_command

    if not args or args[0] != "train":
        raise DrlrError("use `drlr ref train env=<task> demos=<dataset> [ref=bc|td3bc out=<file>]`")
    allowed = {"env": None, "demos": None, "ref": "bc", "out": None, "seed": 0}
    allowed["clip_actions"] = False  # clip demo actions into the env's action box
    opts, overrides = parse_pairs(args[1:], allowed, "ref train", passthrough=("env.", "ref."))
    _check_options("ref train", opts)
    path, summary = train_reference_command(opts, overrides)
    print(f"drlr: reference policy written to {path} ({summary})")
    return 0


def cmd_report(args: Sequence[str]) -> int:
    from drlr.report.command import report_command

    path = report_command(args)
    print(f"drlr: report written to {path} (figures and summary.csv beside it)")
    return 0


def cmd_bench(args: Sequence[str]) -> int:
    from drlr.bench import DEFAULTS, bench

    opts, _ = parse_pairs(args, DEFAULTS, "bench", passthrough=())
    _, tables = bench(opts)
    print(tables)
    return 0


def cmd_export(args: Sequence[str]) -> int:
    from drlr.cli.export import export_command

    return export_command(args)


COMMANDS: dict[str, tuple[Callable[[Sequence[str]], int], str]] = {
    "train": (
        cmd_train,
        "train an agent: drlr train [hydra overrides, e.g. env=bucket_loading algo=drlr]",
    ),
    "eval": (
        cmd_eval,
        "evaluate a checkpoint: drlr eval checkpoint=<run dir> [episodes=N video=true]",
    ),
    "convert": (
        cmd_convert,
        "rewrite a trusted older run so it opens safely: drlr convert checkpoint=<run dir>",
    ),
    "demos": (
        cmd_demos,
        "record expert demos: drlr demos record env=<task> n=10 [out=<dir> noise=0.1]",
    ),
    "expert": (
        cmd_expert,
        "evaluate a task's scripted expert: drlr expert env=<task> [episodes=50 video=<mp4>]",
    ),
    "ref": (
        cmd_ref,
        "train a reference policy: drlr ref train env=<task> demos=<dataset> [ref=bc|td3bc]",
    ),
    "report": (
        cmd_report,
        "aggregate runs over seeds (IQM, bootstrap CIs, figures): drlr report <sweep or run dirs>... [out=<dir> threshold=0.8 export=true]",
    ),
    "bench": (
        cmd_bench,
        "training-loop speed against a raw-PyTorch floor: drlr bench [env=HalfCheetah-v5 algos=sac,drlr frames=600 rounds=3]",
    ),
    "export": (
        cmd_export,
        "a standalone ONNX / TorchScript policy file: drlr export checkpoint=<run dir> format=onnx out=<file> [policy=rl|hybrid]",
    ),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="drlr",
        description="Reinforcement learning from a few demonstrations (DRLR, IBRL, RLPD) on TorchRL.",
    )
    parser.add_argument("--version", action="version", version=f"drlr {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text, add_help=True)
        p.add_argument(
            "args", nargs=argparse.REMAINDER, help="key=value arguments / Hydra overrides"
        )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    ns, extra = parser.parse_known_args(argv)
    if extra and (ns.command != "train" or any(a not in ("-m", "--multirun") for a in extra)):
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    if extra:  # `drlr train -m ...`: argparse leaves the flag out of the remainder
        ns.args = ["-m", *[a for a in ns.args if a not in ("-m", "--multirun")]]
    if ns.command is None:
        parser.print_help()
        return EXIT_BAD_INPUT
    quiet_libraries()
    handler = COMMANDS[ns.command][0]
    try:
        return handler(ns.args)
    except DrlrError as exc:
        print(f"drlr {ns.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:  # a write that failed for want of space, wherever it happened
        if not is_disk_full(exc):
            raise
        print(
            f"drlr {ns.command}: error: {write_failure_reason(exc)}; {SPACE_HINT} and run the "
            "command again",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"drlr {ns.command}: interrupted; resume with resume=<run dir>", file=sys.stderr)
        return 130

"""The typed schema of a run config, checked right after composition (before anything touches disk).

:func:`validate_config` checks every key of ``train.yaml`` and its groups against the types,
ranges and choices declared here (pydantic models, one per group), then the rules that tie keys
together (:data:`CROSS_KEY_RULES`). Each problem is one line naming the key, the value and what
is allowed, e.g. ``algo.batch_size=-1: expected an integer >= 1``; the raised
:class:`~drlr.DrlrError` holds the first one and says how many more there are, so the command
still ends with a single line on stderr.

Keys absent from a config (a run saved by an older drlr) are not required: their defaults apply
where they are read. Keys the schema does not declare (a project task's own env keys) are checked
by the code that reads them; unknown keys are already refused by Hydra's struct mode.

:func:`validate_options` does the same for the ``key=value`` options of the commands that take no
Hydra config (``drlr eval episodes=...``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Annotated, Any

from pydantic import BaseModel, BeforeValidator, ConfigDict, ValidationError
from pydantic_core import PydanticCustomError

from drlr import DrlrError
from drlr.config.loss_options import ACTOR_Q_REDUCTIONS, BC_ANNEALS, BC_FILTERS, BC_TARGETS
from drlr.modules.standardize import OBS_NORMS
from drlr.selection.registry import NONE, get_rule, rule_names
from drlr.selection.rules import METRICS

LOGGER_BACKENDS = ("csv", "tensorboard", "wandb")  # logger.backends (drlr.run.loggers)

# ------------------------------------------------------------------------------ value checks


def _fail(expected: str) -> PydanticCustomError:
    return PydanticCustomError("drlr", "expected {expected}", {"expected": expected})


def _num(x: float) -> str:
    return str(x) if isinstance(x, int) else f"{x:g}"


def _bound_text(lo: float | None, hi: float | None, lo_open: bool, hi_open: bool) -> str:
    if lo is not None and hi is not None:
        return f" in {'(' if lo_open else '['}{_num(lo)}, {_num(hi)}{')' if hi_open else ']'}"
    if lo is not None:
        return f" {'>' if lo_open else '>='} {_num(lo)}"
    if hi is not None:
        return f" {'<' if hi_open else '<='} {_num(hi)}"
    return ""


def _in_range(x: float, lo, hi, lo_open: bool, hi_open: bool) -> bool:
    if lo is not None and (x <= lo if lo_open else x < lo):
        return False
    return not (hi is not None and (x >= hi if hi_open else x > hi))


def checked(check: Callable[[Any], bool], expected: str, nullable: bool) -> Any:
    """A field type: the value unchanged when ``check`` accepts it, else a one-line error."""
    text = expected + (" or null" if nullable else "")

    def validate(value: Any) -> Any:
        if value is None and nullable:
            return None
        if not check(value):
            raise _fail(text)
        return value

    return Annotated[Any, BeforeValidator(validate)]


def _is_int(value: Any) -> bool:
    """An integer, or a float with an integral value (``total_frames=1e6``); never a bool."""
    if isinstance(value, bool):
        return False
    if isinstance(value, float):
        return math.isfinite(value) and value.is_integer()
    return isinstance(value, int)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def Int(lo=None, hi=None, nullable: bool = False, what: str = "") -> Any:  # noqa: N802
    """An integer in ``[lo, hi]``."""
    expected = f"an integer{_bound_text(lo, hi, False, False)}{what}"
    return checked(lambda v: _is_int(v) and _in_range(v, lo, hi, False, False), expected, nullable)


def Float(  # noqa: N802
    lo=None, hi=None, lo_open=False, hi_open=False, nullable: bool = False, what: str = ""
) -> Any:
    """A finite number in the given interval."""
    expected = f"a number{_bound_text(lo, hi, lo_open, hi_open)}{what}"
    return checked(
        lambda v: _is_number(v) and _in_range(v, lo, hi, lo_open, hi_open), expected, nullable
    )


def Bool(nullable: bool = False) -> Any:  # noqa: N802
    return checked(lambda v: isinstance(v, bool), "true or false", nullable)


def Str(nullable: bool = False) -> Any:  # noqa: N802
    return checked(lambda v: isinstance(v, str) and v != "", "a non-empty string", nullable)


def Choice(*options: Any, nullable: bool = False) -> Any:  # noqa: N802
    return checked(
        lambda v: isinstance(v, str | bool | int) and v in options,
        f"one of {', '.join(map(str, options))}",
        nullable,
    )


def _validate_rule(value: Any) -> Any:
    """A registered selection rule (:mod:`drlr.selection.registry`: read when the config is
    checked, so rules registered by the caller count)."""
    if value is None or (isinstance(value, str) and value in rule_names()):
        return value
    raise _fail(f"one of {', '.join(rule_names())} (the registered selection rules)")


RegisteredRule = Annotated[Any, BeforeValidator(_validate_rule)]


def IntList(lo: int = 1, allow_empty: bool = True) -> Any:  # noqa: N802
    def check(v: Any) -> bool:
        seq = isinstance(v, list | tuple) and (allow_empty or len(v) > 0)
        return seq and all(_is_int(x) and x >= lo for x in v)

    return checked(check, f"a list of integers >= {lo}", False)


def StrList(options: Sequence[str] | None = None, nullable: bool = False) -> Any:  # noqa: N802
    def check(v: Any) -> bool:
        if not isinstance(v, list | tuple) or not all(isinstance(x, str) for x in v):
            return False
        return options is None or all(x in options for x in v)

    text = "a list of strings" + (f" among {', '.join(options)}" if options else "")
    return checked(check, text, nullable)


def _is_device_name(name: Any) -> bool:
    """``auto``, ``cpu``, ``cuda`` or ``cuda:N`` (whether the device exists is checked when the
    run is built, :func:`drlr.run.placement.resolve_device`)."""
    if not isinstance(name, str):
        return False
    kind, sep, index = name.partition(":")
    return name in ("auto", "cpu", "cuda") or (kind == "cuda" and sep == ":" and index.isdigit())


def _is_activation(name: Any) -> bool:
    from torch import nn

    cls = getattr(nn, name, None) if isinstance(name, str) else None
    return isinstance(cls, type) and issubclass(cls, nn.Module)


def _target_entropy(v: Any) -> bool:
    return v in ("auto", "half") or _is_number(v)


def _prefill(v: Any) -> bool:
    return v == "all" or (_is_int(v) and v >= 0)


Prefill = checked(_prefill, "all (every demo transition) or an integer >= 0", False)
PrefillOrAlgo = checked(_prefill, "all (every demo transition) or an integer >= 0", True)


# ------------------------------------------------------------------------------------ groups


class _Group(BaseModel):
    """A config group: declared keys are checked, others pass (refused earlier by Hydra)."""

    model_config = ConfigDict(extra="allow")


PositiveRate = Float(0, lo_open=True)
Probability = Float(0, 1)
Discount = Float(0, 1, lo_open=True, what=" (a discount factor)")
Count = Int(0)
Size = Int(1)


class NetConfig(_Group):
    hidden: IntList(1) = None
    activation: checked(_is_activation, "a torch.nn class name such as ReLU or Tanh", False) = None
    layer_norm: Bool() = None
    dropout: Float(0, 1, hi_open=True) = None


class EnvConfig(_Group):
    name: Str() = None
    num_envs: Size = None
    device: Choice("cpu", "auto", nullable=True) = None
    max_episode_steps: Int(1, nullable=True) = None
    success_on_termination: Bool() = None


class DemosConfig(_Group):
    path: Str(nullable=True) = None
    prefill_replay: PrefillOrAlgo = None
    clip_actions: Bool() = None
    lerobot_state_keys: StrList(nullable=True) = None


class ReferenceConfig(_Group):
    checkpoint: Str(nullable=True) = None
    cache_dir: Str(nullable=True) = None
    eval_episodes: Int(0, nullable=True, what=" (0 = off; null = eval.episodes)") = None


class ReplayConfig(_Group):
    capacity: Int(1, nullable=True) = None
    alpha: Float(0, what=" (0 = uniform sampling)") = None
    beta: Probability = None
    storage: Choice("memory", "memmap") = None


class EvalConfig(_Group):
    interval: Int(0, what=" (frames; 0 = off)") = None
    episodes: Size = None
    video: Bool() = None


class CheckpointConfig(_Group):
    interval: Int(0, what=" (frames; 0 = no checkpoints)") = None
    keep: Int(1, what=" (checkpoints kept on disk)") = None


class AlgoConfig(_Group):
    name: Str() = None
    imports: StrList() = None
    gamma: Discount = None
    tau: Float(0, 1, lo_open=True) = None
    actor_lr: PositiveRate = None
    critic_lr: PositiveRate = None
    alpha_lr: PositiveRate = None
    alpha_init: Float(0, lo_open=True, nullable=True) = None
    fixed_alpha: Bool(nullable=True) = None
    target_entropy: checked(_target_entropy, "auto, half or a number", False) = None
    num_qvalue_nets: Size = None
    num_min: Size = None
    loss_function: Choice("l2", "smooth_l1", "l1") = None
    actor_q_reduction: Choice(*ACTOR_Q_REDUCTIONS) = None
    init_random_frames: Count = None
    utd: Float(0, lo_open=True, what=" (gradient steps per env frame)") = None
    actor_update_interval: Size = None
    batch_size: Size = None
    demo_batch_size: Count = None
    prefill_replay: Prefill = None
    demos_in_loss: Bool() = None
    grad_clip: Float(0, lo_open=True, nullable=True) = None
    exploration_std: Float(0) = None
    policy_noise: Float(0) = None
    noise_clip: Float(0) = None
    uses_reference: Bool() = None
    rule: RegisteredRule = None
    bootstrap_rule: RegisteredRule = None
    pi_episodes: Float(
        0, 1, nullable=True, what=" (fraction of training episodes pi acts alone)"
    ) = None
    beta: Float(0) = None
    k: Size = None
    metric: Choice(*METRICS) = None
    ridge: Float(0) = None
    compare_batch_size: Size = None
    bc_weight: Float(0, what=" (0 = off)") = None
    bc_anneal: Choice(*BC_ANNEALS) = None
    demos_in_critic: Bool() = None
    obs_norm: Choice(*OBS_NORMS) = None
    pretrain_steps: Count = None
    pretrain_target: Choice("reference", "demos", nullable=True) = None
    pretrain_noise: Float(0, nullable=True) = None
    critic_warmup_steps: Count = None
    bc_filter: Choice(*BC_FILTERS) = None
    q_normalize: Float(0, what=" (0 = off)") = None
    actor_rl_weight: Float(0, what=" (0 = BC only)") = None
    bc_target: Choice(*BC_TARGETS) = None
    actor_net: NetConfig | None = None
    critic_net: NetConfig | None = None


class CollectorConfig(_Group):
    kind: Choice("single", "multisync", "multiasync", "ray") = None
    num_workers: Size = None
    frames_per_batch: Int(2, what=" (TorchRL's collector crashes on one-frame batches)") = None
    connect_timeout: PositiveRate = None


class WandbConfig(_Group):
    mode: Choice("auto", "online", "offline", "disabled") = None
    project: Str() = None
    entity: Str(nullable=True) = None
    group: Str(nullable=True) = None
    tags: StrList() = None


class LoggerConfig(_Group):
    backends: StrList(LOGGER_BACKENDS) = None
    wandb: WandbConfig | None = None


class RefConfig(_Group):
    kind: Choice("bc", "td3bc") = None
    steps: Size = None
    lr: PositiveRate = None
    batch_size: Size = None
    input_noise: Float(0, nullable=True) = None
    weight_decay: Float(0) = None
    normalize_obs: Bool() = None
    normalize_actions: Bool() = None
    val_episodes: Count = None
    val_interval: Size = None
    ensemble: Int(1, nullable=True) = None
    alpha: Float(0) = None
    gamma: Discount = None
    tau: Float(0, 1, lo_open=True) = None
    policy_noise: Float(0) = None
    noise_clip: Float(0) = None
    actor_update_interval: Size = None
    net: NetConfig | None = None
    critic_net: NetConfig | None = None


class RunConfig(_Group):
    """``configs/train.yaml`` with its groups."""

    seed: Int(0, 2**31 - 1) = None
    total_frames: Int(1) = None
    init_random_frames: Int(0, nullable=True) = None
    run_dir: Str(nullable=True) = None
    resume: Str(nullable=True) = None
    log_interval: Int(1, what=" (frames)") = None
    progress: Bool() = None
    threads: Int(1) = None
    device: checked(_is_device_name, "auto, cpu, cuda or cuda:N", False) = None
    env: EnvConfig | None = None
    algo: AlgoConfig | None = None
    collector: CollectorConfig | None = None
    logger: LoggerConfig | None = None
    ref: RefConfig | None = None
    demos: DemosConfig | None = None
    reference: ReferenceConfig | None = None
    replay: ReplayConfig | None = None
    eval: EvalConfig | None = None
    checkpoint: CheckpointConfig | None = None


# ------------------------------------------------------------------------------ cross-key rules


def _get(cfg: Mapping[str, Any], dotted: str, default: Any = None) -> Any:
    node: Any = cfg
    for part in dotted.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return default
        node = node[part]
    return node


def _rule_demos_in_critic(cfg: Mapping[str, Any]) -> str | None:
    if _get(cfg, "algo.demos_in_critic") and not _get(cfg, "algo.demo_batch_size", 0):
        return (
            "algo.demos_in_critic=true needs demo rows in the batch: set algo.demo_batch_size > 0"
        )
    return None


def _selects(cfg: Mapping[str, Any], key: str = "rule") -> bool:
    """Whether ``algo.<key>`` names a rule that chooses between pi and mu (its side is not
    ``none``; a name the registry lacks is left to the field check)."""
    rule = _get(cfg, f"algo.{key}") or NONE
    return rule in rule_names() and get_rule(rule).side != NONE


def _rule_selection_needs_reference(cfg: Mapping[str, Any]) -> str | None:
    for key in ("rule", "bootstrap_rule"):
        rule = _get(cfg, f"algo.{key}")
        if _selects(cfg, key) and _get(cfg, "algo.uses_reference") is False:
            return f"algo.{key}={rule} selects between pi and a reference policy: set algo.uses_reference=true or algo.{key}=none"
    return None


def _rule_pi_episodes(cfg: Mapping[str, Any]) -> str | None:
    fraction = _get(cfg, "algo.pi_episodes") or 0
    if fraction > 0 and not _selects(cfg):
        return f"algo.pi_episodes={fraction} makes pi act alone in some episodes, and with algo.rule=none it acts alone in all: set algo.pi_episodes=0 or a selection rule"
    return None


def _rule_bc_anneal(cfg: Mapping[str, Any]) -> str | None:
    if _get(cfg, "algo.bc_anneal") == "selection" and not _selects(cfg):
        return "algo.bc_anneal=selection scales by the reference-selection fraction: it needs algo.rule other than none"
    return None


def _rule_prefill_fits(cfg: Mapping[str, Any]) -> str | None:
    capacity = _get(cfg, "replay.capacity")
    prefill = _get(cfg, "demos.prefill_replay")
    if prefill is None:
        prefill = _get(cfg, "algo.prefill_replay", 0)
    if capacity is not None and prefill != "all" and prefill and prefill > capacity:
        return f"the replay prefill ({prefill} demo transitions) exceeds replay.capacity={capacity}: raise the capacity or lower demos.prefill_replay"
    return None


def _rule_workers(cfg: Mapping[str, Any]) -> str | None:
    kind, workers = _get(cfg, "collector.kind"), _get(cfg, "collector.num_workers", 1)
    fpb = _get(cfg, "collector.frames_per_batch", 2)
    if kind in ("multisync", "multiasync") and fpb < workers:
        return f"collector.frames_per_batch={fpb} is smaller than collector.num_workers={workers}: each worker needs at least one frame per batch"
    return None


CROSS_KEY_RULES: tuple[Callable[[Mapping[str, Any]], str | None], ...] = (
    _rule_demos_in_critic,
    _rule_selection_needs_reference,
    _rule_bc_anneal,
    _rule_pi_episodes,
    _rule_prefill_fits,
    _rule_workers,
)


# ------------------------------------------------------------------------------------- checking


def _show(value: Any) -> str:
    text = repr(value) if isinstance(value, str) else str(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _line(error: Mapping[str, Any]) -> str:
    key = ".".join(str(p) for p in error["loc"])
    if error["type"] == "drlr":
        return f"{key}={_show(error['input'])}: {error['msg']}"
    if error["type"] in ("model_type", "model_attributes_type", "dict_type"):
        return f"{key}={_show(error['input'])}: expected a group of keys (a mapping)"
    return f"{key}={_show(error['input'])}: {error['msg']}"


def config_errors(cfg: Mapping[str, Any], model: type[BaseModel] = RunConfig) -> list[str]:
    """Every problem of a plain config, one line each (empty when it is valid)."""
    try:
        model.model_validate(cfg)
        lines: list[str] = []
    except ValidationError as exc:
        lines = [_line(e) for e in exc.errors()]
    if not lines and model is RunConfig:
        lines = [msg for rule in CROSS_KEY_RULES if (msg := rule(cfg))]
    return lines


def raise_first(lines: Sequence[str]) -> None:
    """One :class:`~drlr.DrlrError` line: the first problem, and how many more there are."""
    if not lines:
        return
    more = len(lines) - 1
    tail = ""
    if more:
        keys = [ln.split("=", 1)[0] for ln in lines[1:4]]
        tail = f" ({more} more: {', '.join(keys)}{', ...' if more > 3 else ''})"
    raise DrlrError(lines[0] + tail)


def validate_config(cfg: Any) -> None:
    """Check a composed run config (an OmegaConf node or a plain dict); raise one line if bad."""
    from omegaconf import DictConfig, OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    if isinstance(cfg, DictConfig):
        try:
            cfg = OmegaConf.to_container(cfg, resolve=True)
        except OmegaConfBaseException as exc:
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            raise DrlrError(f"the config does not resolve: {first}") from None
    raise_first(config_errors(cfg))


def validate_options(command: str, opts: Mapping[str, Any], spec: Mapping[str, Any]) -> None:
    """Check a command's ``key=value`` options against ``spec`` (key -> field type above)."""
    fields = {k: (t, None) for k, t in spec.items()}
    from pydantic import create_model

    model = create_model(f"{command.title().replace(' ', '')}Options", __base__=_Group, **fields)
    raise_first(config_errors({k: v for k, v in opts.items() if k in spec}, model))

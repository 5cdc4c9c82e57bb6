"""Compose a training run from a resolved config and run it with TorchRL's ``Trainer``.

The data walks: collector batch (actions from the exploration policy) -> online replay -> for each
of ``utd * frames_per_batch`` gradient steps: mixed online + demo batch -> loss -> optimisers ->
priorities -> target soft-update -> weight sync to the workers -> logging -> periodic evaluation ->
periodic checkpoint. :class:`TrainingRun` builds every part; :func:`train` is the one-call API::

    from drlr.config import compose
    from drlr.trainer import train
    result = train(compose(["env=pendulum", "total_frames=2000"]))
    print(result["run_dir"], result["eval"])
"""

from __future__ import annotations

import random
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from drlr import DrlrError
from drlr.checkpoint import latest_checkpoint, load_state, rng_state, save_checkpoint, set_rng_state
from drlr.collectors import make_collector
from drlr.data import (
    DemoStorage,
    MixedSampler,
    fingerprint,
    load_demos,
    load_replay,
    make_online_replay,
    save_replay,
)
from drlr.envs import EnvFactory, make_env, observation_layout
from drlr.evaluation import evaluate_policies, evaluation_gaps
from drlr.exact_resume import align_frames, collector_state, resume_collector
from drlr.hooks import (
    CollectionLogHook,
    EvalCheckpointHook,
    ReplayHook,
    RoundEndHook,
    to_float,
)
from drlr.interval_log import IntervalMeanTrainer
from drlr.loggers import drop_scalars_after, make_logger
from drlr.losses import Algorithm, BuildContext, make_algorithm
from drlr.progress import make_progress
from drlr.reference_actions import StoreReferenceActions, holds_reference_actions
from drlr.reference_eval import log_reference_at_start
from drlr.round_mean import RoundMean, RoundMeanLogHook
from drlr.run_config import require_resume_code_allowed
from drlr.run_dirs import prepare_run_dir, remove_if_created, write_refused
from drlr.selection import load_selector_values, refresh_selector, selector_values
from drlr.stop_signals import StopOnSignal
from drlr.updates import AlgorithmStepper
from drlr.worker_faults import is_worker_failure, watch_workers, worker_failure

DEFAULT_REPLAY_CAPACITY = 1_000_000


def plain(cfg: Any) -> Any:
    """A resolved OmegaConf node as plain Python containers."""
    return OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else cfg


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def shipped_demos(env_name: str) -> Path | None:
    """The demo dataset that ships with drlr for a task, if any."""
    from importlib.resources import files

    path = Path(str(files("drlr.envs"))) / "demos" / env_name
    return path if path.exists() else None


def prefill_setting(cfg: DictConfig) -> int | str:
    """``demos.prefill_replay``, else the algo's: ``"all"`` or a number of demo transitions."""
    n = cfg.demos.prefill_replay
    n = cfg.algo.get("prefill_replay", 0) if n is None else n
    return "all" if n == "all" else int(n)


def prefill_size(cfg: DictConfig, demo_rows: int) -> int:
    """How many of the ``demo_rows`` demo transitions are copied into the online replay before
    training. ``all`` is the authors' code (``algorithms/DRLR.py``, ``init()``): every transition
    of the demo file; a number copies the first N rows (fewer if the demos have fewer)."""
    n = prefill_setting(cfg)
    return demo_rows if n == "all" else min(n, demo_rows)


def prefill_replay(replay, demos, cfg: DictConfig, capacity: int) -> int:
    """Copy :func:`prefill_size` demo transitions (tagged ``is_demo``) into the online replay, where
    the critics and the actor train on them like on online rows; returns how many."""
    n = prefill_size(cfg, demos.shape[0])
    if n > capacity:
        raise DrlrError(
            f"the replay prefill ({n} demo transitions) exceeds the replay capacity {capacity}: "
            f"raise replay.capacity or set demos.prefill_replay to at most {capacity}"
        )
    if n:
        replay.extend(demos[:n].clone())
    return n


def random_frames(cfg: DictConfig) -> int:
    """Uniform-random warm-up frames: ``init_random_frames``, else the algo's (0 with a reference)."""
    n = cfg.init_random_frames
    return int(cfg.algo.get("init_random_frames", 600) if n is None else n)


def needs_demos(cfg: DictConfig) -> bool:
    algo = cfg.algo
    return bool(
        algo.get("uses_reference", False) or algo.get("demo_batch_size", 0) or prefill_setting(cfg)
    )


def resolve_demo_path(cfg: DictConfig) -> Path:
    path = cfg.demos.path or shipped_demos(cfg.env.name)
    if path is None:
        raise DrlrError(
            f"algo={cfg.algo.name} needs demonstrations and none ship for env={cfg.env.name}: "
            "record some with `drlr demos record` and pass demos.path=<dataset>"
        )
    return Path(path)


def load_run_demos(cfg: DictConfig, obs_dim: int, action_shape: Any):
    """The run's demo transitions, or None when the algorithm needs none.

    ``action_shape``: the env's action spec (its box bounds the demo actions; ``demos.clip_actions``
    clips instead of refusing) or a shape."""
    if not needs_demos(cfg):
        return None
    layout = observation_layout(plain(cfg.env))  # how Dict demos are flattened, as the env
    clip = bool(cfg.demos.get("clip_actions", False))
    return load_demos(resolve_demo_path(cfg), (obs_dim,), action_shape, layout, clip)


def run_reference(
    cfg: DictConfig, run_dir: Path, demos, obs_dim: int, action_spec, train_missing: bool = True
):
    """Load the reference policy (config path, else the run's own), or train and save one.

    ``train_missing=False`` (loading a trained agent): a run without its reference is refused
    instead, since a new reference would not be the one the agent was trained with.
    """
    if not cfg.algo.get("uses_reference", False):
        return None
    from drlr import reference as ref

    fp = fingerprint(demos)
    own = run_dir / "reference.pt"
    path = cfg.reference.checkpoint or (own if own.exists() else None)
    if path:
        return ref.load_reference(path, obs_dim, action_spec, fingerprint=fp)
    if not train_missing:
        raise DrlrError(
            f"{own} is missing: algo {cfg.algo.name!r} acts with the reference policy it was "
            "trained with, and opening a run never writes into it: copy the run's reference.pt "
            f"back, or train one with `drlr ref train env={cfg.env.name} demos=<the run's demos> "
            "out=<file>` and pass it with reference.checkpoint=<file>"
        )
    ref_cfg = ref.task_ref_config(plain(cfg.ref), plain(cfg.env))
    module = ref.train_reference(ref_cfg, demos, obs_dim, action_spec, seed=int(cfg.seed))
    ref.save_reference(own, module, ref_cfg, fp, obs_dim, action_spec)
    return module


def build_algorithm(cfg: DictConfig, obs_dim: int, action_spec, demos, reference) -> Algorithm:
    ctx = BuildContext(
        task_defaults=plain(cfg.env.get("task_defaults") or {}),
        demo_states=None if demos is None else demos["observation"],
        reference=reference,
    )
    return make_algorithm(plain(cfg.algo), obs_dim, action_spec, ctx)


class TrainingRun:
    """Every part of one run, built from ``cfg`` (see the module docstring)."""

    def __init__(
        self, cfg: DictConfig, resume: str | Path | None = None, allow_code: bool = False
    ) -> None:
        """Build the run. ``resume``: a run dir to continue; a saved config naming code is refused
        unless ``allow_code`` (docs/security.md). A run that cannot be built raises and leaves no
        new run dir behind."""
        self.cfg = cfg
        if resume:
            require_resume_code_allowed(resume, allow_code)
        self.run_dir = prepare_run_dir(cfg, resume)
        existed = self.run_dir.exists()
        try:
            self._open(resume)
        except BaseException as exc:
            self._close_partial()
            remove_if_created(self.run_dir, existed)
            refused = write_refused(exc, self.run_dir, bool(resume))
            if refused is None:
                raise
            raise refused from None

    def _open(self, resume: str | Path | None) -> None:
        """Read the checkpoint, env specs and demos, write the run dir, then build every part."""
        cfg = self.cfg
        self.resume_ckpt = latest_checkpoint(resume) if resume else None
        self.resume_state = load_state(self.resume_ckpt) if resume else None
        torch.set_num_threads(int(cfg.get("threads", 1)))
        seed_everything(int(cfg.seed))
        self.eval_env = make_env(
            plain(cfg.env), seed=int(cfg.seed) + 10_000, render=bool(cfg.eval.video)
        )
        self.obs_dim = self.eval_env.observation_spec["observation"].shape[-1]
        self.action_spec = self.eval_env.action_spec_unbatched
        self.demos = load_run_demos(cfg, self.obs_dim, self.action_spec)
        if not resume:
            self.run_dir.mkdir(parents=True, exist_ok=True)
            OmegaConf.save(cfg, self.run_dir / "config.yaml")
        self._build(resume)

    def _close_partial(self) -> None:
        """Close what a failed build opened (best effort: the build's error is the one raised)."""
        for close in (
            getattr(getattr(self, "collector", None), "shutdown", None),
            getattr(getattr(self, "eval_env", None), "close", None),
        ):
            if close is not None:
                try:
                    close()
                except Exception:  # noqa: BLE001
                    pass

    def _build(self, resume: str | Path | None) -> None:
        cfg = self.cfg
        self.reference = run_reference(  # a resumed run keeps the reference it started with
            cfg, self.run_dir, self.demos, self.obs_dim, self.action_spec, resume is None
        )
        self.algorithm = build_algorithm(
            cfg, self.obs_dim, self.action_spec, self.demos, self.reference
        )
        self._build_data()
        self._build_trainer()
        self.reference_eval = (
            {}
            if self.resume_state
            else log_reference_at_start(
                self.reference,
                self.eval_env,
                int(cfg.reference.get("eval_episodes", 5)),
                self.logger,
                bool(cfg.env.get("success_on_termination", False)),
            )
        )
        if self.resume_state is not None:
            self._restore(self.resume_state)

    # ------------------------------------------------------------------------------------ parts

    def _replay_capacity(self) -> int:
        cap = self.cfg.replay.capacity or (self.cfg.env.get("task_defaults") or {}).get(
            "replay_capacity"
        )
        return int(cap or DEFAULT_REPLAY_CAPACITY)

    def _build_data(self) -> None:
        cfg = self.cfg
        self.replay = make_online_replay(
            self._replay_capacity(),
            cfg.replay.alpha,
            cfg.replay.beta,
            self.run_dir / "replay_scratch",
            storage=str(cfg.replay.get("storage", "memory")),
        )
        store = self.store_ref_actions = StoreReferenceActions.for_loss(self.algorithm.loss)
        self.demo_storage = None
        if self.demos is not None:
            self.demo_storage = DemoStorage(self.demos, store and store.demo_entries(self.demos))
        if self.demo_storage is not None and self.resume_state is None:
            prefill_replay(self.replay, self.demo_storage.demos, cfg, self._replay_capacity())
        self.sampler = MixedSampler(
            self.replay, self.demo_storage, cfg.algo.batch_size, cfg.algo.get("demo_batch_size", 0)
        )

    def _frames_done(self) -> int:
        return 0 if self.resume_state is None else int(self.resume_state["frames"])

    def _build_trainer(self) -> None:
        cfg, done = self.cfg, self._frames_done()
        if done >= cfg.total_frames:
            raise DrlrError(
                f"the run already has {done} frames >= total_frames={cfg.total_frames}: raise total_frames to continue"
            )
        env_fn = EnvFactory(
            plain(cfg.env), num_envs=int(cfg.env.get("num_envs", 1)), seed=int(cfg.seed)
        )
        self.collector = make_collector(
            plain(cfg.collector),
            env_fn,
            self.algorithm.exploration_policy,
            total_frames=int(cfg.total_frames) - done,
            init_random_frames=max(0, random_frames(cfg) - done),
        )
        self.collector.set_seed(int(cfg.seed) + done)
        if done:
            align_frames(self.collector, done, int(cfg.total_frames), random_frames(cfg))
        run_id = None if self.resume_state is None else self.resume_state.get("wandb_id")
        exp_name = self.run_dir.name
        if self.resume_state is not None:
            drop_scalars_after(self.run_dir, done)
        self.logger = make_logger(
            plain(cfg.logger), self.run_dir, exp_name, run_id=run_id, config=plain(cfg)
        )
        if self.resume_state is None:
            self.logger.log_hparams(plain(cfg))
        round_mean = RoundMean()
        self.stepper = AlgorithmStepper(
            self.algorithm,
            self.sampler,
            cfg.algo.get("grad_clip"),
            bool(cfg.algo.get("demos_in_loss", False)),
            round_mean=round_mean,
        )
        fpb = int(cfg.collector.frames_per_batch)
        self.trainer = IntervalMeanTrainer(
            collector=self.collector,
            total_frames=int(cfg.total_frames),
            frame_skip=1,
            optim_steps_per_batch=max(1, round(float(cfg.algo.utd) * fpb)),
            loss_module=self.algorithm.loss,
            optimization_stepper=self.stepper,
            logger=self.logger,
            log_interval=int(cfg.log_interval),
            progress_bar=False,
            save_trainer_file=None,
        )
        self.trainer.collected_frames = done
        ReplayHook(self.replay, self.sampler, self.store_ref_actions).register(self.trainer)
        RoundMeanLogHook(round_mean).register(self.trainer)
        self.collection_log = CollectionLogHook(
            self.replay, bool(cfg.env.get("success_on_termination", False))
        )
        self.collection_log.register(self.trainer)
        RoundEndHook(self.stepper, self.collector, self.algorithm.exploration_policy).register(
            self.trainer
        )
        self.eval_hook = EvalCheckpointHook(
            self.run_evaluation,
            self.save,
            self._log_diagnostics,
            int(cfg.eval.interval),
            int(cfg.checkpoint.interval),
            int(cfg.log_interval),
            start_frames=done,
        )
        self.eval_hook.register(self.trainer)
        self.stop_hook = StopOnSignal(self.save, lambda: getattr(self, "last_checkpoint", None))
        self.stop_hook.register(self.trainer)
        if cfg.progress:
            make_progress(int(cfg.total_frames), done, self.eval_hook).register(self.trainer)

    # ------------------------------------------------------------------------- evaluation, diag

    def run_evaluation(self, frames: int) -> dict[str, float]:
        """Evaluate every policy of the method (``rl``, and ``hybrid`` with a reference) from the
        same initial states; logs ``eval/<policy>/<metric>`` and ``eval/gap/<metric>``."""
        cfg = self.cfg
        video = self.run_dir / "videos" / f"eval-{frames:010d}.mp4" if cfg.eval.video else None
        results = evaluate_policies(
            self.algorithm.extras["eval_policies"],
            self.eval_env,
            int(cfg.eval.episodes),
            seed=int(cfg.seed) + 10_000,
            success_on_termination=bool(cfg.env.get("success_on_termination", False)),
            video_path=video,
        )
        out: dict[str, float] = {}
        for name, (metrics, rollouts) in results.items():
            out.update({f"eval/{name}/{k}": v for k, v in metrics.items()})
            out[f"eval/{name}/q_return_bias"] = self._q_return_bias(rollouts)
        out.update(evaluation_gaps({name: m for name, (m, _) in results.items()}))
        for k, v in out.items():
            self.logger.log_scalar(k, v, step=frames)
        for name in results if video is not None else ():
            self.logger.log_video_file(
                f"eval/{name}/video", video.with_name(f"{video.stem}-{name}.mp4"), step=frames
            )
        self.last_eval = out
        return out

    def _q_return_bias(self, rollouts) -> float:
        from drlr.diagnostics import q_return_bias

        gamma = float(self.cfg.algo.gamma)
        return float(
            np.mean([float(q_return_bias(self.algorithm.loss, r, gamma)) for r in rollouts])
        )

    def diagnostics(self) -> dict[str, Any]:
        try:
            from drlr.diagnostics import DemoGaussian, training_diagnostics
        except ImportError:
            return {}
        if not hasattr(self, "_demo_gaussian"):
            gaussian = self.algorithm.extras.get("demo_gaussian")  # honours algo.ridge
            if gaussian is None and self.demos is not None:
                gaussian = DemoGaussian(self.demos["observation"])
            self._demo_gaussian = gaussian
        if len(self.replay) == 0:
            return {}
        batch = self.sampler.sample()
        return to_float(training_diagnostics(self.algorithm, batch, self._demo_gaussian))

    def _log_diagnostics(self) -> dict[str, Any]:
        """Log :meth:`diagnostics` at once, not when the hook returns: a checkpoint written at the
        same frame then holds their log step, and a run killed after it logs them once."""
        metrics = self.diagnostics()
        if metrics:
            self.trainer._log(**metrics)
        return {}

    # --------------------------------------------------------------------------- checkpointing

    def state_dict(self, frames: int) -> dict[str, Any]:
        return {
            "frames": frames,
            "optim_count": self.trainer._optim_count,
            "loss": self.algorithm.loss.state_dict(),
            "policy": self.algorithm.exploration_policy.state_dict(),
            "selector_values": selector_values(self.algorithm.exploration_policy),
            "stepper": self.stepper.state_dict(),
            "rng": rng_state(),
            "wandb_id": self.logger.run_id(),
            "config": plain(self.cfg),
            "demo_fingerprint": None if self.demos is None else fingerprint(self.demos),
            "collection": self.collection_log.state_dict(),
            "schedule": self.eval_hook.state_dict(),
            "trainer_log": {str(k): int(v) for k, v in self.trainer._last_log.items()},
            "trainer_log_sums": self.trainer.interval_state(),
            "exact_collector": collector_state(self.collector),
        }

    def save(self, frames: int) -> Path:
        path = save_checkpoint(
            self.run_dir,
            frames,
            self.state_dict(frames),
            lambda folder: save_replay(self.replay, folder / "replay"),
            keep=int(self.cfg.checkpoint.keep),
        )
        self.last_checkpoint = path
        return path

    def _restore(self, state: dict[str, Any]) -> None:
        fp = None if self.demos is None else fingerprint(self.demos)
        if state.get("demo_fingerprint") != fp:
            raise DrlrError(
                "the demo dataset differs from the one this run was trained with: pass the original demos.path"
            )
        self.algorithm.loss.load_state_dict(state["loss"])
        self.algorithm.exploration_policy.load_state_dict(state["policy"])
        refresh_selector(self.algorithm.exploration_policy)
        load_selector_values(self.algorithm.exploration_policy, state.get("selector_values"))
        self.stepper.load_state_dict(state["stepper"])
        self.trainer._optim_count = state["optim_count"]
        self.collection_log.load_state_dict(
            state.get("collection", {"episodes": 0, "successes": 0})
        )
        if "schedule" in state:  # older checkpoints: schedules restart at the resumed frame
            self.eval_hook.load_state_dict(state["schedule"])
            self.trainer._last_log.update(state.get("trainer_log", {}))
            self.trainer.load_interval_state(state.get("trainer_log_sums", {}))
        load_replay(self.replay, self.resume_ckpt / "replay")
        if self.store_ref_actions is not None:  # a replay saved before the entry existed
            self.store_ref_actions.enabled = holds_reference_actions(self.replay)
        resume_collector(self.collector, state, str(self.resume_ckpt))
        set_rng_state(state["rng"])

    # ------------------------------------------------------------------------------------ run

    def _save_after_fault(self, cause: str) -> str:
        frames = self.trainer.collected_frames
        path = self.save(frames)
        return f"{cause} at {frames} frames; checkpoint {path}; continue with: drlr train resume={self.run_dir}"

    def train(self) -> dict[str, Any]:
        self.last_eval: dict[str, float] = {}
        self.stop_hook.install()
        watchdog = watch_workers(
            self.collector,
            lambda: (self.trainer.collected_frames, self.stepper.optimizer_step_count),
            self._save_after_fault,
        )
        try:
            self.trainer.train()
        except RuntimeError as exc:
            if not is_worker_failure(exc) or (watchdog is not None and not watchdog.claim()):
                raise
            raise DrlrError(self._save_after_fault(worker_failure(exc))) from exc
        finally:
            if watchdog is not None:
                watchdog.stop()
            self.stop_hook.restore()
            self.collector.shutdown()
            self.logger.shutdown()
            self.eval_env.close()
        return {
            "run_dir": str(self.run_dir),
            "frames": self.trainer.collected_frames,
            "eval": self.last_eval,
            "checkpoint": str(getattr(self, "last_checkpoint", "")),
            "stopped_by": self.stop_hook.name,
            "train_episodes": self.collection_log.episodes,
            "train_successes": self.collection_log.successes
            if self.collection_log.has_success
            else None,
        }


def train(cfg: DictConfig, allow_code: bool = False) -> dict[str, Any]:
    """Build and run a training run (``cfg.resume`` continues a saved run; ``allow_code``: see
    :class:`TrainingRun`)."""
    return TrainingRun(cfg, resume=cfg.get("resume"), allow_code=allow_code).train()

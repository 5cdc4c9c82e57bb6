"""Compose a training run from a resolved config and run it with TorchRL's ``Trainer``.

The data walks: collector batch (actions from the exploration policy) -> online replay -> for each
of ``utd * frames_per_batch`` gradient steps: mixed online + demo batch -> loss -> optimisers ->
priorities -> target soft-update -> weight sync to the workers -> logging -> periodic evaluation ->
periodic checkpoint. :class:`TrainingRun` builds every part; :func:`train` is the one-call API::

    from drlr.config import compose
    from drlr.run.training import train
    result = train(compose(["env=pendulum", "total_frames=2000"]))
    print(result["run_dir"], result["eval"])
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from drlr import DrlrError
from drlr.collectors import make_collector
from drlr.config.code_imports import algo_imports
from drlr.config.compose import plain
from drlr.config.loss_options import LossOptions
from drlr.config.run_config import record_resumed_config, require_resume_code_allowed
from drlr.data import (
    DemoStorage,
    MixedSampler,
    fingerprint,
    load_replay,
    make_online_replay,
    save_replay,
)
from drlr.data.reference_actions import StoreReferenceActions, holds_reference_actions
from drlr.envs import EnvFactory, make_env
from drlr.files.write_errors import is_disk_full, write_failure_reason
from drlr.modules.device import on_cpu
from drlr.run.actor_pretrain import log_pretrained_at_start, pretrain_at_start
from drlr.run.assembly import (
    DEFAULT_REPLAY_CAPACITY,
    build_agent,
    load_run_demos,
    prefill_replay,
    random_frames,
    seed_everything,
)
from drlr.run.checkpoint import (
    intact_hint,
    latest_checkpoint,
    load_state,
    rng_state,
    save_checkpoint,
    set_rng_state,
)
from drlr.run.evaluation import evaluate_policies, evaluation_gaps
from drlr.run.exact_resume import align_frames, collector_state, resume_collector
from drlr.run.hooks import (
    CollectionLogHook,
    EvalCheckpointHook,
    ReplayHook,
    RoundEndHook,
    to_float,
)
from drlr.run.interval_log import IntervalMeanTrainer
from drlr.run.loggers import drop_scalars_after, make_logger
from drlr.run.placement import cast_env, collector_devices, env_device, resolve_device
from drlr.run.progress import make_progress
from drlr.run.reference_eval import log_reference_at_start, reference_eval_episodes
from drlr.run.round_mean import RoundMean, RoundMeanLogHook
from drlr.run.run_dirs import prepare_run_dir, remove_if_created, write_refused
from drlr.run.run_lock import release_run_dir
from drlr.run.stop_signals import StopOnSignal
from drlr.run.updates import AlgorithmStepper
from drlr.run.worker_faults import is_worker_failure, watch_workers, worker_failure
from drlr.selection import load_selector_values, refresh_selector, selector_values
from drlr.selection.pi_episodes import training_transforms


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
        self.run_dir, created, self.run_lock = prepare_run_dir(cfg, resume)
        try:
            self._open(resume)
        except BaseException as exc:
            self._close_partial()
            release_run_dir(self.run_lock, undo=True)
            remove_if_created(self.run_dir, created)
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
        self.device = resolve_device(cfg.get("device"))  # drlr.run.placement
        self.env_device = env_device(plain(cfg.env), self.device)
        seed_everything(int(cfg.seed))
        env = make_env(
            plain(cfg.env),
            seed=int(cfg.seed) + 10_000,
            render=bool(cfg.eval.video),
            device=str(self.env_device),
        )
        self.obs_dim = env.observation_spec["observation"].shape[-1]
        self.action_spec = env.action_spec_unbatched  # the modules are built on the CPU, then moved
        if not on_cpu(self.action_spec.device):
            self.action_spec = self.action_spec.cpu()
        self.eval_env = cast_env(env, self.device)
        self.demos = load_run_demos(cfg, self.obs_dim, self.action_spec, check_rewards=True)
        if not resume:
            self.run_dir.mkdir(parents=True, exist_ok=True)
            OmegaConf.save(cfg, self.run_dir / "config.yaml")
        self._build(resume)
        if resume:  # what it trains to now (a raised total_frames) is what reports read
            record_resumed_config(self.run_dir, cfg)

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
        agent = build_agent(  # a resumed run keeps the reference it started with
            cfg,
            self.run_dir,
            self.obs_dim,
            self.action_spec,
            self.demos,
            resume is None,
            self.device,
        )
        self.reference, self.algorithm = agent.reference, agent.algorithm
        pretrained = (  # pi starts at mu (algo.pretrain_steps); a resumed run restores its weights
            {} if resume else pretrain_at_start(cfg, self.algorithm, self.demos, self.reference)
        )
        self._build_data()
        self._build_trainer()
        episodes = reference_eval_episodes(cfg)
        on_termination = bool(cfg.env.get("success_on_termination", False))
        self.reference_eval = (
            {}
            if self.resume_state
            else log_reference_at_start(
                self.reference, self.eval_env, episodes, self.logger, on_termination
            )
        )
        log_pretrained_at_start(
            pretrained,
            self.algorithm.eval_policy,
            self.eval_env,
            episodes,
            self.logger,
            on_termination,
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
            self.replay,
            self.demo_storage,
            cfg.algo.batch_size,
            cfg.algo.get("demo_batch_size", 0),
            device=self.device,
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
            plain(cfg.env),
            num_envs=int(cfg.env.get("num_envs", 1)),
            seed=int(cfg.seed),
            device=str(self.env_device),
            extra_transforms=training_transforms(cfg.algo),
            imports=algo_imports(cfg),
        )
        self.collector = make_collector(
            plain(cfg.collector),
            env_fn,
            self.algorithm.exploration_policy,
            total_frames=int(cfg.total_frames) - done,
            init_random_frames=max(0, random_frames(cfg) - done),
            devices=collector_devices(self.device, self.env_device),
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
            bool(LossOptions.from_config(cfg.algo).demos_in_loss),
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
        except OSError as exc:
            if not (is_disk_full(exc) or write_refused(exc, self.run_dir, True)):
                raise
            frames = self.trainer.collected_frames
            raise DrlrError(
                f"the run stopped at {frames} frames: {write_failure_reason(exc)}; "
                + intact_hint(self.run_dir)
            ) from exc
        finally:
            if watchdog is not None:
                watchdog.stop()
            self.stop_hook.restore()
            self.collector.shutdown()
            self.logger.shutdown()
            self.eval_env.close()
            release_run_dir(self.run_lock)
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

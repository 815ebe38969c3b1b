"""The training loop: plain off-policy RL (SAC) on the reward of the run's method.

The method (``algorithms/``: AILP's Algorithm 1, PEBBLE and the other baselines, the
true-reward reference) plugs in its reward model and its hooks; this loop knows none by name.
Phases of a run, all at episode boundaries so that a checkpoint never has to capture an
episode in progress:
0. the method's start (behaviour cloning, D-REX's rollouts), before the first step;
1. ``random_steps`` without SAC updates, acting uniformly at random (or with a BC actor);
2. ``entropy_steps`` of SAC on PEBBLE's state-entropy reward (methods that pre-train so); its
   end state is cached per (task, seed, settings) and shared by every such method's runs;
3. learning: SAC on the method's reward, the method's step and between-episode hooks (reward
   updates, query rounds), evaluation and checkpoints.
"""

from __future__ import annotations

import os
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from backend.envs.base import TaskEnv
from backend.learner.algorithms.base import Algorithm
from backend.learner.config import RunConfig
from backend.learner.demo_buffer import DemoBuffer
from backend.learner.evaluation import evaluate
from backend.learner.feedback import FeedbackSource
from backend.learner.imported import ImportedFeedback
from backend.learner.metrics import Averager, MetricsLog
from backend.learner.precision import dtype_name
from backend.learner.query import QuerySelector
from backend.learner.replay import ReplayBuffer, Transitions
from backend.learner.rewards import StateEntropyReward
from backend.learner.rollout import TrajectoryRecorder
from backend.learner.sac import SAC, Batch
from backend.learner.snapshots import SnapshotKeeper
from backend.learner.trajectory import Trajectory
from backend.learner.trajectory_store import TrajectoryStore

LOG_INTERVAL = 1000


@dataclass
class Progress:
    env_steps: int
    learning_steps: int
    steps_per_second: float
    last_success: float | None
    labels: int
    pending: int
    phase: str


ProgressCallback = Callable[[Progress], bool | None]
"""Called at every episode end; returning False asks the trainer to checkpoint and stop."""


class Trainer:
    """Wires the learner's parts; each is injectable for tests."""

    def __init__(
        self,
        cfg: RunConfig,
        env: TaskEnv,
        eval_env: TaskEnv,
        feedback: FeedbackSource,
        selector: QuerySelector,
        algorithm: Callable[[Trainer], Algorithm],
        demos: list[Trajectory],
        expert_return: float | None,
        log: MetricsLog,
        checkpoint_fn: Callable[[Trainer], None] | None = None,
        pretrain_cache: PretrainCache | None = None,
    ) -> None:
        self.cfg = cfg
        self.device = torch.device(cfg.device)
        self.env = env
        self.eval_env = eval_env
        self.feedback = feedback
        self.selector = selector
        self.expert_return = expert_return
        self.log = log
        self.checkpoint_fn = checkpoint_fn
        self.pretrain_cache = pretrain_cache
        seeds = np.random.SeedSequence(cfg.seed).spawn(4)
        self.rng = np.random.default_rng(seeds[0])
        env.seed(int(seeds[1].generate_state(1)[0]))
        eval_env.seed(int(seeds[2].generate_state(1)[0]))
        torch_seed = int(seeds[3].generate_state(1)[0])
        self.sac = SAC(env.obs_dim, env.act_dim, cfg.sac, self.device, seed=torch_seed)
        self.replay = ReplayBuffer(env.obs_dim, env.act_dim, cfg.sac.buffer_capacity, self.device)
        self.store = TrajectoryStore(self.device)
        self.demos = DemoBuffer(self.device)
        self.demos.add(demos)
        self.entropy_reward = StateEntropyReward(self.replay, cfg.pretrain.knn_k)
        # Counters (all restored by checkpoints).
        self.env_steps = 0
        self.started = False
        """The method's start (``Algorithm.on_start``) has run."""
        self.pretrain_done_at: int | None = None
        self.next_eval_at = 0
        self.next_checkpoint_at = cfg.checkpoint_interval
        self.next_log_at = LOG_INTERVAL
        self.averager = Averager()
        self.recent_success: deque[float] = deque(maxlen=10)
        self.last_eval_success: float | None = None
        self.snapshots = SnapshotKeeper()
        self.init_from: Callable[[], ImportedFeedback] | None = None
        """Reads the dataset a new run starts from (``RunConfig.init_from``); taken once, before
        the first step, so a resumed run never takes it again (its checkpoint holds it)."""
        self.imported: dict[str, float] = {}
        """What the run took from that dataset (``feedback/imported_*``)."""
        self._recorder: TrajectoryRecorder | None = None
        self.stopped = False
        """The last ``train`` call ended on request, not because the budget was spent."""
        self.on_evaluation: Callable[[list[Trajectory]], None] | None = None
        """Receives each evaluation's rollouts (the service renders one for its dashboard)."""
        self.interrupt_requested = False
        """Set from any thread: ``train`` checkpoints after the current environment step and
        returns (stopped). The episode in progress is cut short: its transitions stay in the
        replay buffer, it never becomes a trajectory, and a resumed run starts a new episode.
        Unlike a checkpoint between episodes, this one does not resume bit-identically."""
        self.checkpoint_requested = False
        """Set from any thread: checkpoint at the next episode end (time-based checkpoints)."""
        self.yield_share = 0.0
        """Set from any thread: the share of its time the loop gives away, by sleeping after each
        environment step (a worker's clip renderer has pairs to render: it gets the CPU without
        the training running at a lower priority than the rest of the machine)."""
        self._rate = RecentRate()
        self._rate_phase = ""
        self.threads_wanted: int | None = None
        """Torch threads to switch to, set from another thread (the worker's heartbeat chooses
        them from the machine's load); applied between steps by the training loop."""
        self._threads = cfg.threads
        self._pretrain_only = False
        self.algo: Algorithm = algorithm(self)
        """The run's method (the only part that differs between methods), chosen by the
        composition root: the loop imports no method."""

    # ----- phases -----------------------------------------------------------------------
    @property
    def pretraining(self) -> bool:
        return self.pretrain_done_at is None

    @property
    def learning_steps(self) -> int:
        return 0 if self.pretrain_done_at is None else self.env_steps - self.pretrain_done_at

    @property
    def takes_feedback(self) -> bool:
        """The method reads labels or demonstrations that arrive during the run."""
        return self.algo.takes_feedback

    def _rewards(self, t: Transitions) -> torch.Tensor:
        if self.pretraining and self.algo.info.entropy_pretraining:
            return self.entropy_reward(t)
        return self.algo.reward(t)

    # ----- the loop ---------------------------------------------------------------------
    def train(self, on_progress: ProgressCallback | None = None) -> dict[str, Any]:
        """Train until ``cfg.steps`` learning steps, or until ``on_progress`` returns False (it is
        called at every episode end); either way the run is checkpointed before returning."""
        self._threads = self.threads_wanted or self.cfg.threads
        torch.set_num_threads(self._threads)
        if self.pretraining and self.env_steps == 0 and self.pretrain_cache is not None:
            self.pretrain_cache.load_into(self)
        if not self.started:
            if self.init_from is not None:
                self.imported = self.algo.take_import(self.init_from())
                self.log.write({**self.base_record(), "phase": "imported", **self.imported})
            self.algo.on_start()
            self.started = True
        self._recorder = None
        self.stopped = False
        self._rate, self._rate_phase = RecentRate(), self._phase()
        self._rate.observe(time.perf_counter(), self.env_steps)
        while True:
            if self._recorder is None:
                # Between episodes: the only place where state is saved, so that a checkpoint
                # never has to capture an episode in progress.
                if self._at_boundary(on_progress):
                    break
                self._recorder = TrajectoryRecorder(self.env, self.env.reset())
            wanted = self.threads_wanted
            if wanted is not None and wanted != self._threads:
                self._threads = wanted
                torch.set_num_threads(wanted)
            t0 = time.perf_counter()
            self._env_step()
            share = self.yield_share
            if share > 0:
                time.sleep((time.perf_counter() - t0) * share / (1 - share))
            if self.interrupt_requested:
                self._interrupt(on_progress)
                break
        return dict(self.log.last)

    def close(self) -> None:
        """Close the environments (their simulators and any renderer they hold)."""
        self.env.close()
        self.eval_env.close()

    def pretrain(self, on_progress: ProgressCallback | None = None) -> None:
        """Only the reward-free pre-training, into its shared cache (unless that holds it
        already): what warms the cache for later runs of the same task, seed and settings.
        ``on_progress`` returning False stops it short, and nothing is cached."""
        if self.pretrain_cache is None or self.pretrain_cache.load_into(self):
            return
        self._pretrain_only = True
        try:
            self.train(on_progress)
        finally:
            self._pretrain_only = False

    def _interrupt(self, on_progress: ProgressCallback | None) -> None:
        self.interrupt_requested = False
        self._recorder = None
        if on_progress is not None:
            on_progress(self.progress())  # it may raise: e.g. a worker that lost its claim
        self.stopped = True
        self._final_checkpoint()

    def _at_boundary(self, on_progress: ProgressCallback | None) -> bool:
        """Work done between episodes. Returns True when the run is complete."""
        if self.pretraining and self.env_steps >= self.algo.info.pretrain_steps(self.cfg.pretrain):
            if self._pretrain_only:
                assert self.pretrain_cache is not None
                self.pretrain_cache.save_from(self)
                return True
            self._finish_pretraining()
        if not self.pretraining:
            if self.learning_steps >= self.next_eval_at:
                self._evaluate()
                self.next_eval_at += self.cfg.eval.interval
            self.algo.on_boundary()
        done = not self.pretraining and self.learning_steps >= self.cfg.steps
        if on_progress is not None and on_progress(self.progress()) is False and not done:
            self.stopped = True
            done = True
        if done:
            self._final_checkpoint()
        elif self.env_steps >= self.next_checkpoint_at or self.checkpoint_requested:
            self._checkpoint()
        return done

    def _final_checkpoint(self) -> None:
        # Feedback that arrived since the method last looked belongs in the final state.
        if not self.pretraining:
            self.algo.on_finish()
        self._checkpoint()

    def take_late_feedback(self) -> None:
        """After the budget is spent: take feedback that arrived since the last look into the
        final state, and checkpoint it (the run completes only once that state holds it all)."""
        self._final_checkpoint()

    def _checkpoint(self) -> None:
        self.checkpoint_requested = False
        # Advanced first, so that the saved state does not ask to checkpoint again on resume.
        while self.next_checkpoint_at <= self.env_steps:
            self.next_checkpoint_at += self.cfg.checkpoint_interval
        if self.checkpoint_fn is not None:
            self.checkpoint_fn(self)

    def _finish_pretraining(self) -> None:
        if self.pretrain_cache is not None:
            self.pretrain_cache.save_from(self)
        self.pretrain_done_at = self.env_steps
        if self.algo.info.entropy_pretraining and self.cfg.pretrain.entropy_steps > 0:
            # The critics learned the intrinsic reward's values; start them afresh (PEBBLE).
            self.sac.reset_critic()
        self.next_eval_at = 0
        self.algo.on_learning_start()
        precision = dtype_name(self.sac.compute_dtype)
        self.log.write({**self.base_record(), "phase": "learning_started", "sac_precision": precision})

    def _env_step(self) -> None:
        assert self._recorder is not None
        obs = self._recorder.current_obs
        if self.env_steps < self.cfg.pretrain.random_steps and not self.algo.info.behaviour_cloning:
            action = self.rng.uniform(-1.0, 1.0, size=self.env.act_dim)
        else:
            action = self.sac.act(obs)
        result = self.env.step(action)
        self._recorder.record(action, result)
        self.replay.add(obs, action, result.obs, result.terminated, result.reward)
        self.env_steps += 1
        if self.env_steps > self.cfg.pretrain.random_steps:
            self._sac_update()
        if not self.pretraining:
            self.algo.on_step()
        if self.env_steps >= self.next_log_at:
            self._log_train()
            self.next_log_at += LOG_INTERVAL
        if result.terminated or result.truncated:
            traj = self._recorder.finish()
            self.store.add(traj)
            self.recent_success.append(float(traj.success))
            self._recorder = None

    def _sac_update(self) -> None:
        t = self.replay.sample(self.cfg.sac.batch_size, self.rng)
        rewards = self._rewards(t)
        batch = Batch(t.obs, t.actions, rewards, t.next_obs, t.not_done)
        self.averager.add(self.sac.update(batch))
        self.averager.add({"train/reward_mean": float(rewards.mean())})

    # ----- metrics ----------------------------------------------------------------------
    def base_record(self) -> dict[str, Any]:
        return {"step": self.learning_steps, "env_steps": self.env_steps, "phase": self._phase()}

    def _phase(self) -> str:
        if not self.pretraining:
            return "learning"
        return "random" if self.env_steps < self.cfg.pretrain.random_steps else "pretrain"

    def steps_per_second(self) -> float:
        """Environment steps per second over the last minute or so (what a time-left estimate
        needs: the speed now, not the average since the start), measured afresh in each phase
        (random steps run many times faster than SAC updates); 0 while it is being measured."""
        phase = self._phase()
        if phase != self._rate_phase:
            self._rate, self._rate_phase = RecentRate(), phase
        self._rate.observe(time.perf_counter(), self.env_steps)
        return self._rate.rate()

    def _log_train(self) -> None:
        rec: dict[str, Any] = {
            **self.base_record(),
            **self.averager.pop(),
            "train/steps_per_second": self.steps_per_second(),
        }
        if self.recent_success:
            rec["train/episode_success"] = float(np.mean(self.recent_success))
        rec.update(self.algo.metrics())
        rec["feedback/demonstrations"] = len(self.demos)
        rec.update(self.imported)
        self.log.write(rec)

    def policy_fn(self) -> Callable[[np.ndarray], np.ndarray]:
        return lambda o: self.sac.act(o, deterministic=True)

    def _evaluate(self) -> None:
        if self.cfg.eval.episodes == 0:
            return
        metrics, trajs = evaluate(self.eval_env, self.policy_fn(), self.cfg.eval.episodes, self.expert_return)
        self.last_eval_success = metrics["eval/success"]
        best = self.snapshots.offer(self.sac.actor, self.env_steps, self.learning_steps, metrics["eval/success"],
                                    metrics["eval/return"])  # fmt: skip
        metrics["eval/new_best"] = float(best)  # 1 where this evaluation became the best so far
        metrics["eval/best_success"] = self.snapshots.best.success if self.snapshots.best else metrics["eval/success"]
        if self.on_evaluation is not None:
            self.on_evaluation(trajs)
        self.log.write({**self.base_record(), **metrics})

    def progress(self) -> Progress:
        return Progress(
            env_steps=self.env_steps,
            learning_steps=self.learning_steps,
            steps_per_second=self.steps_per_second(),
            last_success=self.last_eval_success,
            labels=self.algo.labels(),
            pending=self.algo.pending(),
            phase=self._phase(),
        )

    # ----- state ------------------------------------------------------------------------
    def pretrain_state(self, shared: bool = False) -> dict[str, Any]:
        """What pre-training produces; shared by every run of the same (task, seed, settings), so
        the cache (``shared``) leaves out what the run imported."""
        return {
            "sac": self.sac.state_dict(),
            "replay": self.replay.state_dict(),
            "store": self.store.state_dict(own_only=shared),
            "entropy_reward": self.entropy_reward.state_dict(),
            "rng": self.rng.bit_generator.state,
            "env_rng": self.env.get_rng_state(),
            "torch_rng": torch.get_rng_state(),
            "env_steps": self.env_steps,
            "next_log_at": self.next_log_at,
            "next_checkpoint_at": self.next_checkpoint_at,
            "recent_success": list(self.recent_success),
        }

    def load_pretrain_state(self, s: dict[str, Any]) -> None:
        self.sac.load_state_dict(s["sac"])
        self.replay.load_state_dict(s["replay"])
        self.store.load_state_dict(s["store"])
        self.entropy_reward.load_state_dict(s["entropy_reward"])
        self.rng.bit_generator.state = s["rng"]
        self.env.set_rng_state(s["env_rng"])
        torch.set_rng_state(s["torch_rng"])
        self.env_steps = int(s["env_steps"])
        self.next_log_at = int(s["next_log_at"])
        self.next_checkpoint_at = int(s["next_checkpoint_at"])
        self.recent_success = deque(s["recent_success"], maxlen=10)
        self.averager = Averager()

    def state_dict(self) -> dict[str, Any]:
        return {
            **self.pretrain_state(),
            **self.algo.state_dict(),
            "started": self.started,
            "demos": self.demos.state_dict(),
            "feedback": self.feedback.state_dict(),
            "eval_env_rng": self.eval_env.get_rng_state(),
            "pretrain_done_at": self.pretrain_done_at,
            "next_eval_at": self.next_eval_at,
            "averager": (dict(self.averager.sums), dict(self.averager.counts)),
            "last_eval_success": self.last_eval_success,
            "snapshots": self.snapshots.state_dict(),
            "imported": dict(self.imported),
        }

    def load_state_dict(self, s: dict[str, Any]) -> None:
        self.load_pretrain_state(s)
        self.algo.load_state_dict(s)
        self.started = bool(s.get("started", True))  # checkpoints from before: started
        self.demos.load_state_dict(s["demos"])
        self.feedback.load_state_dict(s["feedback"])
        self.eval_env.set_rng_state(s["eval_env_rng"])
        self.pretrain_done_at = s["pretrain_done_at"]
        self.next_eval_at = int(s["next_eval_at"])
        self.averager.sums, self.averager.counts = dict(s["averager"][0]), dict(s["averager"][1])
        self.last_eval_success = s["last_eval_success"]
        self.snapshots.load_state_dict(s.get("snapshots"))
        self.imported = dict(s.get("imported", {}))


class RecentRate:
    """A count's rate over a sliding window of recent observations; 0 (unknown) until the
    observations span ``min_span_seconds``, so that an estimate made from it does not leap
    about on the first few seconds of a phase."""

    def __init__(self, window_seconds: float = 60.0, min_span_seconds: float = 15.0) -> None:
        self.window = window_seconds
        self.min_span = min_span_seconds
        self.samples: deque[tuple[float, int]] = deque()

    def observe(self, t: float, count: int) -> None:
        self.samples.append((t, count))
        # Keep one sample older than the window, so that the rate spans all of it.
        while len(self.samples) > 2 and t - self.samples[1][0] >= self.window:
            self.samples.popleft()

    def rate(self) -> float:
        if len(self.samples) < 2:
            return 0.0
        (t0, c0), (t1, c1) = self.samples[0], self.samples[-1]
        return (c1 - c0) / (t1 - t0) if t1 - t0 >= self.min_span and t1 > t0 else 0.0


class PretrainCache:
    """Pre-training results on disk, keyed by everything that influences them.

    A cache file written by a different SAC layout (an older version of this code, say) is
    ignored and replaced, never half-loaded.
    """

    def __init__(self, path: Path) -> None:
        self.path = path

    def _usable(self, trainer: Trainer) -> dict[str, Any] | None:
        if not self.path.is_file():
            return None
        try:
            state = torch.load(self.path, weights_only=False)
        except Exception:  # a truncated or foreign file: recompute rather than fail
            return None
        return state if isinstance(state, dict) and trainer.sac.compatible(state.get("sac", {})) else None

    def load_into(self, trainer: Trainer) -> bool:
        state = self._usable(trainer)
        if state is None:
            return False
        trainer.load_pretrain_state(state)
        # When to checkpoint is the run's own setting, not the cache's: ``ailp pretrain`` writes
        # caches at the default interval (10,000 env steps), and a run of 500 that took one kept
        # no checkpoint, so no policy to download, until 10,000.
        every = trainer.cfg.checkpoint_interval
        trainer.next_checkpoint_at = (trainer.env_steps // every + 1) * every
        return True

    def save_from(self, trainer: Trainer) -> None:
        if self._usable(trainer) is not None:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(f"{self.path.name}.{os.getpid()}.tmp")  # concurrent writers (a grid)
        torch.save(trainer.pretrain_state(shared=True), tmp)
        tmp.replace(self.path)

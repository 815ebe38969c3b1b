"""``ailp worker``: claims queued runs and trains them, one at a time, until told to stop.

Several workers, on several machines, may share one database and one artifact folder.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
import socket
import threading
from pathlib import Path
from typing import Any

from sqlalchemy.orm import Session, sessionmaker

from backend.compose import SERVICE_DATASET, SERVICE_UPLOAD, build_trainer, check_config, check_device, resume_trainer
from backend.learner.checkpoint import CHECKPOINT_NAME
from backend.learner.config import ConfigError
from backend.learner.trainer import Trainer
from backend.settings import Settings, run_config_for_worker
from backend.teaching_data.records import TeachingData
from backend.worker.db_feedback import DatabaseFeedback, DatabaseMetrics
from backend.worker.heartbeat import Heartbeat, progress_values
from backend.worker.rendering import render_forever
from backend.worker.warm_ahead import WarmAhead
from storage.artifacts import ArtifactStore
from storage.db import make_engine, make_sessionmaker, migrate, transaction
from storage.events import add_event
from storage.models import CheckpointRecord
from storage.run_states import FeedbackArrived, WorkerOutcome, release
from storage.runs import Claim, LostClaim, claim_run

log = logging.getLogger("ailp.worker")

MAX_LATE_FEEDBACK_ROUNDS = 5
"""Labels come only for leased pairs, which a completing run stops handing out, so one or two
rounds suffice; the bound keeps a flood of demonstration uploads from holding a run open."""


def default_worker_name() -> str:
    return f"{socket.gethostname()}-worker"


class Worker:
    def __init__(self, settings: Settings, name: str | None = None, parent_pid: int | None = None) -> None:
        try:
            check_device(settings.worker_device)
        except ConfigError as exc:
            raise ConfigError(f"WORKER_DEVICE: {str(exc).partition(': ')[2]}") from None
        self.settings = settings
        self.parent_pid = parent_pid
        """Stop when this process is no longer our parent (``ailp serve`` died)."""
        self.name = name or default_worker_name()
        self.engine = make_engine(settings.database_url)
        migrate(self.engine)
        self.factory: sessionmaker[Session] = make_sessionmaker(self.engine)
        self.artifacts = ArtifactStore(settings.artifact_dir)
        self.stop_event = threading.Event()
        self._render_proc: mp.process.BaseProcess | None = None
        self._beats: Heartbeat | None = None
        """The heartbeat of the run being trained, if any."""
        self.warm_ahead = WarmAhead(self.factory, settings, lambda c: run_config_for_worker(c, settings),
                                    self._should_stop)  # fmt: skip

    # ----- process lifetime -------------------------------------------------------------
    def start_renderer(self) -> None:
        ctx = mp.get_context("spawn")
        data = self.settings.model_dump(mode="json")
        self._render_proc = ctx.Process(target=render_forever, args=(data, os.getpid()), name="ailp-render")
        self._render_proc.start()

    def close(self) -> None:
        if self._render_proc is not None and self._render_proc.is_alive():
            self._render_proc.terminate()
            self._render_proc.join(10)
        self.engine.dispose()

    def run_forever(self, render: bool = True, once: bool = False) -> None:
        if render:
            self.start_renderer()
        log.info("worker %s waiting for runs", self.name)
        try:
            while not self._should_stop():
                claim = self.claim()
                if claim is None:
                    if once:
                        return
                    if not self.warm_ahead.step():
                        self.stop_event.wait(self.settings.poll_seconds)
                    continue
                try:
                    self.execute(claim)
                finally:
                    self._beats = None
                if once:
                    return
        finally:
            self.close()

    def request_shutdown(self) -> None:
        """Checkpoint the run being trained after its current step, hand it back, and exit
        (safe to call from a signal handler)."""
        self.stop_event.set()
        beats = self._beats
        if beats is not None and beats.trainer is not None:
            beats.trainer.interrupt_requested = True

    def _should_stop(self) -> bool:
        if self.parent_pid is not None and os.getppid() != self.parent_pid:
            self.stop_event.set()
        return self.stop_event.is_set()

    def claim(self) -> Claim | None:
        with transaction(self.factory) as s:
            return claim_run(s, self.name, self.settings.stale_after_seconds)

    # ----- one run ----------------------------------------------------------------------
    def execute(self, claim: Claim) -> None:
        log.info("run %s: claimed (epoch %s, was %s)", claim.run_id, claim.epoch, claim.resumed_from.value)
        st = self.settings
        beats = Heartbeat(self.factory, claim, st.heartbeat_seconds, st.checkpoint_seconds, self._should_stop,
                          st.render_yield_share, auto_threads=st.worker_threads == 0)  # fmt: skip
        self._beats = beats
        try:
            with beats:
                trainer, feedback = self._build(claim, beats)
                recovered = feedback.recover()
                trainer.on_evaluation = lambda trajs: feedback.record_evaluation(trajs[0], trainer.env_steps)
                log.info("run %s: at env step %s; returned to the learner: %s", claim.run_id, trainer.env_steps,
                         recovered)  # fmt: skip
                beats.trainer = trainer
                if st.render_yield_share > 0:
                    # New pairs: make room for their clips at once (the heartbeat takes it back).
                    feedback.on_queries = lambda: setattr(trainer, "yield_share", st.render_yield_share)
                trainer.train(lambda _p: beats.check())
        except LostClaim as exc:
            log.warning("run %s: %s; letting it go", claim.run_id, exc)
            return
        except ConfigError as exc:
            self._release(claim, WorkerOutcome.FAILED, str(exc))
            return
        except Exception as exc:
            log.exception("run %s failed", claim.run_id)
            self._release(claim, WorkerOutcome.FAILED, f"{type(exc).__name__}: {exc}")
            return
        if trainer.stopped:
            self._release(claim, WorkerOutcome.INTERRUPTED, progress=progress_values(trainer.progress()))
        else:
            self._complete(claim, trainer, feedback)

    def _complete(self, claim: Claim, trainer: Trainer, feedback: DatabaseFeedback) -> None:
        """Complete the run once its final checkpoint holds every label and demonstration given to
        it: feedback that arrived after the learner's last look is taken and checkpointed first."""
        feedback.undo_window = 0.0  # the run is over: a label still within its undo window counts
        for _ in range(MAX_LATE_FEEDBACK_ROUNDS):
            try:
                self._release(claim, WorkerOutcome.FINISHED, progress=progress_values(trainer.progress()),
                              holds_feedback=trainer.takes_feedback)  # fmt: skip
                return
            except FeedbackArrived as exc:
                log.info("%s; taking it", exc)
                try:
                    trainer.take_late_feedback()
                except LostClaim as lost:
                    log.warning("run %s: %s; letting it go", claim.run_id, lost)
                    return
        # Feedback keeps arriving faster than it can be checkpointed: complete with what is held.
        self._release(claim, WorkerOutcome.FINISHED, progress=progress_values(trainer.progress()))

    def _build(self, claim: Claim, beats: Heartbeat) -> tuple[Trainer, DatabaseFeedback]:
        cfg = check_config(run_config_for_worker(claim.config, self.settings))
        run_dir = self.artifacts.run_dir(claim.run_id)
        st = self.settings
        feedback = DatabaseFeedback(self.factory, self.artifacts, claim.run_id, cfg.task, st.undo_window_seconds,
                                    st.max_upload_array_bytes, epoch=claim.epoch,
                                    gate=(cfg.feedback.gold_gate_after, cfg.feedback.gold_gate_accuracy))  # fmt: skip
        sink = DatabaseMetrics(self.factory, claim.run_id)
        hook = self._checkpoint_hook(claim, feedback, beats)
        if (run_dir / CHECKPOINT_NAME).is_file():
            # The run's config from the database with this machine's paths (not the config.json
            # of whichever machine wrote the checkpoint).
            trainer = resume_trainer(run_dir, feedback=feedback, metrics_sink=sink, on_checkpoint=hook, config=cfg)
        else:
            trainer = build_trainer(cfg, run_dir, feedback, metrics_sink=sink, on_checkpoint=hook,
                                    dataset_reader=self._read_dataset)  # fmt: skip
            # A first attempt that died before its first checkpoint: its records, in the
            # database and in the run folder's metrics.jsonl, are recomputed now.
            trainer.log.truncate_after(-1)
        return trainer, feedback

    def _read_dataset(self, ref: str) -> TeachingData:
        """``init_from`` of a service run: ``run:ID``, read from this service's database, or
        ``dataset:ID``, an upload in the artifact store."""
        from backend.teaching_data.hf import DatasetError, read_hf
        from backend.teaching_data.service_run import read_service_run

        if ref.startswith(SERVICE_UPLOAD):
            folder = self.artifacts.datasets_dir() / ref.removeprefix(SERVICE_UPLOAD)
            if not folder.resolve().is_relative_to(self.artifacts.datasets_dir().resolve()):
                raise DatasetError(f"{ref!r} names no uploaded dataset")
            return read_hf(folder)
        run_id = ref.removeprefix(SERVICE_DATASET)
        if not ref.startswith(SERVICE_DATASET) or not run_id.isdigit():
            raise DatasetError(f"{ref!r} is not run:ID (a service run starts only from its own runs)")
        with self.factory() as session:
            return read_service_run(session, int(run_id), self.artifacts, lambda uid: f"teacher-{uid}",
                                    str(self.settings.data_dir))  # fmt: skip

    def _checkpoint_hook(self, claim: Claim, feedback: DatabaseFeedback, beats: Heartbeat) -> Any:
        def on_checkpoint(trainer: Trainer, path: Path) -> None:
            beats.checkpointed()
            with transaction(self.factory) as s:
                s.add(
                    CheckpointRecord(
                        run_id=claim.run_id,
                        path=str(path.relative_to(self.artifacts.root)),
                        gen=feedback.gen - 1,  # state_dict() numbered this checkpoint and moved on
                        env_steps=trainer.env_steps,
                        learning_steps=trainer.learning_steps,
                        worker_id=self.name,
                    )
                )
                add_event(s, claim.run_id, "checkpoint", {"env_steps": trainer.env_steps})

        return on_checkpoint

    def _release(
        self,
        claim: Claim,
        outcome: WorkerOutcome,
        error: str | None = None,
        progress: dict[str, Any] | None = None,
        holds_feedback: bool = False,
    ) -> None:
        with transaction(self.factory) as s:
            status = release(s, claim.run_id, claim.epoch, outcome, error, progress, holds_feedback)
        log.info("run %s: %s", claim.run_id, status.value if status else "claim already lost")

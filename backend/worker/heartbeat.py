"""A worker's heartbeat: a timer thread that keeps the worker's claim on its run alive however
slow the training loop is, and relays pause/stop requests and shutdowns to the trainer.

The training loop only ever looks at plain flags (``Trainer.interrupt_requested``,
``Trainer.checkpoint_requested``); every database round trip happens here.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

from sqlalchemy.exc import SQLAlchemyError
from sqlalchemy.orm import Session, sessionmaker

from backend.learner.trainer import Progress, Trainer
from backend.machine import OtherLoad, choose_threads
from storage.db import transaction
from storage.events import add_event
from storage.feedback import clips_waiting
from storage.models import RunStatus
from storage.runs import Claim, LostClaim, heartbeat

log = logging.getLogger("ailp.worker")


def progress_values(p: Progress) -> dict[str, Any]:
    """The run row's progress columns."""
    return {
        "env_steps": p.env_steps,
        "learning_steps": p.learning_steps,
        "phase": p.phase,
        "steps_per_second": round(p.steps_per_second, 2),
        "last_success": p.last_success,
    }


class Heartbeat:
    """Reports progress every ``interval`` seconds from its own thread.

    - A confirmed heartbeat refreshes the claim; a pause/stop request, or ``should_stop()``
      (the worker is shutting down), interrupts the trainer, which checkpoints after its
      current step.
    - Losing the claim (another worker took the run over) also interrupts the trainer; the
      training thread then raises :class:`LostClaim` from :meth:`check` before writing anything.
    - Every ``checkpoint_seconds`` it asks for a checkpoint at the next episode end, so that a
      slow machine never has much to redo after a crash.
    - While the run's pairs wait for clips, the trainer gives ``render_yield_share`` of its time
      to the worker's renderer (``Trainer.yield_share``); it takes it back once they are ready.
    - With ``auto_threads``, it sets the trainer's torch threads from what other processes keep
      busy (``backend.machine.choose_threads``): two on an idle machine, one beside other work.
    """

    def __init__(
        self,
        factory: sessionmaker[Session],
        claim: Claim,
        interval: float,
        checkpoint_seconds: float,
        should_stop: Callable[[], bool],
        render_yield_share: float = 0.0,
        auto_threads: bool = False,
    ) -> None:
        self.factory = factory
        self.load = OtherLoad() if auto_threads else None
        """Samples the other processes' load, when the threads are chosen from it."""
        self.render_yield_share = render_yield_share
        """Given by the trainer to the renderer while the run's pairs wait for clips."""
        self.claim = claim
        self.trainer: Trainer | None = None
        """Attached once built; until then beats only keep the claim (building can be slow)."""
        self.interval = interval
        self.checkpoint_seconds = checkpoint_seconds
        self.should_stop = should_stop
        self.requested = False
        """The admin asked to pause or stop the run (it is pausing or stopping)."""
        self.lost = False
        self.last_confirmed = time.monotonic()
        self.last_checkpoint = time.monotonic()
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._loop, name=f"ailp-heartbeat-{claim.run_id}", daemon=True)

    # ----- lifetime ---------------------------------------------------------------------
    def __enter__(self) -> Heartbeat:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._done.set()
        self._thread.join(max(10.0, 3 * self.interval))

    def _loop(self) -> None:
        while not self._done.wait(self.interval):
            try:
                if self.beat():
                    return
            except Exception:  # a silent thread would lose the run of a live worker: keep beating
                log.exception("run %s: heartbeat", self.claim.run_id)

    # ----- one beat ---------------------------------------------------------------------
    def beat(self) -> bool:
        """Report once; returns True when there is nothing more to report (claim lost)."""
        trainer = self.trainer
        p = trainer.progress() if trainer is not None else None
        values = progress_values(p) if p is not None else {}
        try:
            with transaction(self.factory) as s:
                status = heartbeat(s, self.claim.run_id, self.claim.epoch, values)
                waiting = self.render_yield_share > 0 and clips_waiting(s, self.claim.run_id) > 0
                if p is not None:
                    add_event(s, self.claim.run_id, "progress", {**values, "labels": p.labels, "pending": p.pending})
        except LostClaim as exc:
            log.warning("run %s: %s", self.claim.run_id, exc)
            self.lost = True
            if trainer is not None:
                trainer.interrupt_requested = True
            return True
        except SQLAlchemyError as exc:  # the database restarting, a lock timeout: try again next beat
            log.warning("run %s: heartbeat failed (%s); retrying", self.claim.run_id, type(exc).__name__)
            return False
        self.last_confirmed = time.monotonic()
        self.requested = status is not RunStatus.RUNNING
        if trainer is not None:
            trainer.yield_share = self.render_yield_share if waiting else 0.0
            if self.load is not None:
                trainer.threads_wanted = choose_threads(self.load.cores_busy(), trainer.threads_wanted or 1)
            if self.requested or self.should_stop():
                trainer.interrupt_requested = True
            if self.last_confirmed - self.last_checkpoint >= self.checkpoint_seconds:
                trainer.checkpoint_requested = True
        return False

    def checkpointed(self) -> None:
        self.last_checkpoint = time.monotonic()

    def check(self) -> bool:
        """From the training thread, before it writes a checkpoint: raises :class:`LostClaim` if
        the run is no longer ours; returns whether the trainer should go on.

        If the thread has not confirmed the claim for a while (the process was frozen, say with
        SIGSTOP, and has just been thawed), the claim is confirmed here first, synchronously.
        """
        if not self.lost and time.monotonic() - self.last_confirmed > 3 * self.interval:
            self.beat()
        if self.lost:
            raise LostClaim(f"run {self.claim.run_id} is no longer held at epoch {self.claim.epoch}")
        return not self.requested and not self.should_stop()

"""The service's commands: ``ailp serve``, ``ailp worker``, ``ailp oracle``, ``ailp admin-token``."""

from __future__ import annotations

import argparse
import gc
import json
import logging
import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import fields
from typing import Any

from backend.learner.config import ConfigError
from backend.learner.config_schema import field_docs
from backend.teachers.simulated import TEACHER_PRESETS, TeacherParams


def add_parsers(sub: Any, positive_int: Any, nonneg_int: Any) -> None:
    s = sub.add_parser("serve", help="start the teaching service (API, and training workers)")
    s.add_argument("--host", help="bind address (default: HOST or 127.0.0.1)")
    s.add_argument("--port", type=nonneg_int, help="port (default: PORT or 8000)")
    s.add_argument(
        "--workers", type=nonneg_int, help="training workers to start beside the API (default: WORKERS or 1)"
    )

    w = sub.add_parser("worker", help="train queued runs from the database")
    w.add_argument("--name", help="worker name, unique per machine (default: <hostname>-worker)")
    w.add_argument("--once", action="store_true", help="train at most one run, then exit")
    w.add_argument("--no-render", action="store_true", help="do not start the clip renderer")
    w.add_argument("--parent-pid", type=positive_int, help="stop when this process is no longer the parent")

    o = sub.add_parser("oracle", help="a simulated teacher that answers queries through the HTTP API")
    o.add_argument("--api", required=True, help="base URL of the service, e.g. http://127.0.0.1:8000")
    o.add_argument("--token", required=True, help="an oracle token (an invitation with role 'oracle')")
    o.add_argument("--teacher", default="oracle", help=f"a preset: {', '.join(TEACHER_PRESETS)}")
    for name, doc in field_docs(TeacherParams).items():  # each overrides the preset's value
        help_ = f"{doc} (default: the preset's)"
        o.add_argument(_teacher_flag(name), type=float, dest=f"teacher_{name}", metavar="X", help=help_)
    o.add_argument("--run", type=positive_int, help="only this run (and stop when it ends)")
    o.add_argument("--max-labels", type=positive_int, help="stop after this many answers")
    o.add_argument("--idle-exit", type=float, help="stop after this many seconds without a pair")
    o.add_argument("--seed", type=nonneg_int, default=0)

    sub.add_parser("admin-token", help="revoke the admin's tokens and print a new one")

    t = sub.add_parser("tokens", help="list tokens, or revoke one (a teacher's, an oracle's)")
    t_sub = t.add_subparsers(dest="tokens_command", required=True, metavar="{list,revoke}")
    tl = t_sub.add_parser("list", help="every token: id, prefix, user, role, runs, revoked")
    tl.add_argument("--live", action="store_true", help="only tokens not revoked")
    tr = t_sub.add_parser("revoke", help="revoke a token by its id (API processes refuse it within seconds)")
    tr.add_argument("token_id", type=positive_int, metavar="TOKEN_ID")


def _settings(args: argparse.Namespace) -> Any:
    from pydantic import ValidationError

    from backend.settings import Settings

    overrides = {k: getattr(args, k, None) for k in ("host", "port", "workers")}
    try:
        return Settings(**{k: v for k, v in overrides.items() if v is not None})
    except ValidationError as exc:
        err = exc.errors()[0]
        raise ConfigError(f"{str(err['loc'][0]).upper()}: {err['msg']}") from None


def _freeze_startup_heap() -> None:
    """Move what start-up allocated (torch, scipy, the app: some 330,000 tracked objects) out of
    the collector's reach. A full collection otherwise walks all of them with the GIL held: a
    stall of 100-180 ms for every request in flight, each time one runs (docs/architecture.md)."""
    gc.collect()
    gc.freeze()


def cmd_serve(args: argparse.Namespace) -> int:
    import uvicorn

    from backend.service.app import create_app

    settings = _settings(args)

    @contextmanager
    def workers() -> Iterator[None]:
        # Tied to the app's lifespan: uvicorn re-raises SIGTERM after shutting down, so code
        # after uvicorn.run would never run.
        procs = []
        for i in range(settings.workers):
            name = f"{os.uname().nodename}-serve-{i}"
            cmd = [sys.executable, "-m", "backend.cli", "worker", "--name", name, "--parent-pid", str(os.getpid())]
            procs.append(subprocess.Popen(cmd))
        _freeze_startup_heap()
        try:
            yield
        finally:
            for p in procs:
                p.send_signal(signal.SIGTERM)  # they checkpoint and hand their runs back
            for p in procs:
                try:
                    p.wait(30)  # a worker checkpoints after its current step: seconds
                except subprocess.TimeoutExpired:
                    p.kill()

    app = create_app(settings, workers)
    token = app.state.new_admin_token
    if token is not None:
        print(f"ailp: admin token (shown once): {token}", flush=True)
    print(f"ailp: serving on http://{settings.host}:{settings.port} (API docs at /docs)", flush=True)
    # Open event streams (dashboards) would hold a graceful shutdown forever.
    uvicorn.run(app, host=settings.host, port=settings.port, log_level="warning", timeout_graceful_shutdown=2)
    return 0


def cmd_worker(args: argparse.Namespace) -> int:
    from backend.worker.worker import Worker

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    logging.getLogger("alembic").setLevel(logging.WARNING)
    worker = Worker(_settings(args), args.name, args.parent_pid)

    def stop(signum: int, _frame: Any) -> None:
        worker.request_shutdown()

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    if not args.no_render:
        worker.start_renderer()
    if worker.settings.train_niceness:
        os.nice(worker.settings.train_niceness)  # after the renderer started: it keeps its priority
    worker.run_forever(render=False, once=args.once)
    return 0


def _teacher_flag(field_name: str) -> str:
    return "--" + field_name.replace("_", "-")


def cmd_oracle(args: argparse.Namespace) -> int:
    from backend.teachers import make_teacher
    from backend.teachers.http_teacher import HttpTeacher, TeacherError

    overrides = {f.name: v for f in fields(TeacherParams) if (v := getattr(args, f"teacher_{f.name}")) is not None}
    try:
        teacher = HttpTeacher(args.api, args.token, make_teacher(args.teacher, args.seed, **overrides), args.run)
    except ValueError as exc:  # a bad preset, or a field out of its range (its name comes first)
        name = str(exc).split()[0]
        flag = _teacher_flag(name) if name in overrides else "--teacher"
        raise ConfigError(f"{flag}: {exc}") from None
    except TeacherError as exc:
        raise ConfigError(str(exc)) from None
    try:
        stats = teacher.teach(args.max_labels, args.idle_exit)
    except TeacherError as exc:
        raise ConfigError(str(exc)) from None
    except Exception as exc:  # connection refused, DNS...: one line naming the flag
        raise ConfigError(f"--api: {args.api}: {type(exc).__name__}: {exc}") from None
    finally:
        teacher.close()
    print(json.dumps({"answered": stats.answered, "conflicts": stats.conflicts}))
    return 0


def cmd_admin_token(args: argparse.Namespace) -> int:
    from sqlalchemy import select, update

    from backend.service.auth import create_user, issue_token
    from storage.db import make_engine, make_sessionmaker, migrate, transaction
    from storage.models import Role, Token, User, utcnow

    settings = _settings(args)
    engine = make_engine(settings.database_url)
    migrate(engine)
    with transaction(make_sessionmaker(engine)) as s:
        admin = s.scalars(select(User).where(User.role == Role.ADMIN)).first()
        if admin is None:
            _, token = create_user(s, "admin", Role.ADMIN)
        else:
            s.execute(update(Token).where(Token.user_id == admin.id).values(revoked_at=utcnow()))
            token = issue_token(s, admin)
    engine.dispose()
    print(token)
    return 0


def cmd_tokens(args: argparse.Namespace) -> int:
    from backend.service.auth import list_tokens, revoke_token
    from storage.db import make_engine, make_sessionmaker, migrate, transaction

    settings = _settings(args)
    engine = make_engine(settings.database_url)
    migrate(engine)
    try:
        with transaction(make_sessionmaker(engine)) as s:
            if args.tokens_command == "revoke":
                try:
                    found = revoke_token(s, args.token_id)
                except ValueError as exc:
                    raise ConfigError(f"TOKEN_ID: {exc}") from None
                if found is None:
                    raise ConfigError(f"TOKEN_ID: no token {args.token_id}")
                print(f"revoked token {args.token_id} (refused within {settings.token_cache_seconds:g} s)")
                return 0
            for t in list_tokens(s, include_revoked=not args.live):
                revoked = t.revoked_at.isoformat(timespec="seconds") if t.revoked_at else "-"
                runs = ",".join(map(str, t.run_ids)) or "-"
                print(f"{t.id}\t{t.prefix}\t{t.user_name}\t{t.role.value}\truns={runs}\trevoked={revoked}")
    finally:
        engine.dispose()
    return 0


HANDLERS = {"serve": cmd_serve, "worker": cmd_worker, "oracle": cmd_oracle, "admin-token": cmd_admin_token,
            "tokens": cmd_tokens}  # fmt: skip

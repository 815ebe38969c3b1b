"""``ailp teleop``: record demonstrations for a run by tele-operating its task in a browser."""

from __future__ import annotations

import argparse
import os
import signal
import sys
from typing import Any

from backend.learner.config import ConfigError

TOKEN_ENV = "AILP_TOKEN"
"""The environment variable a token may come in: unlike an argument, no other user sees it."""


def _token(args: argparse.Namespace) -> str | None:
    if args.token is not None:
        return str(args.token)
    if args.token_file is not None:
        from pathlib import Path

        try:
            return Path(args.token_file).read_text().strip()
        except OSError as exc:
            raise ConfigError(f"--token-file: {exc}") from None
    return os.environ.get(TOKEN_ENV) or None


def add_parser(sub: Any, positive_int: Any, nonneg_int: Any) -> None:
    t = sub.add_parser("teleop", help="drive the robot in a browser (viser) and upload demonstrations to a run")
    t.add_argument("--api", help="base URL of the service, e.g. http://127.0.0.1:8000 (with --token and --run)")
    t.add_argument("--token", help="a token with access to the run (a teacher's or the admin's); visible to "
                   f"other users in ps: prefer {TOKEN_ENV} or --token-file")  # fmt: skip
    t.add_argument("--token-file", help="a file holding the token (readable by you alone)")
    t.add_argument("--run", type=positive_int, help="the run to record for; its task is the scene")
    t.add_argument("--task", help="practise a task without a run (nothing is uploaded)")
    t.add_argument("--host", default="127.0.0.1", help="bind address of the viewer (default: 127.0.0.1)")
    t.add_argument("--port", type=nonneg_int, default=8090, help="viewer port (default 8090)")
    t.add_argument("--seed", type=nonneg_int, default=0, help="seeds the episodes' layouts")
    t.add_argument("--idle-timeout", type=float, help="stop after this many seconds with no viewer and no input")


def cmd_teleop(args: argparse.Namespace) -> int:
    from teacher_ui.app import TeleopApp
    from teacher_ui.client import TeachClient, TeleopError
    from teacher_ui.session import TeleopSession

    token = _token(args)
    remote = [args.api, token, args.run]
    if any(v is not None for v in remote) and not all(v is not None for v in remote):
        raise ConfigError(f"--api, --token ({TOKEN_ENV} or --token-file) and --run go together "
                          "(or give --task to practise without a run)")  # fmt: skip
    if args.idle_timeout is not None and args.idle_timeout <= 0:
        raise ConfigError("--idle-timeout: must be > 0 seconds")
    client = None
    if args.run is not None:
        assert token is not None
        client = TeachClient(args.api, token, args.run)
        try:
            run = client.run()
        except TeleopError as exc:
            raise ConfigError(f"--run: {exc}") from None
        if run.get("demonstrations_refused"):  # nothing recorded here would ever be read
            client.close()
            raise ConfigError(f"--run: {run['demonstrations_refused']} (practise with --task instead)")
        task, title = str(run["task"]), f"Run {args.run}: {run['task']}"
    elif args.task is not None:
        task, title = args.task, f"Practice: {args.task}"
    else:
        raise ConfigError("--run (with --api and --token) or --task is required")
    try:
        session = TeleopSession(task, args.seed)
    except ValueError as exc:
        raise ConfigError(f"--task: {exc}") from None
    try:
        app = TeleopApp(session, client, title, host=args.host, port=args.port, idle_timeout=args.idle_timeout)
    except OSError as exc:
        raise ConfigError(f"--port: {exc}") from None
    signal.signal(signal.SIGTERM, lambda *_: app.stop())
    print(f"teleop: http://{args.host}:{app.port}/ ({title})", file=sys.stderr, flush=True)
    app.start()
    try:
        app.wait()
    finally:
        app.stop()
        if client is not None:
            client.close()
    return 0

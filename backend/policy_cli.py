"""``ailp export`` and ``ailp eval --policy``: a run's policy as a file of its own, from a run
folder or a service run, and that file evaluated (``backend/policy_files.py`` does the work)."""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
from pathlib import Path

from backend.learner.config import ConfigError
from backend.learner.snapshots import PolicyChoice
from backend.teaching_data.formats import ExportFormat


def _export_from_service(args: argparse.Namespace) -> int:
    import httpx

    if args.run_dir is not None:
        raise ConfigError("--api: give a run folder or --api, not both")
    for flag in ("token", "run"):
        if getattr(args, flag) is None:
            raise ConfigError(f"--{flag}: needed with --api")
    out = Path(args.out)
    tmp = out.with_name(out.name + ".part")
    if ExportFormat(args.format).is_dataset:
        _fresh_folder(out).rmdir()  # checks --out before the download
    params = {"format": args.format, "which": args.which}
    try:
        with httpx.stream("GET", f"{args.api.rstrip('/')}/api/runs/{args.run}/export", params=params,
                          headers={"Authorization": f"Bearer {args.token}"}, timeout=120) as r:  # fmt: skip
            if r.status_code != 200:
                r.read()
                try:
                    detail = r.json().get("detail")
                except ValueError:
                    detail = r.text[:200]
                flag = "--token" if r.status_code in (401, 403) else "--run" if r.status_code in (404, 409) else "--api"
                raise ConfigError(f"{flag}: the service said {r.status_code}: {detail}")
            out.parent.mkdir(parents=True, exist_ok=True)
            with tmp.open("wb") as f:
                for chunk in r.iter_bytes():
                    f.write(chunk)
    except httpx.HTTPError as exc:
        tmp.unlink(missing_ok=True)
        raise ConfigError(f"--api: {exc}") from None
    if not ExportFormat(args.format).is_dataset:
        tmp.replace(out)
        print(json.dumps({"path": str(out), "bytes": out.stat().st_size, "run": args.run, "which": args.which}))
        return 0
    size = tmp.stat().st_size
    folder = _fresh_folder(out)
    try:
        _unzip(tmp, folder)
        if out.exists():
            out.rmdir()
        folder.replace(out)
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise
    finally:
        tmp.unlink(missing_ok=True)
    print(json.dumps({"path": str(out), "zip_bytes": size, "run": args.run, "format": args.format}))
    return 0


def _unzip(archive: Path, into: Path) -> None:
    import zipfile

    # The service's zip holds one folder (named after the run); its contents become --out.
    with zipfile.ZipFile(archive) as z:
        for info in z.infolist():
            inner = info.filename.split("/", 1)[1] if "/" in info.filename else ""
            target = (into / inner).resolve()
            if not inner or into.resolve() not in target.parents:
                raise ConfigError(f"--api: the export holds a path outside its folder: {info.filename!r}")
            if info.is_dir():
                continue
            target.parent.mkdir(parents=True, exist_ok=True)
            with z.open(info) as src, target.open("wb") as dst:
                shutil.copyfileobj(src, dst, 1 << 20)


def _fresh_folder(out: Path) -> Path:
    """A new folder beside ``out`` to write into, renamed to ``out`` once complete, so that a
    failed export leaves nothing behind."""
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise ConfigError(f"--out: {out} exists and is not an empty folder")
    out.parent.mkdir(parents=True, exist_ok=True)
    return Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))


def _export_dataset(args: argparse.Namespace, fmt: ExportFormat) -> int:
    from backend.teaching_data.formats import write_dataset
    from backend.teaching_data.sources import RunFolderData

    run_dir, out = Path(args.run_dir), Path(args.out)
    from backend.compose import config_of_run
    from backend.learner.checkpoint import CHECKPOINT_NAME

    config_of_run(run_dir)  # a ConfigError naming RUN_DIR if it is not a run folder
    if not (run_dir / CHECKPOINT_NAME).is_file():
        raise ConfigError(f"RUN_DIR: {run_dir} has no checkpoint yet: nothing to export")
    if args.videos and fmt is not ExportFormat.LEROBOT:
        raise ConfigError("--videos: only the lerobot format holds videos")
    if args.videos:
        from backend.teaching_data.formats import choose_gl_for_videos

        choose_gl_for_videos()
    tmp = _fresh_folder(out)
    try:
        written = write_dataset(RunFolderData(run_dir, args.licence), fmt, tmp, videos=args.videos)
        if out.exists():
            out.rmdir()
        tmp.replace(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    print(json.dumps({**written, "path": str(out)}))
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from backend.policy_files import NoPolicyError, export_run_dir_policy

    if args.api is not None:
        if args.videos:
            raise ConfigError("--videos: a service export has none; export the run folder, or render them here")
        return _export_from_service(args)
    if args.run_dir is None:
        raise ConfigError("RUN_DIR: give a run folder, or --api with --token and --run")
    fmt = ExportFormat(args.format)
    if fmt.is_dataset:
        return _export_dataset(args, fmt)
    try:
        info = export_run_dir_policy(Path(args.run_dir), Path(args.out), PolicyChoice(args.which))
    except NoPolicyError as exc:
        raise ConfigError(f"RUN_DIR: {exc}") from None
    print(json.dumps(info))
    return 0


def eval_policy_file(args: argparse.Namespace) -> int:
    import numpy as np
    import torch

    from backend.demos import expert_mean_return
    from backend.envs import UnknownTaskError, make_env, validate_task
    from backend.learner.evaluation import evaluate
    from backend.learner.policy_export import load_policy

    if args.run_dir is not None:
        raise ConfigError("--policy: give a run folder or --policy, not both")
    try:
        module, meta = load_policy(Path(args.policy))
    except ValueError as exc:
        raise ConfigError(f"--policy: {exc}") from None
    try:
        task = validate_task(args.task or meta["task"])
    except UnknownTaskError as exc:
        raise ConfigError(f"--task: {exc}") from None
    env = make_env(task, args.seed)
    try:
        if env.obs_dim != meta["obs_dim"] or env.act_dim != len(meta["action_low"]):
            raise ConfigError(f"--task: {task} has {env.obs_dim} observations and {env.act_dim} actions; the policy "
                              f"takes {meta['obs_dim']} and gives {len(meta['action_low'])}")  # fmt: skip

        def act(obs: np.ndarray) -> np.ndarray:
            with torch.no_grad():
                a = module.normalized(torch.as_tensor(obs, dtype=torch.float32))
            return a.numpy().astype(np.float64)

        metrics, _ = evaluate(env, act, args.episodes, expert_mean_return(task))
    finally:
        env.close()
    print(json.dumps({"policy": args.policy, "task": task, "env_steps": meta["env_steps"], **metrics}))
    return 0

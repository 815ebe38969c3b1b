"""``ailp``: the command-line caller of the learner (train, eval, demos) and of the service."""

from __future__ import annotations

import argparse
import enum
import json
import os
import sys
from pathlib import Path
from typing import Any, NoReturn, get_args, get_origin

from backend.learner.config import (
    Bounds,
    ConfigError,
    DemoKind,
    RunConfig,
    from_dict,
    load_config_file,
    merge_config,
)
from backend.learner.config_schema import ConfigField, field_docs, leaf_fields
from backend.learner.snapshots import PolicyChoice
from backend.teaching_data.formats import ExportFormat

DEFAULT_STEPS = 20_000
"""Default learning budget of ``ailp train``: a short run that shows the loop working."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        # One line naming the option, not a usage dump.
        self.exit(2, f"ailp: error: {message}\n")


def _number(kind: type[int] | type[float], minimum: float, strict: bool) -> Any:
    """An argparse type: a number of ``kind`` that is > minimum (strict) or >= minimum."""
    bound = f"{'>' if strict else '>='} {minimum:g}"

    def parse(text: str) -> int | float:
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {'an integer' if kind is int else 'a number'}") from None
        if not (v > minimum if strict else v >= minimum):
            raise argparse.ArgumentTypeError(f"{text!r} must be {bound}")
        return v

    return parse


_positive_int = _number(int, 0, strict=True)
_nonneg_int = _number(int, 0, strict=False)
_nonneg_float = _number(float, 0, strict=False)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="ailp", description="AILP Teach: learn from demonstrations and preferences.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    t = sub.add_parser("train", help="train a run headless with a simulated teacher")
    add_config_flags(t)
    t.add_argument("--out", help="run folder (default: a new runs/<task>-<method>-s<seed>[-N])")
    t.add_argument("--config", help="TOML or JSON file with any RunConfig fields")
    t.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    t.add_argument("--quiet", action="store_true", help="no progress bar")

    e = sub.add_parser("eval", help="evaluate the saved policy of a run, or an exported policy file")
    e.add_argument("run_dir", metavar="RUN_DIR", nargs="?", help="a run folder (or give --policy)")
    e.add_argument("--policy", help="a policy file from `ailp export --format policy`")
    e.add_argument("--task", help="the task to evaluate --policy on (default: the one it was trained on)")
    e.add_argument("--episodes", type=_positive_int, default=10)
    e.add_argument("--seed", type=_nonneg_int, default=12345)

    x = sub.add_parser("export", help="export what a run was taught (its dataset) or learned (its policy)")
    x.add_argument("run_dir", metavar="RUN_DIR", nargs="?", help="a run folder written by `ailp train --out`")
    x.add_argument("--api", help="or a service run: the service's base URL, e.g. http://127.0.0.1:8000")
    x.add_argument("--token", help="with --api: the admin's token")
    x.add_argument("--run", type=_positive_int, help="with --api: the run's id")
    x.add_argument("--format", choices=[f.value for f in ExportFormat], default=ExportFormat.POLICY.value,
                   help="; ".join(f"{f.value}: {field_docs(ExportFormat)[f.name]}" for f in ExportFormat))  # fmt: skip
    x.add_argument("--out", required=True, help="the file (policy) or the new folder (datasets) to write")
    x.add_argument("--licence", default="unknown", help="the dataset card's licence (a Hugging Face licence id)")
    x.add_argument(
        "--videos", action="store_true", help="lerobot: render every episode into videos/ (minutes for long runs)"
    )
    x.add_argument(
        "--which",
        choices=[c.value for c in PolicyChoice],
        default=PolicyChoice.LATEST.value,
        help="latest: the actor at the latest evaluation; best: at the best one (success, then return)",
    )

    d = sub.add_parser("demos", help="record demonstrations from the scripted (or degraded) expert")
    d.add_argument("--task", required=True)
    d.add_argument("--kind", choices=[k.value for k in DemoKind], default="expert")
    d.add_argument("-n", type=_positive_int, default=10)
    d.add_argument("--seed", type=_nonneg_int, default=0)
    d.add_argument("--out", required=True, help="output .npz")

    w = sub.add_parser(
        "pretrain", help="warm the pre-training caches that new runs start from (the service's DATA_DIR)"
    )
    add_config_flags(w)
    w.add_argument("--seeds", help="seeds to warm: 0-4, 0,2,7 or 3 (default: --seed)")
    w.add_argument("--config", help="TOML or JSON file with any RunConfig fields (those of the runs to come)")
    w.add_argument("--quiet", action="store_true", help="no progress on stderr")

    from backend.service_cli import add_parsers

    add_parsers(sub, _positive_int, _nonneg_int)
    from backend.grid.cli import add_parsers as add_grid_parsers

    add_grid_parsers(sub, _positive_int)
    from teacher_ui.cli import add_parser as add_teleop_parser

    add_teleop_parser(sub, _positive_int, _nonneg_int)
    return p


def _config_type(tp: Any, bounds: Bounds | None) -> Any:
    """An argparse type for one value of a config field: its kind, within its documented range."""
    kind = int if tp is int else float

    def parse(text: str) -> int | float:
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {'an integer' if kind is int else 'a number'}") from None
        if bounds is not None and not bounds.contains(v):
            raise argparse.ArgumentTypeError(f"{text!r} must be in {bounds.describe()}")
        return v

    return parse


def _flag_kwargs(f: ConfigField) -> dict[str, Any]:
    tp = f.type
    args = [a for a in get_args(tp) if a is not type(None)]
    if args and get_origin(tp) is not tuple:  # Optional[X]
        tp = args[0]
    shown = DEFAULT_STEPS if f.path == "steps" else f.default  # ailp train's own short default
    default = f" (default {shown})" if shown not in (None, "") else ""
    kw: dict[str, Any] = {"dest": f.path.replace(".", "__"), "default": None, "help": f.help + default,
                          "metavar": f.path.rpartition(".")[2].upper()}  # fmt: skip
    if f.path == "method":
        from backend.learner.algorithms import ALGORITHMS

        kw["help"] += "; " + "; ".join(f"{m.value}: {cls.info.label}" for m, cls in ALGORITHMS.items())
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        kw["choices"] = [m.value for m in tp]
        del kw["metavar"]
    elif tp is bool:
        kw["action"] = argparse.BooleanOptionalAction
        del kw["metavar"]
    elif get_origin(tp) is tuple:
        item_bounds = f.field.metadata.get("item_bounds")
        kw["nargs"] = len(item_bounds) if item_bounds else "+"
        kw["type"] = _config_type(get_args(tp)[0], None if item_bounds else f.field.metadata.get("bounds"))
        kw["metavar"] = "N"
    elif tp in (int, float):
        kw["type"] = _config_type(tp, f.field.metadata.get("bounds"))
    return kw


def add_config_flags(parser: argparse.ArgumentParser) -> None:
    """A flag for every RunConfig field, from the field itself (type, choices, range, docstring):
    the common ones by short name (``--alpha``), the rest by path (``--pebble.ensemble-size``)."""
    groups: dict[str | None, Any] = {}
    for f in leaf_fields(RunConfig):
        key = None if f.short else f.section
        if key not in groups:
            title = "run settings" if key is None else f"{key} settings"
            groups[key] = parser.add_argument_group(title)
        groups[key].add_argument(f.flag, **_flag_kwargs(f))


def _overrides(args: argparse.Namespace) -> dict[str, Any]:
    """CLI flags as a nested RunConfig dict; only flags that were given."""
    out: dict[str, Any] = {}
    for f in leaf_fields(RunConfig):
        value = getattr(args, f.path.replace(".", "__"), None)
        if value is None:
            continue
        table = out
        *sections, leaf = f.path.split(".")
        for sec in sections:
            table = table.setdefault(sec, {})
        table[leaf] = value
    return out


def _run_config(args: argparse.Namespace) -> RunConfig:
    data: dict[str, Any] = {"steps": DEFAULT_STEPS}
    if args.config:
        data = merge_config(data, load_config_file(Path(args.config)))
    data = merge_config(data, _overrides(args))
    return from_dict(RunConfig, data)


def _progress_printer(total: int, quiet: bool) -> Any:
    if quiet or (not sys.stderr.isatty() and os.environ.get("AILP_PROGRESS") != "1"):
        return None, None
    from tqdm import tqdm

    bar = tqdm(total=total, unit="step", dynamic_ncols=True, desc="pretrain")

    def update(p: Any) -> None:
        bar.set_description(p.phase)
        bar.n = min(p.learning_steps, total)
        succ = "-" if p.last_success is None else f"{p.last_success:.2f}"
        bar.set_postfix_str(f"{p.steps_per_second:.0f} env steps/s | success {succ} | labels {p.labels}")
        bar.refresh()

    return bar, update


class _PretrainProgress:
    """Progress of one seed's pre-training on stderr, with the time left: a tqdm bar on a
    terminal, a line every 30 s in a log (where a bar's carriage returns would pile up)."""

    def __init__(self, seed: int, total: int, quiet: bool) -> None:
        import time

        self.seed, self.total, self.quiet = seed, total, quiet
        self.start, self.last = time.monotonic(), -float("inf")
        self.bar = None
        if not quiet and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="step", dynamic_ncols=True, desc=f"seed {seed}", smoothing=0.05)

    def update(self, p: Any) -> None:
        import time

        done = min(p.env_steps, self.total)
        if self.bar is not None:
            self.bar.update(done - self.bar.n)
            self.bar.set_postfix_str(p.phase)
            return
        now = time.monotonic()
        if self.quiet or now - self.last < 30:
            return
        self.last = now
        rate = p.steps_per_second
        left = f"about {(self.total - done) / rate / 60:.0f} min left" if rate > 0 else "estimating the time left"
        print(f"pretrain seed {self.seed}: {done:,} / {self.total:,} steps ({p.phase}), {rate:.1f} steps/s, "
              f"{left}, {(now - self.start) / 60:.1f} min so far", file=sys.stderr, flush=True)  # fmt: skip

    def close(self, finished: bool) -> None:
        import time

        if self.bar is not None:
            if finished:
                self.bar.update(self.total - self.bar.n)
            self.bar.close()
        elif not self.quiet:
            minutes = (time.monotonic() - self.start) / 60
            what = "done" if finished else "stopped"
            print(f"pretrain seed {self.seed}: {what} in {minutes:.1f} min", file=sys.stderr, flush=True)


def _fresh_run_dir(base: Path) -> Path:
    """``base``, or ``base-2``, ``base-3``... : never an existing run (so `make run` can repeat)."""
    candidate, n = base, 1
    while candidate.exists():
        n += 1
        candidate = base.with_name(f"{base.name}-{n}")
    return candidate


def cmd_train(args: argparse.Namespace) -> int:
    from backend.compose import build_trainer, check_config, check_init_from, resume_trainer

    if args.resume:
        if not args.out:
            raise ConfigError("--resume needs --out RUN_DIR")
        trainer = resume_trainer(Path(args.out), steps=args.steps)
    else:
        cfg = check_config(_run_config(args))
        check_init_from(cfg.init_from, cfg.task)
        if args.out:
            out = Path(args.out)
            if (out / "checkpoint.pt").exists():
                raise ConfigError(f"--out: {out} already holds a run; pass --resume to continue it")
        else:
            out = _fresh_run_dir(Path("runs") / f"{cfg.task}-{cfg.method.value}-s{cfg.seed}")
        trainer = build_trainer(cfg, out)
        args.out = str(out)
    bar, update = _progress_printer(trainer.cfg.steps, args.quiet)
    try:
        final = trainer.train(update)
    finally:
        if bar is not None:
            bar.close()
    summary = {k: v for k, v in final.items() if k.startswith(("eval/", "feedback/")) or k in ("step", "env_steps")}
    print(json.dumps({"run_dir": args.out, **summary}))
    return 0


def cmd_pretrain(args: argparse.Namespace) -> int:
    """Pre-train each seed into the cache the service's workers read, as they would (their
    threads, device and DATA_DIR, unless flags name others), so that runs created later start
    learning at once."""
    import time
    from dataclasses import replace

    from backend.learner.algorithms import pretrain_length, shares_pretraining
    from backend.learner.config import to_dict
    from backend.service_cli import _settings
    from backend.settings import MACHINE_FIELDS, run_config_for_worker
    from backend.warm_start import cache_ready, parse_seeds, warm

    cfg = _run_config(args)
    if not shares_pretraining(cfg):
        raise ConfigError(f"method: {cfg.method.value} does not pre-train on state entropy; nothing to warm")
    seeds = parse_seeds(args.seeds) if args.seeds is not None else [cfg.seed]
    settings = _settings(args)
    # --data-dir, --threads and --device, where given, win over the worker's settings (DATA_DIR,
    # WORKER_THREADS, WORKER_DEVICE): a cache warmed elsewhere, or at a fixed thread count.
    given = {k: v for k, v in _overrides(args).items() if k in MACHINE_FIELDS}
    cfg = replace(run_config_for_worker(to_dict(cfg), settings), **given)
    if settings.worker_threads == 0 and "threads" not in given:  # as a worker would: from the load
        from backend.machine import OtherLoad, choose_threads

        load = OtherLoad()
        time.sleep(1.0)
        cfg = replace(cfg, threads=choose_threads(load.cores_busy(), 1))
    for seed in seeds:
        one = replace(cfg, seed=seed)
        if cache_ready(one):
            print(json.dumps({"task": one.task, "seed": seed, "cache": "ready"}))
            continue
        t0 = time.perf_counter()
        shown = _PretrainProgress(seed, pretrain_length(one), args.quiet)
        path = None
        try:
            path = warm(one, on_progress=shown.update)
        finally:
            shown.close(path is not None)
        print(json.dumps({"task": one.task, "seed": seed, "cache": "warmed", "path": str(path),
                          "seconds": round(time.perf_counter() - t0, 1)}), flush=True)  # fmt: skip
    return 0


def cmd_eval(args: argparse.Namespace) -> int:
    if args.policy is not None:
        from backend.policy_cli import eval_policy_file

        return eval_policy_file(args)
    if args.run_dir is None:
        raise ConfigError("RUN_DIR: give a run folder, or --policy FILE")
    import torch

    from backend.compose import config_of_run
    from backend.demos import expert_mean_return
    from backend.envs import make_env
    from backend.learner.checkpoint import load_checkpoint
    from backend.learner.evaluation import evaluate
    from backend.learner.sac import SAC

    run_dir = Path(args.run_dir)
    cfg = config_of_run(run_dir)
    state = load_checkpoint(run_dir)
    env = make_env(cfg.task, args.seed)
    sac = SAC(env.obs_dim, env.act_dim, cfg.sac, torch.device(cfg.device), seed=args.seed)
    sac.load_state_dict(state["trainer"]["sac"])
    metrics, _ = evaluate(env, lambda o: sac.act(o, deterministic=True), args.episodes, expert_mean_return(cfg.task))
    env.close()
    print(json.dumps({"run_dir": str(run_dir), "env_steps": state["trainer"]["env_steps"], **metrics}))
    return 0


def cmd_demos(args: argparse.Namespace) -> int:
    import numpy as np

    from backend.demos import DemoError, expert_mean_return, generate_demos
    from backend.envs import validate_task
    from backend.learner.trajectory import save_trajectories

    try:
        task = validate_task(args.task)
        demos = generate_demos(task, DemoKind(args.kind), args.n, args.seed)
    except DemoError as exc:
        raise ConfigError(f"--task: {exc}") from None
    except ValueError as exc:
        raise ConfigError(f"--task: {exc}") from None
    meta: dict[str, str | float] = {"task": task, "kind": args.kind}
    ret = expert_mean_return(task)
    if ret is not None:
        meta["expert_mean_return"] = ret
    save_trajectories(Path(args.out), demos, meta)
    rets = [d.true_return for d in demos]
    print(
        json.dumps(
            {
                "out": args.out,
                "n": len(demos),
                "mean_return": float(np.mean(rets)),
                "success": float(np.mean([d.success for d in demos])),
            }
        )
    )
    return 0


def _flag_of_field(name: str) -> str | None:
    if name == "demo-file":
        return "--demo-file"
    return next((f.flag for f in leaf_fields(RunConfig) if f.path == name), None)


def _as_option(message: str) -> str:
    """'field: problem' -> '--flag: problem' (or 'config field X: problem' without a flag)."""
    if message.startswith("--") or ": " not in message:
        return message
    field_name, problem = message.split(": ", 1)
    if field_name.isupper():  # a positional argument's metavar: GRID, RUN_DIR, DIR
        return message
    flag = _flag_of_field(field_name)
    if flag is None:
        return f"config field {field_name}: {problem}"
    # Both names where they differ: the value may have come from --config's file.
    if flag == "--" + field_name.replace("_", "-") and "." not in field_name:
        return f"{flag}: {problem}"
    return f"{flag} ({field_name}): {problem}"


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    args = build_parser().parse_args(argv)
    from backend.grid.cli import cmd_grid
    from backend.policy_cli import cmd_export
    from backend.service_cli import HANDLERS
    from teacher_ui.cli import cmd_teleop

    handlers = {"train": cmd_train, "eval": cmd_eval, "export": cmd_export, "demos": cmd_demos, "grid": cmd_grid,
                "teleop": cmd_teleop, "pretrain": cmd_pretrain}  # fmt: skip
    handlers.update(HANDLERS)
    try:
        return handlers[args.command](args)
    except ConfigError as exc:
        print(f"ailp: error: {_as_option(str(exc))}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("ailp: interrupted; the last checkpoint is kept", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())

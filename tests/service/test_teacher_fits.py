"""Three simulated teachers with known beta, epsilon and position bias teach a run over HTTP with
``ailp oracle``, each as its own process against a real ``ailp serve``; the Teachers card's fit
of each recovers their settings within its intervals."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path
from typing import Any

import httpx
import numpy as np
from sqlalchemy import select

from storage.artifacts import ArtifactStore
from storage.db import make_engine, make_sessionmaker, transaction
from storage.models import QueryItem, QueryRecord, Run
from tests import factories as f
from tests.frontend.service import FRONTEND, ROOT
from tests.processes import free_port, wait_healthy
from tests.test_service_cli import AILP, _env

OUT = ROOT / "test-output" / "teachers-card"
ANSWERS = 160
TEACHERS: list[tuple[str, list[str], dict[str, float | None]]] = [
    # name, ailp oracle's flags, the true values (None: infinite beta)
    ("stochastic", ["--teacher", "stochastic", "--beta", "0.05"], {"beta": 0.05, "epsilon": 0.0, "position_bias": 0.0}),
    ("left-leaning", ["--teacher", "mistake", "--beta", "0.05", "--position-bias", "1.2"],
     {"beta": 0.05, "epsilon": 0.1, "position_bias": 1.2}),
    ("careless oracle", ["--teacher", "oracle", "--epsilon", "0.2"],
     {"beta": None, "epsilon": 0.2, "position_bias": 0.0}),
]  # fmt: skip


def _pairs(factory: Any, artifacts: ArtifactStore, run_id: int, clip: Path, n: int) -> None:
    """n ready pairs among 24 rendered point-reach clips whose true returns are set uniformly in
    [0, 200], so that the margins span what beta = 0.05 tells apart and what it does not."""
    rng = np.random.default_rng(11)
    with transaction(factory) as s:
        run = s.get(Run, run_id)
        assert run is not None
        trajs = [f.trajectory(s, artifacts, run, seed, clip) for seed in range(24)]
        for t in trajs:
            t.true_return = float(rng.uniform(0.0, 200.0))
        for k in range(n):
            a, b = rng.choice(len(trajs), size=2, replace=False)
            gold = abs(trajs[a].true_return - trajs[b].true_return) >= 100  # as a learner picks them
            s.add(QueryRecord(run_id=run_id, learner_qid=k, ready=True, gold=gold,
                              items=[QueryItem(position=0, trajectory_id=trajs[a].id),
                                     QueryItem(position=1, trajectory_id=trajs[b].id)]))  # fmt: skip


def _teachers_card(base: str, token: str, run_id: int) -> dict[str, Any]:
    """What the dashboard's Teachers card shows, read by frontend/e2e/teachers.mjs in Chromium."""
    if OUT.exists():
        shutil.rmtree(OUT)
    env = {**os.environ, "BASE_URL": base, "ADMIN_TOKEN": token, "OUT_DIR": str(OUT), "RUN_ID": str(run_id)}
    run = subprocess.run(["node", "e2e/teachers.mjs"], cwd=FRONTEND, env=env, capture_output=True, text=True,
                         timeout=300)  # fmt: skip
    assert run.returncode == 0, run.stdout + run.stderr
    result: dict[str, Any] = json.loads((OUT / "result.json").read_text())
    return result


def test_the_teachers_card_fits_each_simulated_teacher_taught_over_http(tmp_path: Path, point_clip: Path) -> None:
    port = free_port()
    env = _env(tmp_path, PORT=str(port), WORKERS="0")
    base = f"http://127.0.0.1:{port}"
    proc = subprocess.Popen([*AILP, "serve"], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert proc.stdout is not None
        token = proc.stdout.readline().rsplit(" ", 1)[1].strip()
        wait_healthy(base)
        admin = httpx.Client(base_url=base, headers={"Authorization": f"Bearer {token}"}, timeout=30)
        run_id = admin.post("/api/runs", json={"task": "point-reach", "steps": 1000}).json()["id"]
        engine = make_engine(env["DATABASE_URL"])
        factory = make_sessionmaker(engine)
        _pairs(factory, ArtifactStore(tmp_path / "art"), run_id, point_clip, ANSWERS * len(TEACHERS))
        users = {}
        for seed, (name, flags, _) in enumerate(TEACHERS):
            invite = admin.post(f"/api/runs/{run_id}/invites", json={"name": name, "role": "oracle"}).json()
            users[name] = invite["user_id"]
            out = subprocess.run(
                [*AILP, "oracle", "--api", base, "--token", invite["token"], "--run", str(run_id),
                 "--max-labels", str(ANSWERS), "--seed", str(seed), *flags],
                env=env, capture_output=True, text=True, timeout=300,
            )  # fmt: skip
            assert out.returncode == 0, out.stderr
            assert f'"answered": {ANSWERS}' in out.stdout
        with factory() as s:  # every pair answered once, so each teacher saw its own 160
            assert len(s.scalars(select(QueryRecord.id).where(QueryRecord.status == "answered")).all()) == 480
        engine.dispose()
        cards = {i["name"]: i for i in admin.get(f"/api/runs/{run_id}/invites").json()}
        report = admin.get(f"/api/runs/{run_id}/teachers/report").json()
        shown = _teachers_card(base, token, run_id)
        teacher = httpx.get(f"{base}/api/runs/{run_id}/invites", headers={"Authorization": "Bearer nope"})
        assert teacher.status_code == 401
    finally:
        proc.terminate()
        proc.wait(60)
    for name, _, truth in TEACHERS:
        fit = cards[name]["fit"]
        assert fit["answers"] == fit["strict"] == ANSWERS and cards[name]["user_id"] == users[name]
        beta = fit["beta"]
        if truth["beta"] is None:  # an oracle that errs: beta without an upper end
            assert beta["high"] is None, (name, beta)
        else:
            assert beta["low"] <= truth["beta"] <= beta["high"], (name, beta)
        for key in ("epsilon", "position_bias"):
            e = fit[key]
            low = -np.inf if e["low"] is None else e["low"]
            high = np.inf if e["high"] is None else e["high"]
            assert low <= truth[key] <= high, (name, key, e)  # type: ignore[operator]
        assert fit["epsilon"]["high"] < 0.4, (name, fit["epsilon"])  # bounded, not the whole range
    assert cards["left-leaning"]["fit"]["position_bias"]["low"] > 0  # its bias is seen, not only allowed
    assert cards["careless oracle"]["fit"]["closest_preset"] == "mistake"  # B-Pref's teacher that errs
    # The gold queries among them are scored: the careless oracle errs on a fifth whatever the margin.
    gold = {name: cards[name]["gold"] for name, _, _ in TEACHERS}
    assert all(g["answered"] > 10 for g in gold.values()), gold
    assert gold["careless oracle"]["accuracy"]["value"] < gold["stochastic"]["accuracy"]["value"]
    assert gold["careless oracle"]["accuracy"]["low"] <= 0.8 <= gold["careless oracle"]["accuracy"]["high"]

    # The card in the browser shows the same fits, on a desktop and on a phone.
    for size, layout in shown["layouts"].items():
        assert layout["fits"], size
        rows = {r["name"]: r for r in layout["rows"]}
        assert set(rows) == {name for name, _, _ in TEACHERS}
        for name, _, _ in TEACHERS:
            fit = cards[name]["fit"]
            assert rows[name]["agreement"].startswith(f"{round(fit['agreement']['value'] * 100)}% [")
            assert rows[name]["model"].startswith("β ") and " · ε " in rows[name]["model"], rows[name]
            assert f"over {ANSWERS} answered pairs" in rows[name]["detail"]
            assert rows[name]["gold"].endswith(f" of {cards[name]['gold']['answered']}"), rows[name]
            assert rows[name]["used"] == str(cards[name]["labels_used"])
        assert rows["careless oracle"]["model"].split(" · ")[0].endswith(", ∞]")  # beta without an upper end
        assert "(favours left)" in rows["left-leaning"]["model"]
    # The report is the card's rows with the run around them, the same file the browser saves.
    assert report["teachers"] == list(cards.values()) and report["feedback_kind"] == "preference"
    assert shown["report"]["name"] == f"run-{run_id}-teachers.json"
    assert {k: v for k, v in shown["report"]["body"].items() if k != "generated_at"} == {
        k: v for k, v in report.items() if k != "generated_at"
    }
    bad = [v for found in shown["axe"].values() for v in found if v["impact"] in ("critical", "serious")]
    assert set(shown["axe"]) == {"teachers-1280", "teachers-390"} and not bad, bad
    assert cards["stochastic"]["fit"]["agreement"]["value"] > cards["careless oracle"]["fit"]["agreement"]["value"]

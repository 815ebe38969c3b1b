"""The browser UI in a real Chromium against the real service and worker; unit tests of the UI
logic run with vitest. Screenshots and timings are written under test-output/browser/."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import httpx
from sqlalchemy import create_engine, select

from storage.models import LabelRecord
from tests import factories as f
from tests.frontend.service import FRONTEND, ROOT, run_script, running_service

OUT = ROOT / "test-output" / "browser"
CONFIG = {
    "checkpoint_interval": 500,
    "sac": {"hidden_sizes": [32, 32], "batch_size": 32},
    "ldre": {"hidden_sizes": [16, 16], "batch_size": 32},
    "pretrain": {"random_steps": 200, "entropy_steps": 100},
    "eval": {"interval": 400, "episodes": 2},
}


def expected_form() -> dict[str, list[str]]:
    """Per method, the settings the create form must show: the common ones that apply to it and
    its own sections' (from the registry and RunConfig, as GET /api/methods serves them)."""
    from backend.learner.algorithms import ALGORITHMS
    from backend.learner.config import RunConfig
    from backend.learner.config_schema import leaf_fields
    from backend.service.schemas import TOP_LEVEL_OF

    fields = leaf_fields(RunConfig)
    own = {sec for cls in ALGORITHMS.values() for sec in cls.info.sections}
    out = {}
    for m, cls in ALGORITHMS.items():
        secs = cls.info.sections
        common = [TOP_LEVEL_OF[f.path] for f in fields if f.path in TOP_LEVEL_OF and f.path not in ("task", "method")
                  and (f.section is None or f.section not in own or f.section in secs)]  # fmt: skip
        mine = [f.path for f in fields if f.section in secs and f.path not in TOP_LEVEL_OF]
        out[m.value] = sorted(common + mine)
    return out


def test_ui_logic_unit_tests() -> None:
    r = subprocess.run(["npx", "vitest", "run"], cwd=FRONTEND, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "passed" in r.stdout


def test_teach_a_run_in_the_browser(tmp_path: Path) -> None:
    with running_service(tmp_path, CONFIG, warm_seeds="3") as service:
        base = service.base
        assert httpx.get(base).status_code == 200 and "AILP Teach" in httpx.get(base).text  # the UI is served
        icon = httpx.get(f"{base}/favicon.ico")
        assert icon.status_code == 200 and icon.headers["content-type"].startswith("image/")
        result = run_script(service, "teach.mjs", OUT, CONFIG)
        offered = {m: sorted(keys) for m, keys in result["form"].items()}
        assert offered == expected_form(), "the create form offers the registry's methods and settings"
        # Why this pair: the learner's reward per frame under each clip, its guess, its reason.
        strips = result["strips"]
        assert len(strips) == 2 and all(s["drawn"] for s in strips), strips
        assert re.fullmatch(r"P\(better\) [01]\.\d\d · (entropy [\d.]+|uniform)", strips[0]["caption"]), strips
        assert re.fullmatch(r"P\(better\) [01]\.\d\d", strips[1]["caption"]), strips
        assert result["page_total"] == "4" and result["dashboard_labels"] == "4"
        # The charts (uPlot): two axes, and the value under the cursor in the legend.
        assert result["chart_axes"] == 2 and re.fullmatch(r"[\d.]+", result["hover_value"]), result["hover_value"]
        assert result["dashboard_demos"] == "1 (1 at start, 0 uploaded)"  # what feedback/demonstrations says
        assert result["total_after_reload"] == "4"  # the server's count, not the page's
        # Every page shows where the run stands: phase, steps done of planned (and time left).
        assert re.fullmatch(r"(pre-training|learning) [\d,]+ / [\d,]+ steps.*", result["progress_note"])
        assert re.fullmatch(
            r"learning [\d,]+ / 100,000 steps( · about .+ left| · estimating the time left)?",
            result["dashboard_progress"],
        )
        # Time to the first pair of a new run with a warm cache (the goal: under 30 s).
        assert result["seed"] == 3 and result["first_pair_seconds"] < 30, result["first_pair_seconds"]
        assert re.fullmatch(r"\d+ of \d+", result["round_text"]), result["round_text"]
        assert "point-reach" in result["label_task"] and result["label_phase"]
        # Named at creation, confirmed, and its teachers told what "better" means.
        assert result["created"].startswith(f'Created run #{result["run_id"]} "browser run" (seed 3)')
        assert "green ring" in result["instructions_placeholder"]  # the task's own sentence, by default
        assert result["label_goal"] == "Better is the dot reaching the ring in a straight line."
        assert result["label_title"].startswith("browser run:")
        # The keyboard cannot misfire: Enter after a click answers nothing; a shortcut acts
        # whatever control has focus, and the control does not take the key.
        assert result["saved"] == "Saved: Left better" and result["saved_undo"]
        assert result["answered_after_enter"] == 1
        assert result["traps"]["speed"] == {"value": "1.5", "answered": 2}
        assert result["traps"]["scrubber"] == {"answered": 3}
        loop = result["traps"]["loop"]
        # Space with nothing focused plays or pauses; on the focused checkbox it is the checkbox's.
        assert (
            loop["afterSpace"]["loop"] == loop["before"]["loop"]
            and loop["afterSpace"]["play"] != loop["before"]["play"]
        )
        assert loop["focusedSpace"]["loop"] != loop["afterSpace"]["loop"]
        assert loop["focusedSpace"]["play"] == loop["afterSpace"]["play"] and loop["answered"] == 3
        # Every control by keyboard alone; Tab never lands on an answer button.
        kb = result["keyboard"]
        assert not [x for x in kb["order"] if str(x).startswith("ans-")], kb["order"]
        assert kb["play_after_enter"] != kb["play_before"] and kb["play_after_space"] == kb["play_before"], kb
        assert (kb["speed_after_space"], kb["speed_after_enter"]) == ("2", "1")
        assert kb["loop_toggled"] and kb["shortcuts_toggled"] and kb["undo_by_enter"]
        assert kb["answered_with_undo_focused"] == 6
        assert result["keyboard_nav"] == {"runs": "#/runs", "label": "#/label", "signed_out": "#/login"}
        # The route race: the late runs page never draws over the label page; once left, the
        # label page answers no key and holds no pair.
        race = result["race"]
        assert not race["runs_page_drawn"] and race["label_page_shown"], race
        assert race["labels_after"] == race["labels_before"] and race["held_on_label"] >= 1, race
        assert race["held_after_leaving"] == 0, race
        assert race["label_title"].startswith("browser run:") and "point-reach" in race["label_task"], race
        # A run the teacher cannot see: a message, and no polling.
        for name, seen in result["refused"].items():
            assert "not been invited" in seen["text"] and seen["requests_in_3s"] == 0, (name, seen)
        assert not result["nav_on_sign_in"]
        # Every size fits its width; on a phone, both clips and the answers are in view at once.
        for size, seen in result["layout"].items():
            assert seen == {"label_fits": True, "dashboard_fits": True, "out_of_view": [], "runs_fit": True,
                            "runs_out_of_view": []}, (size, seen)  # fmt: skip
        # An admin invites a teacher from the run's page, copies the token, and revokes it.
        revoked = "ana's invitation is revoked: their token is refused from now on."
        kept = result["invite"].pop("kept")
        assert result["invite"] == {"copied": True, "before": 200, "listed": 1, "after": 401, "note": revoked}
        assert kept == {"listed": 1, "status": "revoked", "labels": "0"}  # still listed, with its record
        # axe-core on every page: no critical or serious violation.
        assert set(result["axe"]) >= {"sign-in", "runs", "label", "dashboard", "refused-label", "refused-dashboard"}
        bad = {
            page: [v for v in found if v["impact"] in ("critical", "serious")] for page, found in result["axe"].items()
        }
        assert not any(bad.values()), bad
        assert result["evaluation_clip"], "the dashboard shows the latest evaluation clip"
        # "Download policy" saved a TorchScript file that plain torch loads and runs.
        policy = result["policy"]
        assert policy["name"] == f"run-{result['run_id']}-point-reach-latest-policy.pt", policy
        assert policy["bytes"] > 1000, policy
        assert policy["note"].startswith("Saved ") and "torch.jit.load" in policy["note"]
        assert re.fullmatch(r"Download best policy \(success \d+ % at [\d,]+ learning steps\)", policy["best"]), policy
        loaded = subprocess.run([sys.executable, "-I", "-c", "import sys, torch; p = torch.jit.load(sys.argv[1]); "
                                 "print(p(torch.zeros(p.obs_dim)).tolist())", str(OUT / "policy.pt")],
                                capture_output=True, text=True, timeout=120)  # fmt: skip
        assert loaded.returncode == 0 and len(json.loads(loaded.stdout)) == 2, loaded.stderr
        assert (OUT / "label.png").stat().st_size > 10_000 and (OUT / "dashboard.png").stat().st_size > 10_000
        assert result["csp_violations"] == [] and result["external_requests"] == []  # works under its CSP, offline
        assert result["status_after_pause"] in ("pausing", "paused") and result["resume_offered"]
        assert result["docs_operations"] >= 20  # Swagger UI rendered the API's operations
        # "Record a demonstration" started a viewer on this machine and the UI opened it.
        assert result["teleop_url"].startswith("http://127.0.0.1:") and "ailp teleop" in result["teleop_note"]
        assert result["demo_list"] == "No demonstrations uploaded yet."  # the run's only demo was generated
        # In the database: four labels standing, the undone one kept as retracted.
        engine = create_engine(service.db_url)
        with engine.connect() as c:
            rows = c.execute(
                select(LabelRecord.response, LabelRecord.retracted_at, LabelRecord.time_taken_ms)
                .where(LabelRecord.run_id == result["run_id"])
                .order_by(LabelRecord.id)
            ).all()
        engine.dispose()
        assert [(r[0], r[1] is not None) for r in rows] == [
            (f.FIRST, False),
            (f.SECOND, False),
            (f.EQUAL, False),
            (f.CANT_TELL, True),
            (f.FIRST, True),  # undone with the Undo button, by keyboard
            (f.FIRST, False),
        ]
        assert all(r[2] is not None and r[2] >= 0 for r in rows)
        timings = {"answer_to_next_playable_ms": result["ready_ms"], "evaluation_clip": result["evaluation_clip"],
                   "create_to_first_playable_pair_s": result["first_pair_seconds"]}  # fmt: skip
        (OUT / "timings.json").write_text(json.dumps(timings, indent=2) + "\n")

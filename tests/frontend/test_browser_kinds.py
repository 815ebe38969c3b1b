"""Queries of k clips in a real Chromium against the real service and worker: rank 3 clips and
rate 3 clips by keyboard, rank 4 on a phone by tapping; each answer is stored exactly as given.
Screenshots go to test-output/browser-kinds/."""

from __future__ import annotations

from pathlib import Path

from sqlalchemy import create_engine, select

from storage.models import LabelRecord
from tests import factories as f
from tests.frontend.service import ROOT, run_script, running_service
from tests.frontend.test_browser import CONFIG

OUT = ROOT / "test-output" / "browser-kinds"


def test_rank_and_rate_by_keyboard_and_on_a_phone(tmp_path: Path) -> None:
    with running_service(tmp_path, CONFIG, warm_seeds="3,4,5", workers=3) as service:
        result = run_script(service, "kinds.mjs", OUT, CONFIG)
        engine = create_engine(service.db_url)
        with engine.connect() as c:
            rows = c.execute(
                select(
                    LabelRecord.run_id, LabelRecord.query_id, LabelRecord.response, LabelRecord.retracted_at
                ).order_by(LabelRecord.id)
            ).all()
        engine.dispose()
    stored = {
        name: [(r.query_id, r.response, r.retracted_at is not None) for r in rows if r.run_id == run["id"]]
        for name, run in result["runs"].items()
    }
    rank, rate, phone = (result["runs"][n]["answered"] for n in ("rank three", "rate three", "rank four"))

    # Ranking: each key placed the next clip, Backspace took the last one back, = tied.
    assert result["rank_title"].startswith("rank three: order the attempts")
    assert result["rank_shortcuts"][:2] == ["1–3", "="] and "Backspace" in result["rank_shortcuts"]
    assert result["rank_badges_two"] == ["2", None, "1"] and result["rank_draft"].startswith("Ranking 3 > 1")
    assert result["rank_badges_back"] == [None, None, "1"]
    assert result["rank_badges_tied"] == ["=1", None, "=1"]
    assert result["rank_answered_before_last"] == 0  # Enter and the unfinished ranking sent nothing
    assert result["rank_saved"] == "Saved: ranking 3 = 1 > 2"
    assert stored["rank three"] == [
        (rank[0], {"kind": "ranking", "order": [[2, 0], [1]]}, False),
        (rank[1], {"kind": "ranking", "order": [[0], [1], [2]]}, False),
    ]

    # Rating: the number keys score the selected clip; the selection moves on, and with Tab.
    assert result["rate_title"].startswith("rate three: score each attempt")
    assert result["rate_selected_first"] == "box-0"
    assert result["rate_badges_partial"] == ["4 · nearly", None, None]
    assert result["rate_selected_after_back"] == "box-2" and result["rate_selected_last"] == "box-1"
    assert result["rate_saved"] == "Saved: scores 4, 5, 1"
    assert not [t for t in result["rate_tab_order"] if str(t).startswith(("ans-", "score-", "pick-"))]
    assert result["rate_focus_after_tab"] == "scores-1" and result["rate_selected_after_tab"] == "box-1"
    assert result["rate_focus_follows"] == "scores-2"  # scoring moved the selection, and focus with it
    assert stored["rate three"] == [
        (rate[0], {"kind": "rating", "scores": [4, 5, 1]}, False),
        (rate[1], {"kind": "rating", "scores": [1, 3, 4]}, False),
    ]

    # A phone: 4 clips as 2 x 2, every clip and answer in view; tapped in order, undone, can't tell.
    assert result["phone"] == {"fits": True, "out_of_view": [], "columns": 2}, result["phone"]
    assert result["phone_badges_after_undo"] == [None, None, None, None]
    assert phone[0] == phone[1]
    assert stored["rank four"] == [
        (phone[0], {"kind": "ranking", "order": [[3], [2], [1], [0]]}, True),
        (phone[1], f.CANT_TELL, False),
    ]

    bad = {p: [v for v in found if v["impact"] in ("critical", "serious")] for p, found in result["axe"].items()}
    assert set(bad) == {"ranking", "rating", "phone-ranking"} and not any(bad.values()), bad
    assert (OUT / "phone-4-clips.png").stat().st_size > 10_000

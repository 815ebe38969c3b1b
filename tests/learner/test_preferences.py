import pytest
import torch

from backend.learner.config import PrefLoss
from backend.learner.feedback import CantTell, Choice, PreferenceResponse, RankingResponse
from backend.learner.preferences import PreferenceBuffer, TakenAnswer, preference_loss

FIRST, SECOND, EQUAL = 1.0, 0.0, 0.5

M = 0.1


def _loss(r1: float, r2: float, label: float, kind: PrefLoss = PrefLoss.HINGE) -> float:
    return preference_loss(torch.tensor([r1]), torch.tensor([r2]), [label], kind, M).item()


def test_hinge_zero_when_preference_holds_and_positive_when_violated() -> None:
    assert _loss(1.0, 0.0, FIRST) == 0.0
    assert _loss(0.0, 1.0, SECOND) == 0.0
    assert _loss(0.0, 1.0, FIRST) == pytest.approx(1.0 + M)
    assert _loss(1.0, 0.0, SECOND) == pytest.approx(1.0 + M)
    # Within the margin the hinge is still active.
    assert _loss(0.05, 0.0, FIRST) == pytest.approx(M - 0.05)


def test_equal_pulls_returns_together_beyond_margin() -> None:
    assert _loss(0.3, 0.25, EQUAL) == 0.0
    assert _loss(1.0, 0.0, EQUAL) == pytest.approx(1.0 - M)
    assert _loss(0.0, 1.0, EQUAL) == pytest.approx(1.0 - M)
    # Bradley-Terry: target 1/2, minimal at equal returns.
    assert _loss(0.0, 0.0, EQUAL, PrefLoss.SIGMOID) < _loss(1.0, 0.0, EQUAL, PrefLoss.SIGMOID)


def test_cant_tell_never_enters_the_loss_nor_the_window() -> None:
    buf = PreferenceBuffer(max_preferences=3)
    for i in range(5):
        buf.add(TakenAnswer(i, (i, i + 1), PreferenceResponse(Choice.FIRST)))
        buf.add(TakenAnswer(100 + i, (i, i + 2), CantTell()))
    win = buf.window()
    assert [(c.first, c.second, c.target) for c in win] == [(2, 3, 1.0), (3, 4, 1.0), (4, 5, 1.0)]
    counts = buf.counts()
    assert counts["feedback/skip"] == 5 and counts["feedback/first"] == 5 and counts["feedback/in_window"] == 3
    assert counts["feedback/answers"] == counts["feedback/labels"] == 10 and counts["feedback/comparisons"] == 5


def test_the_window_holds_the_latest_answers_with_all_their_comparisons() -> None:
    """The paper's 300 most recent preferences are answers: a ranking of 4 keeps its 6
    comparisons (a window of 300 comparisons kept only the last 50 rankings, a few ratings)."""
    buf = PreferenceBuffer(max_preferences=2)
    for i in range(3):
        ids = tuple(range(10 * i, 10 * i + 4))
        buf.add(TakenAnswer(i, ids, RankingResponse(((0,), (1,), (2,), (3,)))))
        buf.add(TakenAnswer(100 + i, ids[:2], CantTell()))  # takes no place in the window
    win = buf.window()
    assert len(win) == 12 and {c.first // 10 for c in win} == {1, 2}  # the last two rankings, whole
    assert buf.counts()["feedback/in_window"] == 12 and buf.counts()["feedback/comparisons"] == 18
    again = PreferenceBuffer(max_preferences=2)
    again.load_state_dict(buf.state_dict())
    assert again.window() == win


def test_sigmoid_is_bradley_terry() -> None:
    got = _loss(0.7, 0.2, FIRST, PrefLoss.SIGMOID)
    assert got == pytest.approx(-torch.log(torch.sigmoid(torch.tensor(0.5))).item(), rel=1e-6)


def test_gradient_moves_phi_the_right_way() -> None:
    """R = mean(log pi - phi): a violated preference must lower phi on the preferred trajectory
    (raising its R) and raise phi on the other one."""
    phi1 = torch.zeros(5, requires_grad=True)
    phi2 = torch.zeros(5, requires_grad=True)
    log_pi1 = torch.full((5,), -1.0)
    log_pi2 = torch.full((5,), 1.0)
    r1 = (log_pi1 - phi1).mean().unsqueeze(0)
    r2 = (log_pi2 - phi2).mean().unsqueeze(0)
    loss = preference_loss(r1, r2, [FIRST], PrefLoss.HINGE, M)
    assert loss.item() > 0
    loss.backward()
    assert phi1.grad is not None and phi2.grad is not None
    # Gradient descent moves against the gradient.
    assert (phi1.grad > 0).all(), "phi on the preferred trajectory must go down"
    assert (phi2.grad < 0).all(), "phi on the other trajectory must go up"
    with torch.no_grad():
        phi1 -= 1.0 * phi1.grad
        phi2 -= 1.0 * phi2.grad
    r1b = (log_pi1 - phi1).mean().unsqueeze(0)
    r2b = (log_pi2 - phi2).mean().unsqueeze(0)
    assert preference_loss(r1b, r2b, [FIRST], PrefLoss.HINGE, M).item() < loss.item()


def test_batch_mixes_labels() -> None:
    r1 = torch.tensor([1.0, 0.0, 0.5])
    r2 = torch.tensor([0.0, 1.0, 0.5])
    loss = preference_loss(r1, r2, [FIRST, FIRST, EQUAL], PrefLoss.HINGE, M)
    assert loss.item() == pytest.approx((0.0 + 1.1 + 0.0) / 3)

"""The randomized campaign cases are keyed: a new channel model changes only the cases it wins (issue 26)."""
import hashlib
import json
from pathlib import Path

import pytest

from telecosim.orchestrator.campaign import cases
from telecosim.orchestrator.campaign.common import rnd
from telecosim.orchestrator.core import network

SEEDS = range(300)


def every_case():
    return [(c.over, c.info, c.label) for s in SEEDS for c in (cases.haptic_case(s), cases.robot_case(s))]


def loss_models(case):
    return {ch["loss"]["model"] for ch in case[0]["channels"].values()}


def add_kind(monkeypatch, name, weight):
    monkeypatch.setitem(network.LOSS_KINDS, name, network.LossKind(name, 90 + len(network.LOSS_KINDS)))
    monkeypatch.setitem(cases.LOSS_DRAW_WEIGHTS, name, weight)
    monkeypatch.setitem(cases.LOSS_PARAMETER_DRAWS, name, lambda rng: {"p": rnd(rng.uniform(0.0, 0.5))})


PINNED = Path(__file__).resolve().parents[1] / "fixtures" / "campaign_cases_pinned.json"
PINNED_MODELS = {"none", "bernoulli", "gilbert_elliott"}   # the loss models when the cases were pinned


def case_digest(case) -> str:
    return hashlib.sha256(json.dumps(case.over, sort_keys=True).encode()).hexdigest()[:16]


def test_the_cases_are_those_drawn_before_keyed_draws():
    """The first 100 haptic and robot cases, as drawn before the draws were keyed (pinned per case): each one that
    draws only the loss models of that time is unchanged, so a channel model added since leaves them alone."""
    pinned = json.loads(PINNED.read_text(encoding="utf-8"))["cases"]
    compared = 0
    for s in range(100):
        for kind, case in (("haptic", cases.haptic_case(s)), ("robot", cases.robot_case(s))):
            if loss_models((case.over,)) <= PINNED_MODELS:
                assert case_digest(case) == pinned[f"{kind}:{s}"], f"{kind} case {s} changed"
                compared += 1
    assert compared >= 150


def test_a_new_kind_changes_only_the_cases_that_draw_it(monkeypatch):
    before = every_case()
    add_kind(monkeypatch, "fake", 0.3)
    after = every_case()
    drawn = [a for a in after if "fake" in loss_models(a)]
    assert 0.15 < len(drawn) / len(after) < 0.55       # haptic: 0.3 / 1.3; robot: either of two links
    assert all(b == a for b, a in zip(before, after) if "fake" not in loss_models(a))

    add_kind(monkeypatch, "fake2", 0.2)                # a second one leaves the first one's cases alone
    again = every_case()
    assert all(a == b for a, b in zip(after, again) if "fake2" not in loss_models(b))
    assert any("fake2" in loss_models(b) for b in again)


@pytest.mark.parametrize("kind", sorted(network.LOSS_KINDS))
def test_every_kind_of_the_catalogue_is_drawn(kind):
    assert any(kind in loss_models(c) for c in every_case()[:200])

"""The held-out BC loss of each exploration round (`bc_heldout_loss`): the head's loss on the round's fresh
episodes before it trains on them, which measures generalisation and leaves training untouched."""

from __future__ import annotations

import json
import math

import numpy as np
import torch
from test_exploration import TINY, models, run_explore, state_episode  # noqa: F401  (models is a fixture)

from affordhub.exploration.learner import BehaviourCloning, use_action_head
from affordhub.policies.affordance import AffordanceConfig, AffordancePolicy


def trained_bc(probe_every_step: bool) -> tuple[BehaviourCloning, list[float]]:
    """BC of the keypoint_state head on 24 toy episodes, 160 updates; the held-out loss on 8 unseen episodes of
    the same kind after every 40 updates when `probe_every_step`."""
    torch.manual_seed(0)
    policy = AffordancePolicy(AffordanceConfig.from_preset("small", device="cpu", stage="action", **TINY))
    use_action_head(policy, "keypoint_state")
    bc = BehaviourCloning(policy, lr=3e-3, batch_size=32, relabel="final")
    rng = np.random.default_rng(2)
    for index in range(24):
        bc.add(state_episode(index, 6, rng))
    unseen = [state_episode(100 + i, 6, rng) for i in range(8)]
    generator, heldout = torch.Generator().manual_seed(0), []
    for round_index in range(4):
        if probe_every_step:
            heldout.append(bc.heldout_loss(unseen, torch.Generator().manual_seed(99 + round_index)))
        bc.update(40, generator)
    if probe_every_step:
        heldout.append(bc.heldout_loss(unseen, torch.Generator().manual_seed(99)))
    return bc, heldout


def test_the_heldout_loss_falls_as_bc_generalises_and_does_not_change_training():
    probed, heldout = trained_bc(True)
    plain, _ = trained_bc(False)
    assert heldout[-1] < 0.3 * heldout[0]
    for a, b in zip(probed.head.state_dict().values(), plain.head.state_dict().values()):
        assert torch.equal(a, b)
    assert math.isnan(probed.heldout_loss([], torch.Generator()))


def test_every_round_records_its_heldout_loss(models, tmp_path):  # noqa: F811
    run = tmp_path / "run"
    assert run_explore(run, "none", models, "--no-dataset", "--head", "keypoint_state") == 0
    history = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert len(history) > 1 and all(math.isfinite(row["bc_heldout_loss"]) for row in history)

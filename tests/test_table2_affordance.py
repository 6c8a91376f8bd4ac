"""`experiment table2` trains its affordance model by the budget's goal recipe (`affordhub.training.RECIPES`)."""

import json

import pytest

from affordhub.experiments.table2 import BUDGETS, Table2Options, run_table2
from affordhub.policies.affordance import AffordancePolicy
from affordhub.training import RECIPES


def test_the_full_budget_trains_exactly_the_cpu_recipe():
    full, cpu = BUDGETS["full"], RECIPES["cpu"]
    assert full.goal_recipe == "cpu"
    assert (full.sim_episodes, full.vqvae_steps, full.prior_steps) == (
        cpu.sim_episodes,
        cpu.vqvae_steps,
        cpu.prior_steps,
    )
    assert all(budget.goal_recipe in RECIPES for budget in BUDGETS.values())


def test_table2_trains_the_budgets_recipe_at_its_sizes(tmp_path, monkeypatch, capfd):
    import affordhub.exploration.loop as loop

    class Stop(Exception):
        pass

    def stop_at_exploration(*args, **kwargs):
        raise Stop

    monkeypatch.setattr(loop, "explore", stop_at_exploration)
    out = tmp_path / "t2"
    with pytest.raises(Stop):
        run_table2(out, Table2Options(budget="toy", methods="none", workers=1, no_progress=True))
    assert "%|" not in capfd.readouterr().err  # progress=False silences every stage's bar, the data's too
    toy = BUDGETS["toy"]
    stage = json.loads((out / "table2_state.json").read_text())["stages"]["affordance"]
    policy = AffordancePolicy.from_pretrained(stage["policy_dir"])
    assert policy.config.matching_preset() == toy.goal_recipe == "demo"  # the preset its recipe trains
    steps = {run["stage"]: run["steps"] for run in policy.training_metadata["training"]}
    assert steps == {"vqvae": toy.vqvae_steps, "prior": toy.prior_steps}
    assert stage["vqvae_metrics"] and stage["prior_metrics"]


@pytest.mark.parametrize("budget", ["small", "full"])
def test_every_goal_model_of_a_budget_trains_on_as_many_pairs(budget):
    sizes = BUDGETS[budget]
    recipe = RECIPES[sizes.goal_recipe]
    affordance_pairs = sizes.vqvae_steps * recipe.vqvae_batch_size + sizes.prior_steps * recipe.prior_batch_size
    assert sizes.baseline_steps * 16 == affordance_pairs  # stage_baseline trains at batch 16

"""`affordhub.goals`: one interface and one loader for every goal sampler (folder, offline HF cache, errors)."""

import json

import pytest
import torch

from affordhub.goals import GoalSampler, GoalSamplerError, load_goal_sampler
from affordhub.policies.affordance import AffordanceConfig, AffordancePolicy

TINY = dict(
    image_size=32,
    vq_hidden_channels=16,
    vq_res_channels=8,
    codebook_size=32,
    codebook_dim=8,
    prior_n_layer=2,
    prior_n_embd=32,
    prior_n_head=2,
    prior_ffn_dim=64,
)


def put_in_hf_cache(folder, cache, repo_id):
    """Copy a saved model folder into a Hugging Face cache layout as revision `main` of `repo_id`."""
    repo = cache / f"models--{repo_id.replace('/', '--')}"
    snapshot = repo / "snapshots" / ("a" * 40)
    snapshot.mkdir(parents=True)
    for file in folder.iterdir():
        (snapshot / file.name).write_bytes(file.read_bytes())
    (repo / "refs").mkdir()
    (repo / "refs" / "main").write_text("a" * 40)


@pytest.fixture(scope="module")
def affordance_dir(tmp_path_factory):
    torch.manual_seed(0)
    folder = tmp_path_factory.mktemp("affordance") / "policy"
    AffordancePolicy(AffordanceConfig.from_preset("small", device="cpu", stage="prior", **TINY)).save_pretrained(folder)
    return folder


def seeded(sampler, seed=3):
    images = torch.rand(2, 3, sampler.image_size, sampler.image_size, generator=torch.Generator().manual_seed(0))
    return sampler.sample_goals(images, num_samples=2, temperature=1.0, generator=torch.Generator().manual_seed(seed))


def test_affordance_policy_loads_as_a_goal_sampler_from_folder_and_offline_cache(affordance_dir, tmp_path, monkeypatch):
    from huggingface_hub import constants

    sampler = load_goal_sampler(affordance_dir)
    assert isinstance(sampler, GoalSampler) and isinstance(sampler, AffordancePolicy)
    goals = seeded(sampler)
    assert goals.shape == (2, 2, 3, 32, 32) and goals.min() >= 0 and goals.max() <= 1
    assert torch.equal(goals, seeded(sampler)) and not torch.equal(goals, seeded(sampler, seed=4))
    put_in_hf_cache(affordance_dir, tmp_path / "hub", "someone/tiny-goals")
    monkeypatch.setattr(constants, "HF_HUB_CACHE", str(tmp_path / "hub"))
    assert torch.equal(seeded(load_goal_sampler("someone/tiny-goals")), goals)


def test_unloadable_sources_give_one_line_errors(affordance_dir, tmp_path):
    with pytest.raises(GoalSamplerError, match="no such goal model folder"):
        load_goal_sampler(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(GoalSamplerError, match="config.json: file not found"):
        load_goal_sampler(tmp_path / "empty")
    with pytest.raises(GoalSamplerError, match="not loadable from the HF cache or the Hub"):
        load_goal_sampler("nobody/not-cached")
    other = tmp_path / "other"
    other.mkdir()
    (other / "config.json").write_text(json.dumps({"type": "act"}))
    with pytest.raises(GoalSamplerError, match="type 'act' is not a goal sampler"):
        load_goal_sampler(other)
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "config.json").write_text((affordance_dir / "config.json").read_text())
    (broken / "model.safetensors").write_bytes(b"not safetensors")
    with pytest.raises(GoalSamplerError, match="cannot load the affordance goal model"):
        load_goal_sampler(broken)


@pytest.fixture(scope="module")
def samplers(affordance_dir):
    """The three goal-sampler kinds, small and untrained (their noise is what matters here)."""
    from affordhub.baselines import CVAEConfig, CVAEGoalModel, Pix2PixConfig, Pix2PixGoalModel

    torch.manual_seed(0)
    return {
        "affordance": load_goal_sampler(affordance_dir),
        "cvae": CVAEGoalModel(CVAEConfig(image_size=32, channels=(32, 64, 128))).eval(),
        "pix2pix": Pix2PixGoalModel(Pix2PixConfig(image_size=32, ngf=8, ndf=8)).eval(),
    }


@pytest.mark.parametrize("kind", ["affordance", "cvae", "pix2pix"])
def test_one_generator_per_image_samples_each_image_of_a_batch_as_if_alone(kind, samplers):
    """What lets exploration sample a round's goals in one call: row i's goals come from generator i only."""
    sampler = samplers[kind]
    scene = torch.rand(1, 3, 32, 32, generator=torch.Generator().manual_seed(0))
    others = torch.rand(2, 3, 32, 32, generator=torch.Generator().manual_seed(1))
    images = torch.cat([scene, scene, others])  # one scene twice: a shared stream would give its rows other goals
    seeds = [11, 12, 13, 14]

    def streams(chosen):
        return [torch.Generator().manual_seed(seed) for seed in chosen]

    batch = sampler.sample_goals(images, num_samples=2, generator=streams(seeds))
    alone = [
        sampler.sample_goals(images[i : i + 1], num_samples=2, generator=streams([s])) for i, s in enumerate(seeds)
    ]
    torch.testing.assert_close(batch, torch.cat(alone), rtol=0, atol=1e-6)
    for i, seed in enumerate(seeds):  # a one-image batch with its generator is the plain single-generator call
        single = sampler.sample_goals(images[i : i + 1], num_samples=2, generator=torch.Generator().manual_seed(seed))
        torch.testing.assert_close(alone[i], single, rtol=0, atol=1e-6)
    assert (batch[0] - batch[1]).abs().max() > 1e-4  # the same scene with another stream: other goals (100x atol)
    reordered = sampler.sample_goals(images.flip(0), num_samples=2, generator=streams(seeds[::-1]))
    torch.testing.assert_close(reordered.flip(0), batch, rtol=0, atol=1e-6)
    with pytest.raises(ValueError, match="one per image"):
        sampler.sample_goals(images, num_samples=2, generator=streams(seeds[:2]))

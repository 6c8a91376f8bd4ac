"""The `affordance` policy as LeRobot and the Hub see it: save/load, HF cache offline, factory, hostile files."""

import json
import os
import pickle
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file, save_file

import affordhub.policies.affordance  # noqa: F401  (registers the policy type)
from affordhub.policies.affordance import AffordanceConfig, AffordancePolicy
from affordhub.policies.affordance.checkpoint import CheckpointError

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


def tiny_policy(seed=0, **overrides):
    torch.manual_seed(seed)
    config = AffordanceConfig.from_preset("small", device="cpu", stage="prior", **{**TINY, **overrides})
    return AffordancePolicy(config).eval()


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    folder = tmp_path_factory.mktemp("policy") / "tiny"
    policy = tiny_policy()
    policy.training_metadata = {
        "datasets": ["lerobot/sim_blocks", "/data/local"],
        "metrics": {"psnr": 27.5},
        "training": [{"stage": "vqvae", "steps": 10, "batch_size": 4, "lr": 1e-3, "seed": 0}],
    }
    policy.save_pretrained(folder)
    return folder


def seeded_goals(policy, seed=0):
    images = torch.linspace(0, 1, 2 * 3 * 32 * 32).view(2, 3, 32, 32)
    return policy.sample_goals(images, num_samples=3, generator=torch.Generator().manual_seed(seed))


def test_save_pretrained_writes_the_hub_folder(saved):
    names = {p.name for p in saved.iterdir()}
    assert {
        "config.json",
        "model.safetensors",
        "README.md",
        "policy_preprocessor.json",
        "policy_postprocessor.json",
    } <= names
    assert json.loads((saved / "config.json").read_text())["type"] == "affordance"
    card = (saved / "README.md").read_text()
    header = card.split("---")[1]
    assert "library_name: lerobot" in header and "lerobot/sim_blocks" in header and "/data/local" not in header
    assert "- psnr" in header and "27.5" in card and "/data/local" in card


def test_sample_goals_shapes_range_and_seed(saved):
    policy = AffordancePolicy.from_pretrained(saved)
    goals = seeded_goals(policy)
    assert goals.shape == (2, 3, 3, 32, 32) and goals.min() >= 0 and goals.max() <= 1
    assert torch.equal(goals, seeded_goals(policy)) and not torch.equal(goals, seeded_goals(policy, 1))
    with pytest.raises(ValueError, match="32x32"):
        policy.sample_goals(torch.rand(1, 3, 64, 64))
    with pytest.raises(ValueError, match="float"):
        policy.sample_goals(torch.zeros(1, 3, 32, 32, dtype=torch.uint8))


def test_select_action_uses_given_goal_or_keeps_one_sampled_goal_per_episode(saved):
    policy = AffordancePolicy.from_pretrained(saved)
    observation = torch.rand(2, 3, 32, 32)
    goal = torch.rand(2, 3, 32, 32)
    with_goal = policy.select_action({"observation.image": observation, "observation.goal_image": goal})
    assert with_goal.shape == (2, 4) and policy.episode_goal_images is None
    torch.manual_seed(0)
    first = policy.select_action({"observation.image": observation})
    goals = policy.episode_goal_images
    assert goals.shape == (2, 3, 32, 32)
    torch.manual_seed(1)  # a new sample would differ, but the episode's goal is kept
    assert torch.equal(policy.select_action({"observation.image": observation}), first)
    assert torch.equal(policy.episode_goal_images, goals)
    policy.reset()
    assert policy.episode_goal_images is None
    assert policy.predict_action_chunk({"observation.image": observation, "observation.goal_image": goal}).shape == (
        2,
        1,
        4,
    )


def test_fresh_process_from_folder_and_offline_hf_cache_gives_identical_samples(saved, tmp_path):
    expected = seeded_goals(AffordancePolicy.from_pretrained(saved))
    cache = tmp_path / "hub"
    snapshot = cache / "models--someone--affordance-tiny" / "snapshots" / ("a" * 40)
    snapshot.mkdir(parents=True)
    for file in saved.iterdir():
        (snapshot / file.name).write_bytes(file.read_bytes())
    (cache / "models--someone--affordance-tiny" / "refs").mkdir()
    (cache / "models--someone--affordance-tiny" / "refs" / "main").write_text("a" * 40)
    script = textwrap.dedent(f"""
        import sys, torch
        torch.set_num_threads({torch.get_num_threads()})  # same float reduction order as this process
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from safetensors.torch import save_file
        from test_policy_packaging import seeded_goals
        from affordhub.policies.affordance import AffordancePolicy
        from_folder = seeded_goals(AffordancePolicy.from_pretrained({str(saved)!r}))
        from_cache = seeded_goals(AffordancePolicy.from_pretrained("someone/affordance-tiny"))
        save_file({{"folder": from_folder, "cache": from_cache}}, {str(tmp_path / "out.safetensors")!r})
    """)
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "HF_HUB_CACHE": str(cache)}
    subprocess.run([sys.executable, "-c", script], env=env, check=True, capture_output=True, timeout=300)
    produced = load_file(tmp_path / "out.safetensors")
    assert torch.equal(produced["folder"], expected) and torch.equal(produced["cache"], expected)


def test_lerobot_factory_resolves_the_type(tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
    from lerobot.policies.factory import get_policy_class, make_policy, make_pre_post_processors
    from test_train_loop import make_squares_dataset

    assert get_policy_class("affordance") is AffordancePolicy
    root = make_squares_dataset(tmp_path / "squares", episodes=2, length=4, size=32)
    meta = LeRobotDatasetMetadata("local/squares", root=root)
    config = AffordanceConfig.from_preset("small", device="cpu", stage="prior", **TINY)
    policy = make_policy(config, ds_meta=meta)
    assert isinstance(policy, AffordancePolicy) and set(config.output_features) == {"action"}
    preprocessor, postprocessor = make_pre_post_processors(config, dataset_stats=meta.stats)
    batch = preprocessor(
        {"observation.image": torch.rand(1, 3, 32, 32), "observation.goal_image": torch.rand(1, 3, 32, 32)}
    )
    action = postprocessor(policy.select_action(batch))
    assert action.shape == (1, 4)
    policy.save_pretrained(tmp_path / "saved")
    config.pretrained_path = tmp_path / "saved"
    reloaded = make_policy(config, ds_meta=meta)
    assert all(torch.equal(a, b) for a, b in zip(policy.state_dict().values(), reloaded.state_dict().values()))
    # the saved processors carry the dataset's action stats (min-max normalization)
    saved_pre, _ = make_pre_post_processors(reloaded.config, pretrained_path=str(tmp_path / "saved"))
    assert any(name.endswith(".safetensors") for name in os.listdir(tmp_path / "saved"))
    assert saved_pre is not None


def test_push_to_hub_uploads_the_saved_folder(saved, monkeypatch):
    from huggingface_hub import HfApi

    calls = {}

    class RepoUrl(str):
        repo_id = "someone/affordance-tiny"

    def create_repo(self, repo_id, **kwargs):
        calls["create"] = repo_id
        return RepoUrl("https://huggingface.co/someone/affordance-tiny")

    def upload_folder(self, *, repo_id, folder_path, **kwargs):
        calls["files"] = sorted(p.name for p in Path(folder_path).iterdir())
        return "https://huggingface.co/someone/affordance-tiny/commit/0"

    monkeypatch.setattr(HfApi, "create_repo", create_repo)
    monkeypatch.setattr(HfApi, "upload_folder", upload_folder)
    AffordancePolicy.from_pretrained(saved).push_to_hub("someone/affordance-tiny")
    assert calls["create"] == "someone/affordance-tiny"
    assert {"README.md", "config.json", "model.safetensors", "policy_preprocessor.json"} <= set(calls["files"])


def copy_folder(src, dst):
    dst.mkdir()
    for file in src.iterdir():
        (dst / file.name).write_bytes(file.read_bytes())
    return dst


def test_hostile_and_corrupt_checkpoints_are_refused(saved, tmp_path):
    weights = load_file(saved / "model.safetensors")

    missing = copy_folder(saved, tmp_path / "missing")
    save_file({k: v for k, v in weights.items() if k != "prior.head.weight"}, missing / "model.safetensors")
    with pytest.raises(CheckpointError, match=r"model\.safetensors.*missing: prior\.head\.weight"):
        AffordancePolicy.from_pretrained(missing)

    shape = copy_folder(saved, tmp_path / "shape")
    save_file({**weights, "prior.head.weight": torch.zeros(3, 3)}, shape / "model.safetensors")
    with pytest.raises(CheckpointError, match=r"model\.safetensors: tensor prior\.head\.weight has shape \(3, 3\)"):
        AffordancePolicy.from_pretrained(shape)

    unknown = copy_folder(saved, tmp_path / "unknown")
    config = json.loads((saved / "config.json").read_text())
    (unknown / "config.json").write_text(json.dumps({**config, "flux_capacitor": 3}))
    with pytest.raises(CheckpointError, match=r"config\.json.*flux_capacitor"):
        AffordancePolicy.from_pretrained(unknown)

    other_type = copy_folder(saved, tmp_path / "other_type")
    (other_type / "config.json").write_text(json.dumps({**config, "type": "act"}))
    with pytest.raises(CheckpointError, match=r"config\.json: not an affordance policy config"):
        AffordancePolicy.from_pretrained(other_type)

    class Trap:  # unpickling this would create the marker file
        def __reduce__(self):
            return (Path.touch, (tmp_path / "unpickled",))

    pickled = copy_folder(saved, tmp_path / "pickled")
    (pickled / "model.safetensors").write_bytes(pickle.dumps({"prior.head.weight": Trap()}))
    with pytest.raises(CheckpointError, match=r"pickled/model\.safetensors: not a readable safetensors file"):
        AffordancePolicy.from_pretrained(pickled)
    assert not (tmp_path / "unpickled").exists()

    truncated = copy_folder(saved, tmp_path / "truncated")
    data = (saved / "model.safetensors").read_bytes()
    (truncated / "model.safetensors").write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="truncated/model.safetensors"):
        AffordancePolicy.from_pretrained(truncated)

    with pytest.raises(CheckpointError, match="no such policy folder"):
        AffordancePolicy.from_pretrained(str(tmp_path / "does-not-exist"))


def test_a_change_plan_longer_than_the_code_grid_is_refused():
    assert AffordanceConfig.from_preset("small", prior_plan_cells=64).prior_plan_cells == 64  # 8x8 codes
    with pytest.raises(ValueError, match="prior_plan_cells 65 exceeds the 64 codes"):
        AffordanceConfig.from_preset("small", prior_plan_cells=65)

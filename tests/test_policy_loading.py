"""`AffordancePolicy.from_pretrained` is lerobot's loader: every Hub argument reaches the download, offline too."""

import lerobot.policies.pretrained as lerobot_pretrained
import lerobot.processor.pipeline as lerobot_pipeline
import pytest
import torch
from test_policy_packaging import tiny_policy

from affordhub.policies.affordance import AffordancePolicy, checkpoint

REPO = "someone/affordance-revisions"
COMMITS = {"main": "a" * 40, "v1": "b" * 40}


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    """A Hugging Face cache holding REPO at two revisions: `main` (seed 0 weights) and `v1` (seed 1 weights)."""
    cache = tmp_path_factory.mktemp("hf_cache")
    repo = cache / f"models--{REPO.replace('/', '--')}"
    (repo / "refs").mkdir(parents=True)
    for seed, (ref, commit) in enumerate(COMMITS.items()):
        policy = tiny_policy(seed=seed)
        policy.training_metadata = {"revision": ref}
        policy.save_pretrained(repo / "snapshots" / commit)
        (repo / "refs" / ref).write_text(commit)
    return cache


def head(policy):
    return policy.prior.head.weight.detach()


def test_revision_and_cache_dir_pick_the_weights(cache):
    main = AffordancePolicy.from_pretrained(REPO, cache_dir=cache)
    v1 = AffordancePolicy.from_pretrained(REPO, cache_dir=cache, revision="v1")
    assert torch.equal(head(main), head(tiny_policy(seed=0))) and torch.equal(head(v1), head(tiny_policy(seed=1)))
    assert main.training_metadata == {"revision": "main"} and v1.training_metadata == {"revision": "v1"}


def test_every_hub_argument_reaches_each_download(cache, monkeypatch, tmp_path):
    calls = []

    def spy(module):
        real = module.hf_hub_download

        def download(*args, **kwargs):
            calls.append((module.__name__, kwargs))
            return real(*args, **kwargs)

        return download

    # lerobot's own policy loader (the weights), affordhub's extra files, and lerobot's processor loader
    for module in (lerobot_pretrained, checkpoint, lerobot_pipeline):
        monkeypatch.setattr(module, "hf_hub_download", spy(module))
    arguments = dict(cache_dir=cache, revision="v1", resume_download=True, token="hf_unused", local_files_only=True)
    with pytest.warns(UserWarning, match="resume_download"):  # huggingface_hub got it: deprecated, ignored
        policy = AffordancePolicy.from_pretrained(REPO, **arguments)
        policy.save_pretrained(tmp_path / "resaved")  # copies the v1 processors, fetched with the same arguments
    weights = [(module, kwargs) for module, kwargs in calls if kwargs["filename"] == "model.safetensors"]
    assert [(module, kwargs["repo_id"]) for module, kwargs in weights] == [("lerobot.policies.pretrained", REPO)]
    files = {kwargs["filename"] for _, kwargs in calls}
    assert {"config.json", "training_metadata.json", "policy_preprocessor.json", "policy_postprocessor.json"} <= files
    assert all({name: kwargs.get(name) for name in arguments} == arguments for _, kwargs in calls), calls
    processors = {kwargs["filename"] for module, kwargs in calls if module == "lerobot.processor.pipeline"}
    assert {"policy_preprocessor.json", "policy_postprocessor.json"} <= processors
    assert torch.equal(head(policy), head(tiny_policy(seed=1)))


def test_force_download_reaches_lerobots_loader(cache):
    config = AffordancePolicy.from_pretrained(REPO, cache_dir=cache).config
    # Offline (tests/conftest.py), huggingface_hub refuses to force a download instead of serving the cache:
    # with `config` given, the only download is lerobot's own one of model.safetensors.
    with pytest.raises(ValueError, match="force_download=True"):
        AffordancePolicy.from_pretrained(REPO, config=config, cache_dir=cache, force_download=True)


def test_policy_keyword_arguments_reach_the_policy(cache):
    stats = {"action": {"mean": torch.zeros(4), "std": torch.ones(4)}}
    policy = AffordancePolicy.from_pretrained(REPO, cache_dir=cache, dataset_stats=stats)
    assert policy.dataset_stats is stats and not any(t.is_meta for t in policy.state_dict().values())

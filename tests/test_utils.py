"""The shared utilities of `affordhub.utils`."""

import argparse
from dataclasses import dataclass

import pytest

from affordhub.utils.options import add_arguments, from_arguments, option


@dataclass(frozen=True)
class _Options:
    count: int = option(help="how many")
    split: str = option("train", "which split", choices=("train", "test"))
    scale: float | None = option(None, "a factor")
    verbose: bool = option(False, "say more")


def test_options_become_arguments_and_back():
    parser = argparse.ArgumentParser()
    add_arguments(parser, _Options)
    args = parser.parse_args(["--count", "3", "--scale", "0.5", "--verbose"])
    assert from_arguments(_Options, args) == _Options(count=3, split="train", scale=0.5, verbose=True)
    assert from_arguments(_Options, parser.parse_args(["--count", "1"])) == _Options(count=1)
    help_text = parser.format_help()
    assert "how many" in help_text and "{train,test}" in help_text and "say more" in help_text
    with pytest.raises(SystemExit):  # --count is required: the field has no default
        parser.parse_args([])
    with pytest.raises(SystemExit):
        parser.parse_args(["--count", "1", "--split", "dev"])


@dataclass(frozen=True)
class _Preset:
    width: int = option(4, "how wide", aliases=("--w",))
    deep: bool = option(False, "go deep")
    name: str = option("plain", "what to call it")


def test_arguments_over_a_preset_override_only_what_is_given():
    presets = {"wide": _Preset(width=9, name="wide")}
    parser = argparse.ArgumentParser()
    add_arguments(parser, _Preset, preset="--recipe")
    args = parser.parse_args(["--w", "5", "--deep"])
    assert from_arguments(_Preset, args, base=presets["wide"]) == _Preset(width=5, deep=True, name="wide")
    assert from_arguments(_Preset, parser.parse_args([]), base=presets["wide"]) == presets["wide"]
    assert "as --recipe sets it; the field's own default: 4" in " ".join(parser.format_help().split())
    required = argparse.ArgumentParser()
    add_arguments(required, _Preset, required=("width",))
    with pytest.raises(SystemExit):  # a default in the class, but this command line must give it
        required.parse_args([])
    assert from_arguments(_Preset, required.parse_args(["--width", "2"])) == _Preset(width=2)


def test_learner_recipes_are_valid_and_both_clis_take_them():
    from affordhub.cli import build_parser
    from affordhub.exploration.options import LEARNERS, PAPER, LearnerOptions

    assert LEARNERS["paper"] == PAPER == LearnerOptions()
    ablation = LEARNERS["push-rule-ablation"]
    assert (ablation.waypoint_targets, ablation.bc_tuples, ablation.random_waypoint_prob) == ("goal", "waypoint", 0.5)
    parser = build_parser()
    for command in (["explore", "--goals", "none", "--episodes", "4"], ["experiment", "table2"]):
        args = parser.parse_args([*command, "--out", "x", "--learner", "push-rule-ablation", "--ensemble", "1"])
        assert from_arguments(LearnerOptions, args, base=LEARNERS[args.learner]) == ablation
        args = parser.parse_args([*command, "--out", "x", "--learner", "push-rule-ablation", "--bc-tuples", "all"])
        assert from_arguments(LearnerOptions, args, base=LEARNERS[args.learner]).bc_tuples == "all"
        default = parser.parse_args([*command, "--out", "x"])  # the spatial learner unless another is named
        assert from_arguments(LearnerOptions, default, base=LEARNERS[default.learner]) == LEARNERS["spatial"]
        assert LEARNERS["spatial"].head == "spatial"


def test_every_source_declares_typed_options():
    import dataclasses

    import dataset_builders  # noqa: F401
    from dataset_builders.base import SOURCES
    from dataset_builders.sim import SimOptions, SimSource

    for source_cls in [*SOURCES.values(), SimSource]:
        assert dataclasses.is_dataclass(source_cls.options_class), source_cls
        parser = argparse.ArgumentParser()
        add_arguments(parser, source_cls.options_class)  # every field maps onto an argument
    source = SimSource(SimSource.default_src(), SimOptions(episodes=2, behaviours="push"), image_size=32)
    from dataset_builders.conversion import source_option_values

    assert source_option_values(source) == {
        "episodes": 2,
        "seed": 0,
        "objects": None,
        "exclude_eval_objects": False,
        "behaviours": "push",
    }
    with pytest.raises(TypeError, match="SimOptions"):
        SimSource(SimSource.default_src(), argparse.Namespace(episodes=2))


def test_sample_crops_a_wide_scene_like_the_builders(tmp_path):
    import numpy as np
    from PIL import Image

    from affordhub.commands.sample import _load_image
    from affordhub.utils.images import center_crop_resize, to_float

    wide = np.zeros((40, 80, 3), np.uint8)
    wide[:, 20:60] = 200  # the centre square is bright, the sides dark
    Image.fromarray(wide).save(tmp_path / "wide.png")
    image = _load_image(tmp_path / "wide.png", 20)
    assert image.shape == (1, 3, 20, 20) and float(image.min()) > 0.7  # no squashed-in dark sides
    assert (image[0] == to_float(center_crop_resize(wide, 20))).all()


def test_to_float_and_back():
    import numpy as np
    import torch

    from affordhub.utils.images import to_float, to_uint8

    images = np.random.default_rng(0).integers(0, 256, (2, 5, 6, 3), dtype=np.uint8)
    floats = to_float(images)
    assert floats.shape == (2, 3, 5, 6) and floats.dtype == torch.float32 and floats.is_contiguous()
    assert torch.equal(floats, torch.from_numpy(images).permute(0, 3, 1, 2).float() / 255)
    assert (to_uint8(floats) == images).all()


def test_output_folder_policy(tmp_path):
    from affordhub.errors import AffordhubError
    from affordhub.utils.files import prepare_output_dir, write_json_atomic

    class Refused(AffordhubError):
        pass

    out = tmp_path / "out"
    assert prepare_output_dir(out, error=Refused) == "new"  # missing
    out.mkdir()
    assert prepare_output_dir(out, error=Refused) == "new"  # empty
    write_json_atomic(out / "result.json", {"a": 1}, indent=2)
    assert not list(out.glob("*.tmp"))
    with pytest.raises(Refused, match="already exists: pass --resume to continue it or --overwrite to replace it"):
        prepare_output_dir(out, error=Refused)
    with pytest.raises(Refused, match="already exists: pass --overwrite to replace it$"):
        prepare_output_dir(out, can_resume=False, error=Refused)
    assert prepare_output_dir(out, resume=True, error=Refused) == "resume" and (out / "result.json").exists()
    with pytest.raises(Refused, match="not a dataset folder"):
        prepare_output_dir(out, overwrite=True, is_ours=lambda p: (p / "meta").exists(), what="dataset", error=Refused)
    assert (out / "result.json").exists()  # refused: nothing deleted
    assert prepare_output_dir(out, overwrite=True, error=Refused) == "overwrite" and not out.exists()


def test_publish_folder_replaces_and_recovers_after_a_kill(tmp_path):
    from affordhub.utils.files import fresh_staging_folder, publish_folder, recover_folder

    final = tmp_path / "state"
    staging = fresh_staging_folder(final)
    (staging / "round.txt").write_text("1")
    publish_folder(staging, final)
    assert (final / "round.txt").read_text() == "1" and not staging.exists()

    staging = fresh_staging_folder(final)
    (staging / "round.txt").write_text("2")
    publish_folder(staging, final)
    assert (final / "round.txt").read_text() == "2"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["state"]  # no staging or .old folder left

    # A process killed between the two renames leaves only state.old: recovery puts it back, once.
    final.rename(tmp_path / "state.old")
    assert recover_folder(final) and (final / "round.txt").read_text() == "2"
    assert not recover_folder(final)
    # Leftovers of an interrupted build are cleared by the next staging folder.
    (tmp_path / "state.tmp").mkdir()
    (tmp_path / "state.tmp" / "junk").write_text("x")
    assert list(fresh_staging_folder(final).iterdir()) == []


def test_start_all_workers_starts_every_process_of_a_spawned_pool_at_once():
    import multiprocessing
    import os

    from affordhub.utils.pool import spawn_pool, start_all_workers

    before = {child.pid for child in multiprocessing.active_children()}
    pool = spawn_pool(2)
    try:
        assert not {child.pid for child in multiprocessing.active_children()} - before  # a pool starts none itself
        start_all_workers(pool, 2)
        started = {child.pid for child in multiprocessing.active_children()} - before
        assert len(started) == 2  # both now, not the second only once a task finds no idle process
        assert pool.submit(os.getpid).result() in started
    finally:
        pool.shutdown()

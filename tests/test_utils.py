"""The shared helpers of `affordhub.utils`."""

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
    from dataset_builders.writer import source_option_values

    assert source_option_values(source) == {"episodes": 2, "seed": 0, "objects": None, "exclude_eval_objects": False,
                                            "behaviours": "push"}
    with pytest.raises(TypeError, match="SimOptions"):
        SimSource(SimSource.default_src(), argparse.Namespace(episodes=2))

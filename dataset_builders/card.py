"""Render the dataset card `OUT/README.md` (Hub YAML header + description) from `model_cards/dataset_card.md`."""

from __future__ import annotations

from pathlib import Path

from model_cards import read_template


def size_category(num_frames: int) -> str:
    """The Hub's `size_categories` bucket for a dataset of `num_frames` rows."""
    for limit, label in (
        (1_000, "n<1K"),
        (10_000, "1K<n<10K"),
        (100_000, "10K<n<100K"),
        (1_000_000, "100K<n<1M"),
        (10_000_000, "1M<n<10M"),
    ):
        if num_frames < limit:
            return label
    return "10M<n<100M"


def write_dataset_card(root: Path, report) -> Path:
    """Write `root/README.md` for a dataset described by a `ConversionReport`; returns its path."""
    from huggingface_hub import DatasetCard, DatasetCardData

    from dataset_builders.base import SOURCES

    sources = report.source.split("+")
    classes = [SOURCES[name] for name in sources if name in SOURCES]
    licenses = sorted({cls.license for cls in classes}) or ["other"]
    card_data = DatasetCardData(
        license=licenses[0] if len(licenses) == 1 else licenses,
        tags=["lerobot", "affordance", *sources],
        task_categories=["robotics"],
        size_categories=[size_category(report.frames_written)],
        configs=[{"config_name": "default", "data_files": "data/*/*.parquet"}],
        pretty_name=f"{report.source} for visual affordances ({report.options.get('size')}px)",
    )
    first = classes[0] if classes else None
    card = DatasetCard.from_template(
        card_data,
        template_str=read_template("dataset_card.md"),
        pretty_name=card_data.pretty_name,
        source_name=report.source,
        source_description=" ".join(cls.description for cls in classes),
        episodes=report.episodes_written,
        frames=report.frames_written,
        fps=report.fps,
        size=report.options.get("size"),
        image_format="AV1 video" if report.options.get("image_format") == "video" else "lossless PNG images",
        state_names=", ".join(first.state_names) if first else "",
        action_names=", ".join(first.action_names) if first else "",
        skipped=len(report.skipped),
        options={k: v for k, v in report.options.items() if v not in (None, False)},
        source_options=report.source_options,
        repo_id=report.repo_id,
        license=", ".join(licenses),
        citation="\n\n".join(cls.citation for cls in classes if cls.citation),
    )
    path = Path(root) / "README.md"
    card.save(path)
    return path

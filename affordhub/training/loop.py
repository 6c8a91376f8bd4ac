"""Training of the affordance model: `train_vqvae` (stage 1) and `train_prior` (stage 2).

Both read frame pairs through `affordhub.data.FramePairDataset`, run on CPU or GPU (bf16 autocast when CUDA is
present) and on several GPUs under `accelerate launch`, show a progress bar, evaluate on held-out episodes,
write periodic checkpoints and resume exactly (model, optimizer, step, RNG state and position in the data).

Run folder layout (`out_dir`):

    policy/                      the complete policy folder (AffordancePolicy.from_pretrained(out_dir / "policy"))
    checkpoints/step-000500/     pretrained_model/ (a policy folder) + training_state/ (optimizer, RNG, step)
    checkpoints/latest           name of the newest complete checkpoint
    metrics.jsonl                one JSON line per log / evaluation
    summary.json                 final metrics, steps, timing
    reconstructions.png          (vqvae) held-out frames over their reconstructions
    samples.png                  (prior) held-out frames, then sampled goals
"""

from __future__ import annotations

import json
import math
import shutil
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, Sampler

from affordhub.errors import AffordhubError
from affordhub.keys import OBS_IMAGE
from affordhub.utils.files import fresh_staging_folder, overlapping_input, prepare_output_dir, publish_folder

LATEST = "latest"


class TrainingError(AffordhubError):
    """A user error (bad paths, missing checkpoint, unusable data): the CLI prints it as one line."""


@dataclass
class TrainOptions:
    """Knobs shared by both stages; `None` means the preset's value."""

    steps: int
    out_dir: Path
    seed: int = 0
    batch_size: int | None = None
    learning_rate: float | None = None
    progress: bool = True
    resume: bool = False
    eval_every: int | None = None  # default: 4 evaluations per run
    save_every: int | None = None  # default: 4 checkpoints per run
    log_every: int = 10
    max_eval_samples: int = 256
    num_workers: int = 0
    keep_checkpoints: int = 2
    grad_clip_norm: float = 1.0


@dataclass
class TrainResult:
    """What a training run produced."""

    stage: str
    out_dir: Path
    policy_dir: Path  # complete policy folder: AffordancePolicy.from_pretrained(policy_dir)
    steps: int
    metrics: dict  # final held-out metrics plus the last training loss
    elapsed_s: float
    history: list[dict] = field(default_factory=list)


# ---------------------------------------------------------------------------------------------- data


class ResumableBatchSampler(Sampler[list[tuple[int, int]]]):
    """Batches of (item index, item seed) from the dataset's (mixing-weighted) sampler, reproducible from (seed, step).

    Indices come in blocks of `block` draws; block b uses a generator seeded with (seed, b), so the stream can be
    restarted at any step without replaying it. Each draw also carries its own seed, with which `SeededItems`
    reads the item: the data (including random goal offsets) is then a function of (seed, step) alone, whatever
    the number of workers or the loader's prefetching, which makes `--resume` exact.
    """

    def __init__(
        self, make_sampler, batch_size: int, num_batches: int, seed: int, start_batch: int = 0, block: int = 4096
    ):
        self.make_sampler = make_sampler
        self.batch_size = batch_size
        self.num_batches = num_batches
        self.seed = seed
        self.start_batch = start_batch
        self.block = block

    def __len__(self) -> int:
        return self.num_batches - self.start_batch

    def _draws(self) -> Iterator[tuple[int, int]]:
        draw = self.start_batch * self.batch_size
        block, skip = divmod(draw, self.block)
        while True:
            generator = torch.Generator().manual_seed(self.seed * 1_000_003 + block)
            indices = list(self.make_sampler(self.block, generator))[skip:]
            for index in indices:
                yield int(index), self.seed * 1_000_000_007 + draw
                draw += 1
            skip = 0
            block += 1

    def __iter__(self) -> Iterator[list[tuple[int, int]]]:
        stream = self._draws()
        for _ in range(len(self)):
            yield [next(stream) for _ in range(self.batch_size)]


class SeededItems(Dataset):
    """Reads `dataset[index]` under `torch.manual_seed(item_seed)` for keys (index, item_seed)."""

    def __init__(self, dataset: Dataset):
        self.dataset = dataset

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, key: tuple[int, int]) -> dict:
        index, item_seed = key
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(item_seed)
            return self.dataset[index]


def _pair_dataset(roots: Sequence[str | Path], split: str, seed: int, image_size: int, dataset_kwargs: dict):
    from affordhub.data import FramePairDataset

    if split != "train":  # augmentation is for training; held-out metrics are measured on the frames as they are
        dataset_kwargs = {k: v for k, v in dataset_kwargs.items() if k not in ("hflip", "channel_shuffle")}
    try:
        return FramePairDataset(
            [str(r) for r in roots], split=split, seed=seed, image_size=image_size, **dataset_kwargs
        )
    except (FileNotFoundError, ValueError) as e:
        raise TrainingError(f"cannot read the datasets {', '.join(map(str, roots))}: {e}") from e


def _describe_datasets(config, train_set) -> dict:
    """Give `config` the input / output features of the datasets as lerobot-train's `make_policy` does (inputs
    only if it has none yet) and return their normalization stats, merged over the sources (keys whose shapes
    differ between sources keep the first source's feature and get no stats)."""
    from lerobot.configs import FeatureType
    from lerobot.datasets.compute_stats import aggregate_stats
    from lerobot.utils.feature_utils import dataset_to_policy_features

    metas = [source.dataset.meta for source in train_set.sources]
    features: dict = {}
    for meta in metas:
        for key, feature in dataset_to_policy_features(meta.features).items():
            features.setdefault(key, feature)
    config.output_features = {k: f for k, f in features.items() if f.type is FeatureType.ACTION}
    if not config.input_features:
        config.input_features = {k: f for k, f in features.items() if k not in config.output_features}
    stats_list = [{k: v for k, v in (meta.stats or {}).items() if k in features} for meta in metas]
    shapes = {
        key: {tuple(np.shape(stats[key]["mean"])) for stats in stats_list if key in stats and "mean" in stats[key]}
        for key in features
    }
    stats_list = [{k: v for k, v in stats.items() if len(shapes.get(k, ())) == 1} for stats in stats_list]
    return aggregate_stats(stats_list) if len(stats_list) > 1 else stats_list[0]


def _fixed_batches(dataset: Dataset, batch_size: int, limit: int) -> list[dict]:
    """The first `limit` items of `dataset` as batches (a fixed held-out set, same at every evaluation)."""
    count = min(len(dataset), limit)
    if count == 0:
        return []
    loader = DataLoader(torch.utils.data.Subset(dataset, range(count)), batch_size=batch_size, shuffle=False)
    return list(loader)


# ---------------------------------------------------------------------------------------------- checkpoints


def _checkpoint_dirs(out_dir: Path) -> list[Path]:
    root = out_dir / "checkpoints"
    return sorted(
        p
        for p in root.glob("step-*")
        if "." not in p.name and (p / "training_state" / "training_step.json").exists()  # not a staging folder
    )


def latest_checkpoint(out_dir: Path) -> Path | None:
    """The newest complete checkpoint of a run folder, or None."""
    pointer = out_dir / "checkpoints" / LATEST
    if pointer.exists():
        candidate = out_dir / "checkpoints" / pointer.read_text().strip()
        if (candidate / "training_state" / "training_step.json").exists():
            return candidate
    found = _checkpoint_dirs(out_dir)
    return found[-1] if found else None


def _save_checkpoint(out_dir: Path, policy, optimizer, step: int, history: list[dict], keep: int) -> Path:
    """Write checkpoints/step-N atomically (into a temporary folder, then rename) and prune old ones."""
    from lerobot.optim import save_optimizer_state
    from lerobot.utils.random_utils import save_rng_state

    root = out_dir / "checkpoints"
    final = root / f"step-{step:07d}"
    tmp = fresh_staging_folder(final)
    (tmp / "training_state").mkdir()
    policy.save_pretrained(tmp / "pretrained_model")
    save_optimizer_state(optimizer, tmp / "training_state")
    save_rng_state(tmp / "training_state")
    (tmp / "training_state" / "training_step.json").write_text(json.dumps({"step": step, "history": history}))
    publish_folder(tmp, final)
    (root / LATEST).write_text(final.name)
    for old in _checkpoint_dirs(out_dir)[:-keep] if keep > 0 else []:
        shutil.rmtree(old, ignore_errors=True)
    return final


def _load_training_state(checkpoint: Path, optimizer) -> tuple[int, list[dict]]:
    from lerobot.optim import load_optimizer_state
    from lerobot.utils.random_utils import load_rng_state

    state_dir = checkpoint / "training_state"
    try:
        load_optimizer_state(optimizer, state_dir)
        load_rng_state(state_dir)
        state = json.loads((state_dir / "training_step.json").read_text())
    except Exception as e:  # safetensors / json / shape errors all mean the same thing to the user
        raise TrainingError(f"{state_dir}: cannot restore the training state ({e})") from e
    return int(state["step"]), list(state.get("history", []))


# ---------------------------------------------------------------------------------------------- the loop


def _prepare_out_dir(out_dir: Path, resume: bool, datasets: Sequence[str]) -> Path | None:
    """The checkpoint to resume from (None: start fresh). With `resume` and no checkpoint yet, start fresh.

    `out_dir` may neither be, contain nor lie in a local dataset of `datasets` (the output-folder policy).
    """
    overlap = overlapping_input(out_dir, datasets)
    if overlap is not None:
        raise TrainingError(f"{out_dir} and the dataset {overlap} overlap: choose an output folder apart from the data")
    checkpoint = latest_checkpoint(out_dir) if out_dir.exists() else None
    if resume:
        if checkpoint is None:
            print(f"{out_dir}: no checkpoint to resume from yet, starting from step 0")
            out_dir.mkdir(parents=True, exist_ok=True)
        return checkpoint
    prepare_output_dir(
        out_dir,
        can_overwrite=False,
        error=TrainingError,
        occupied=lambda out: checkpoint is not None or (out / "policy").exists(),
    )
    out_dir.mkdir(parents=True, exist_ok=True)
    return None


def _finished_result(out_dir: Path, stage: str) -> TrainResult | None:
    """The result of a run that already reached its last step (resuming it is a no-op), or None."""
    summary_path = out_dir / "summary.json"
    if not (summary_path.exists() and (out_dir / "policy" / "model.safetensors").exists()):
        return None
    summary = json.loads(summary_path.read_text())
    return TrainResult(stage, out_dir, out_dir / "policy", summary["steps"], summary["metrics"], 0.0)


def _run(
    policy, stage: str, train_set, holdout_set, options: TrainOptions, datasets: list[str], previous_metadata: dict
) -> TrainResult:
    """Shared loop of both stages. `policy.config.stage` must already be `stage`.

    `previous_metadata` is the training metadata of the stage this run builds on (its metrics and training
    rows are carried into this run's model card).
    """
    from accelerate import Accelerator
    from lerobot.scripts.lerobot_train import update_policy
    from lerobot.utils.logging_utils import AverageMeter, MetricsTracker
    from tqdm.auto import tqdm

    from affordhub.policies.affordance import make_affordance_pre_post_processors
    from affordhub.policies.affordance.modeling_affordance import AffordancePolicy

    from .metrics import evaluate_prior, evaluate_vqvae

    started = time.perf_counter()
    out_dir = Path(options.out_dir)
    checkpoint = _prepare_out_dir(out_dir, options.resume, datasets)
    config = policy.config
    batch_size = options.batch_size or config.batch_size
    if checkpoint is not None:
        stats = policy.dataset_stats
        policy = AffordancePolicy.from_pretrained(checkpoint / "pretrained_model")
        policy._processor_source = None  # old checkpoints get pruned; the run writes its own processors
        policy.dataset_stats = stats
        config = policy.config
        if config.stage != stage:
            raise TrainingError(f"{checkpoint}: holds a '{config.stage}' run, not '{stage}'")

    cuda = torch.cuda.is_available()
    accelerator = Accelerator(cpu=not cuda, mixed_precision="bf16" if cuda else "no")
    torch.manual_seed(options.seed)
    config.use_amp = cuda
    policy.train()  # the stage's part; the policy keeps its frozen parts in eval mode
    optimizer_config = config.get_optimizer_preset()
    if options.learning_rate is not None:
        optimizer_config.lr = options.learning_rate
    optimizer = optimizer_config.build(policy.get_optim_params())

    start_step, history = 0, []
    if checkpoint is not None:
        start_step, history = _load_training_state(checkpoint, optimizer)
    if start_step >= options.steps:
        finished = _finished_result(out_dir, stage)
        if finished is None:
            raise TrainingError(f"{checkpoint} is already at step {start_step} >= --steps {options.steps}")
        print(f"{out_dir}: already trained for {finished.steps} steps, nothing to resume")
        return finished

    if len(train_set) == 0:
        raise TrainingError(f"no training pairs in {', '.join(datasets)}")
    sampler = ResumableBatchSampler(train_set.make_sampler, batch_size, options.steps, options.seed, start_step)
    loader = DataLoader(
        SeededItems(train_set),
        batch_sampler=sampler,
        num_workers=options.num_workers,
        persistent_workers=options.num_workers > 0,
    )
    model, optimizer, loader = accelerator.prepare(policy, optimizer, loader)
    holdout = _fixed_batches(holdout_set, batch_size, options.max_eval_samples)
    evaluate = evaluate_vqvae if stage == "vqvae" else evaluate_prior
    eval_every = options.eval_every or max(options.steps // 4, 1)
    save_every = options.save_every or max(options.steps // 4, 1)
    metrics_log = (out_dir / "metrics.jsonl").open("a")
    unwrapped = accelerator.unwrap_model(model)
    preprocessor, _ = make_affordance_pre_post_processors(config, policy.dataset_stats)
    tracker = MetricsTracker(
        batch_size,
        len(train_set),
        max(sum(train_set.episodes_per_dataset), 1),
        {
            "loss": AverageMeter("loss"),
            "grad_norm": AverageMeter("grad_norm"),
            "lr": AverageMeter("lr"),
            "update_s": AverageMeter("update_s"),
            **({"gpu_mem_gb": AverageMeter("gpu_mem_gb")} if cuda else {}),
        },
        initial_step=start_step,
        accelerator=accelerator,
    )

    def run_eval(step: int) -> dict:
        if not holdout or not accelerator.is_main_process:
            return {}
        unwrapped.eval()
        results = evaluate(unwrapped, holdout)
        unwrapped.train()
        record = {"step": step, "split": "holdout", **results}
        metrics_log.write(json.dumps(record) + "\n")
        metrics_log.flush()
        history.append(record)
        return results

    def record_training(step: int) -> None:
        unwrapped.training_metadata = {
            "datasets": datasets,
            "metrics": {**previous_metadata.get("metrics", {}), **last_eval},
            "training": [
                *previous_metadata.get("training", []),
                {
                    "stage": stage,
                    "steps": step,
                    "batch_size": batch_size,
                    "lr": optimizer_config.lr,
                    "seed": options.seed,
                },
            ],
        }

    bar = tqdm(
        total=options.steps,
        initial=start_step,
        desc=f"train {stage}",
        unit="step",
        disable=not (options.progress and accelerator.is_main_process),
        dynamic_ncols=True,
    )
    last_eval: dict = {}
    last_logs: dict = {}
    step = start_step
    for batch in loader:
        # lerobot-train's own step (forward, backward, clipping, optimizer, policy.update()) on the batch the
        # policy's pre-processor makes, exactly as `lerobot-train` runs it.
        tracker, logs = update_policy(
            tracker, model, preprocessor(batch), optimizer, options.grad_clip_norm, accelerator
        )
        loss = tracker.loss.val
        step += 1
        if not math.isfinite(loss):
            raise TrainingError(f"the {stage} loss became {loss} at step {step}; lower the learning rate")
        last_logs = {"loss": loss, **logs}
        bar.update(1)
        bar.set_postfix({k: f"{v:.4g}" for k, v in last_logs.items()}, refresh=False)
        if step % options.log_every == 0 and accelerator.is_main_process:
            metrics_log.write(json.dumps({"step": step, "split": "train", **last_logs}) + "\n")
            metrics_log.flush()
        if step % eval_every == 0 or step == options.steps:
            last_eval = run_eval(step) or last_eval
            if last_eval:
                bar.write(f"step {step}: " + ", ".join(f"{k} {v:.4g}" for k, v in last_eval.items()))
        if (step % save_every == 0 or step == options.steps) and accelerator.is_main_process:
            record_training(step)
            _save_checkpoint(out_dir, unwrapped, optimizer, step, history, options.keep_checkpoints)
    bar.close()
    metrics_log.close()

    policy_dir = out_dir / "policy"
    final_metrics = {**last_eval, **{f"train_{k}": v for k, v in last_logs.items()}}
    if accelerator.is_main_process:
        unwrapped.eval()
        record_training(step)
        staging = fresh_staging_folder(policy_dir)
        unwrapped.save_pretrained(staging)
        publish_folder(staging, policy_dir)
        _write_preview(
            unwrapped, stage, holdout or [next(iter(DataLoader(train_set, batch_size=8)))], out_dir, options.seed
        )
        summary = {
            "stage": stage,
            "steps": step,
            "elapsed_s": time.perf_counter() - started,
            "metrics": final_metrics,
            "policy_dir": str(policy_dir),
        }
        (out_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    accelerator.wait_for_everyone()
    return TrainResult(stage, out_dir, policy_dir, step, final_metrics, time.perf_counter() - started, history)


def _write_preview(policy, stage: str, batches: list[dict], out_dir: Path, seed: int) -> None:
    """reconstructions.png (vqvae) or samples.png (prior) from up to 4 held-out frames."""
    from affordhub.utils.images import save_image_grid

    images = batches[0][OBS_IMAGE][:4].to(policy.device)
    if stage == "vqvae":
        rows = torch.stack([images.cpu(), policy.decode(policy.encode(images)).cpu()])
        save_image_grid(rows, out_dir / "reconstructions.png")
    else:
        goals = policy.sample_goals(images, num_samples=4, generator=torch.Generator(policy.device).manual_seed(seed))
        save_image_grid(torch.cat([images.cpu()[:, None], goals.cpu()], 1), out_dir / "samples.png")


# ---------------------------------------------------------------------------------------------- public entry points


def _device() -> str:
    return "cuda" if torch.cuda.is_available() else "cpu"


def _resolve_vqvae_source(vqvae: str | Path) -> str:
    """A VQ-VAE run folder (its `policy/`), a policy folder, or a Hub repo id."""
    path = Path(vqvae)
    if (path / "policy" / "config.json").exists():
        return str(path / "policy")
    if path.exists() and not (path / "config.json").exists():
        raise TrainingError(
            f"{path}: neither a VQ-VAE run folder (with policy/) nor a policy folder (with config.json)"
        )
    return str(vqvae)


def train_vqvae(
    dataset_roots: Sequence[str | Path],
    *,
    out_dir: str | Path,
    preset: str = "small",
    steps: int = 2000,
    seed: int = 0,
    batch_size: int | None = None,
    progress: bool = True,
    resume: bool = False,
    config_overrides: dict | None = None,
    dataset_kwargs: dict | None = None,
    **options,
) -> TrainResult:
    """Stage 1: train the VQ-VAE on the frames of `dataset_roots` (LeRobot datasets).

    Each step reconstructs the current and the goal frame of `batch_size` pairs. Returns a `TrainResult` whose
    `policy_dir` (`out_dir/policy`) holds a policy folder with a trained VQ-VAE (stage "vqvae"), the input of
    `train_prior`. Extra keyword arguments are `TrainOptions` fields (eval_every, save_every, learning_rate, ...);
    `dataset_kwargs` go to `FramePairDataset` (gap, weights, holdout_fraction).
    """
    from affordhub.data import PairGap
    from affordhub.policies.affordance import AffordanceConfig, AffordancePolicy

    try:
        gap_fields = AffordanceConfig.pair_fields((dataset_kwargs or {}).get("gap") or PairGap.paper_default())
        config = AffordanceConfig.from_preset(
            preset, stage="vqvae", device=_device(), **{**gap_fields, **(config_overrides or {})}
        )
    except (ValueError, TypeError) as e:
        raise TrainingError(str(e)) from e
    dataset_kwargs = dataset_kwargs or {}
    train_set = _pair_dataset(dataset_roots, "train", seed, config.image_size, dataset_kwargs)
    holdout_set = _pair_dataset(dataset_roots, "holdout", seed, config.image_size, dataset_kwargs)
    run_options = TrainOptions(
        steps=steps,
        out_dir=Path(out_dir),
        seed=seed,
        batch_size=batch_size,
        progress=progress,
        resume=resume,
        **options,
    )
    stats = _describe_datasets(config, train_set)
    torch.manual_seed(seed)
    return _run(
        AffordancePolicy(config, dataset_stats=stats),
        "vqvae",
        train_set,
        holdout_set,
        run_options,
        [str(r) for r in dataset_roots],
        {},
    )


def train_prior(
    vqvae: str | Path,
    dataset_roots: Sequence[str | Path],
    *,
    out_dir: str | Path,
    preset: str = "small",
    steps: int = 2000,
    seed: int = 0,
    batch_size: int | None = None,
    progress: bool = True,
    resume: bool = False,
    config_overrides: dict | None = None,
    dataset_kwargs: dict | None = None,
    **options,
) -> TrainResult:
    """Stage 2: train the prior p(z_goal | z_current) on frame pairs, with the VQ-VAE of `vqvae` frozen.

    `vqvae` is a `train_vqvae` run folder, a policy folder or a Hub repo id. The prior's size comes from
    `preset`, the VQ-VAE's from the checkpoint. The complete policy (VQ-VAE + prior + untrained action head)
    ends up in `out_dir/policy` (= `TrainResult.policy_dir`).
    """
    from affordhub.data import PairGap
    from affordhub.policies.affordance import AffordanceConfig, AffordancePolicy
    from affordhub.policies.affordance.checkpoint import CheckpointError

    try:
        vq_policy = AffordancePolicy.from_pretrained(_resolve_vqvae_source(vqvae))
        prior_preset = AffordanceConfig.from_preset(preset, device=_device(), **(config_overrides or {}))
    except (CheckpointError, ValueError, TypeError) as e:
        raise TrainingError(str(e)) from e
    gap_fields = AffordanceConfig.pair_fields((dataset_kwargs or {}).get("gap") or PairGap.paper_default())
    config = replace(vq_policy.config.with_prior_from(prior_preset), **gap_fields)
    config.stage, config.device = "prior", _device()
    dataset_kwargs = dataset_kwargs or {}
    train_set = _pair_dataset(dataset_roots, "train", seed, config.image_size, dataset_kwargs)
    holdout_set = _pair_dataset(dataset_roots, "holdout", seed, config.image_size, dataset_kwargs)
    stats = _describe_datasets(config, train_set)
    torch.manual_seed(seed)  # the prior's initial weights are a function of the seed, not of what ran before
    policy = AffordancePolicy(config, dataset_stats=stats)
    policy.vqvae.load_state_dict(vq_policy.vqvae.state_dict())
    run_options = TrainOptions(
        steps=steps,
        out_dir=Path(out_dir),
        seed=seed,
        batch_size=batch_size,
        progress=progress,
        resume=resume,
        **options,
    )
    previous = vq_policy.training_metadata
    datasets = list(dict.fromkeys([*previous.get("datasets", []), *map(str, dataset_roots)]))
    return _run(policy, "prior", train_set, holdout_set, run_options, datasets, previous)

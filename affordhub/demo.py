"""`affordhub demo`: the whole idea, end to end, on data generated on the spot.

Stages (each writes under OUT and records itself in OUT/demo_state.json when it completes):
1. simdata   — scripted MuJoCo interactions with randomized objects, the evaluation scenes' objects held out.
2. convert   — tiny sample clips in each real source format (SSv2 webm, VAL .npy, CoStar .h5f), converted.
3. vqvae     — the `demo` preset's VQ-VAE on the simulated frames (+ the converted samples).
4. prior     — the `demo` preset's Transformer prior on the simulated pairs; ends with the complete policy folder.
5. goals     — reload the policy with `from_pretrained`, imagine 8 goals for evaluation scenes with unseen objects.
6. explore   — affordance-guided exploration (`affordhub explore --goals ours:POLICY`): goals from the prior just
               trained, position-mode actions, hindsight-relabelled BC of the action head; a policy folder.
7. eval      — that policy, the scripted expert and a random policy on push / pick_place / stack.

`--resume` skips completed stages and resumes an interrupted one where its own tool supports it.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from affordhub.errors import AffordhubError
from affordhub.exploration.evaluation import EVAL_EPISODE_STEPS
from affordhub.training.recipes import RECIPES
from affordhub.utils.files import prepare_output_dir
from affordhub.utils.stages import RunState, run_stage


@dataclass(frozen=True)
class DemoSizes:
    """How big each stage is; `FULL` is the README's demo, `QUICK` the same path at toy sizes."""

    sim_episodes: int
    sample_clips: int
    vqvae_steps: int
    vqvae_batch_size: int
    prior_steps: int
    prior_batch_size: int
    num_goals: int
    metric_scenes: int
    explore_episodes: int
    explore_episode_steps: int
    explore_episodes_per_round: int
    explore_updates_per_round: int
    eval_episodes: int
    videos: int


_RECIPE = RECIPES["demo"]  # the demo trains the `demo` preset by its recipe
FULL = DemoSizes(
    sim_episodes=_RECIPE.sim_episodes,
    sample_clips=4,
    vqvae_steps=_RECIPE.vqvae_steps,
    vqvae_batch_size=_RECIPE.vqvae_batch_size,
    prior_steps=_RECIPE.prior_steps,
    prior_batch_size=_RECIPE.prior_batch_size,
    num_goals=8,
    metric_scenes=24,
    # one method's exploration at the small Table II budget (tests/test_demo.py checks they agree)
    explore_episodes=40,
    explore_episode_steps=25,
    explore_episodes_per_round=10,
    explore_updates_per_round=40,
    eval_episodes=10,
    videos=2,
)
QUICK = DemoSizes(
    sim_episodes=12,
    sample_clips=2,
    vqvae_steps=30,
    vqvae_batch_size=8,
    prior_steps=30,
    prior_batch_size=8,
    num_goals=4,
    metric_scenes=2,
    explore_episodes=2,
    explore_episode_steps=2,
    explore_episodes_per_round=1,
    explore_updates_per_round=2,
    eval_episodes=1,
    videos=1,
)


class DemoError(AffordhubError):
    """A user-facing demo failure (printed without a traceback)."""


GRID_SCALE = 3  # 64x64 cells are hard to see; goals.png shows them 3x, nearest-neighbour
SAMPLE_SOURCES = ("ssv2", "berkeley", "costar")
SAMPLE_MIX_WEIGHT = 0.05  # each converted sample source's share of the VQ-VAE's training pairs; the rest is simdata


def _stage_simdata(out: Path, sizes: DemoSizes, seed: int, workers: int) -> dict[str, Any]:
    from dataset_builders.sim import generate

    root = out / "data" / "sim"
    # Lossless frames: at 64x64, AV1's artefacts are as large as the blocks the model has to learn.
    report = generate(
        root,
        episodes=sizes.sim_episodes,
        seed=seed,
        exclude_eval_objects=True,
        workers=workers,
        resume=root.exists(),
        image_format="png",
    )
    print(f"  {report.episodes_written} simulated episodes, {report.frames_written} frames -> {root}")
    return {"root": str(root), "episodes": report.episodes_written, "frames": report.frames_written}


def _stage_convert(out: Path, sizes: DemoSizes, seed: int, workers: int) -> dict[str, Any]:
    import dataset_builders  # noqa: F401  (registers the built-in sources)
    from dataset_builders import samples
    from dataset_builders.base import SOURCES
    from dataset_builders.writer import ConvertOptions, convert

    makers = {
        "ssv2": lambda root: samples.make_ssv2_sample(root, num_videos=sizes.sample_clips, seed=seed),
        "berkeley": lambda root: samples.make_berkeley_sample(
            root, variant="small", num_files=sizes.sample_clips, seed=seed
        ),
        "costar": lambda root: samples.make_costar_sample(root, num_success=sizes.sample_clips, seed=seed),
    }
    converted = {}
    for name in SAMPLE_SOURCES:
        src = makers[name](out / "sources" / name)
        root = out / "data" / name
        source = SOURCES[name](src)  # each source's default options
        report = convert(source, root, ConvertOptions(size=64, workers=workers, resume=root.exists(), progress=False))
        skipped = f", {len(report.skipped)} skipped" if report.skipped else ""
        print(f"  {name:9s} {report.episodes_written} episodes, {report.frames_written} frames{skipped} -> {root}")
        converted[name] = {"root": str(root), "episodes": report.episodes_written, "frames": report.frames_written}
    return {"datasets": converted}


def _training_mix(state: RunState) -> tuple[list[str], list[float]]:
    """The VQ-VAE's dataset roots and mixing weights: mostly simulated data, a small share of each sample source."""
    roots = [state.stages["simdata"]["root"]]
    weights = [1.0]
    for entry in state.stages["convert"]["datasets"].values():
        if entry["episodes"] > 0:
            roots.append(entry["root"])
            weights.append(SAMPLE_MIX_WEIGHT)
    weights[0] = 1.0 - SAMPLE_MIX_WEIGHT * (len(roots) - 1)
    return roots, weights


def _pair_options(stage: str, weights: list[float] | None) -> dict[str, Any]:
    """The `demo` recipe's training pairs of `stage` (`GoalRecipe.pair_options`), with the datasets' `weights`."""
    return {"weights": weights, **_RECIPE.pair_options(stage)}


def _stage_vqvae(out: Path, state: RunState, sizes: DemoSizes, seed: int) -> dict[str, Any]:
    from affordhub.training import train_vqvae

    roots, weights = _training_mix(state)
    run = out / "runs" / "vqvae"
    result = train_vqvae(
        roots,
        out_dir=run,
        preset=_RECIPE.name,
        steps=sizes.vqvae_steps,
        seed=seed,
        batch_size=sizes.vqvae_batch_size,
        resume=run.exists(),
        dataset_kwargs=_pair_options("vqvae", weights),
    )
    _print_metrics("VQ-VAE", result.metrics)
    return {"run": str(run), "policy_dir": str(result.policy_dir), "metrics": result.metrics}


def _stage_prior(out: Path, state: RunState, sizes: DemoSizes, seed: int) -> dict[str, Any]:
    from affordhub.training import train_prior

    # Simulated pairs only: the dozen converted sample clips would take 15% of the prior's budget and be memorised
    # (measured: goals kept the input's objects less often with them mixed in).
    roots = [state.stages["simdata"]["root"]]
    run = out / "runs" / "prior"
    result = train_prior(
        state.stages["vqvae"]["run"],
        roots,
        out_dir=run,
        preset=_RECIPE.name,
        steps=sizes.prior_steps,
        seed=seed,
        batch_size=sizes.prior_batch_size,
        resume=run.exists(),
        dataset_kwargs=_pair_options("prior", None),
    )
    _print_metrics("prior", result.metrics)
    return {"run": str(run), "policy_dir": str(result.policy_dir), "metrics": result.metrics}


def _print_metrics(name: str, metrics: dict[str, Any]) -> None:
    shown = ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in metrics.items())
    print(f"  {name} held-out metrics: {shown}")


def _stage_goals(out: Path, state: RunState, sizes: DemoSizes, seed: int) -> dict[str, Any]:
    import torch

    from affordhub.policies.affordance import AffordancePolicy
    from affordhub.utils.images import save_image_grid

    policy = AffordancePolicy.from_pretrained(state.stages["prior"]["policy_dir"])
    from affordhub.evaluation.scenes import evaluation_scenes

    names, scenes = evaluation_scenes(seed)
    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        goals = policy.sample_goals(scenes, num_samples=sizes.num_goals, generator=generator)
    rows = torch.cat([scenes[:, None], goals], dim=1)
    enlarged = torch.nn.functional.interpolate(rows.flatten(0, 1), scale_factor=GRID_SCALE, mode="nearest")
    grid = save_image_grid(enlarged.unflatten(0, rows.shape[:2]), out / "goals.png")
    print(f"  {len(names)} evaluation scenes (objects unseen in training) x {sizes.num_goals} goals -> {grid}")
    quality = _goal_quality(out, policy, state.stages["prior"]["policy_dir"], sizes, seed)
    return {"grid": str(grid), "scenes": names, "goal_quality": quality}


def _goal_quality(out: Path, policy, policy_dir: str, sizes: DemoSizes, seed: int) -> dict[str, Any]:
    """`affordhub metrics` on held-out simulator scenes; the table goes to OUT/metrics and into the model card."""
    from affordhub.metrics import SamplingOptions, make_scenes, run_metrics
    from affordhub.metrics.evaluate import markdown_table, record_goal_quality

    command = (
        f"affordhub metrics --model {policy_dir} --scenes {sizes.metric_scenes} --samples {sizes.num_goals} "
        f"--seed {seed} --out {out / 'metrics'}"
    )
    scenes = make_scenes(sizes.metric_scenes)
    rows = run_metrics(
        {"affordance": policy_dir},
        scenes,
        SamplingOptions(num_samples=sizes.num_goals, seed=seed),
        out=out / "metrics",
        command=command,
    )
    record_goal_quality(policy, policy_dir, rows, command, sizes.num_goals)
    print(f"  goal quality on {len(scenes)} held-out simulator scenes -> {out / 'metrics' / 'metrics.md'}")
    print("  " + markdown_table(rows).replace("\n", "\n  "))
    return rows


def _stage_explore(out: Path, state: RunState, sizes: DemoSizes, seed: int, workers: int) -> dict[str, Any]:
    """What `affordhub explore --goals ours:POLICY` does, with the demo's policy as goal sampler and encoder."""
    from affordhub.exploration.dataset import export_dataset
    from affordhub.exploration.loop import explore
    from affordhub.exploration.options import SPATIAL, ExplorationSizes
    from affordhub.exploration.report import exploration_statistics
    from affordhub.exploration.rollout import ExploreConfig
    from affordhub.policies.affordance import AffordancePolicy

    model = state.stages["prior"]["policy_dir"]
    run = out / "runs" / "explore"
    config = ExploreConfig.of(
        ExplorationSizes(
            episodes=sizes.explore_episodes,
            episode_steps=sizes.explore_episode_steps,
            episodes_per_round=sizes.explore_episodes_per_round,
            updates_per_round=sizes.explore_updates_per_round,
        ),
        SPATIAL,
        method="ours",
        encoder=model,
        goal_model=model,
        seed=seed,
    )
    result = explore(config, run, workers=workers, resume=run.exists())
    report = export_dataset(run, workers=1, progress=False)
    statistics = exploration_statistics(run, AffordancePolicy.from_pretrained(model).vqvae.code_vectors)
    bc_loss = result.history[-1]["bc_loss"]
    print(
        f"  {config.episodes} episodes x {config.episode_steps} actions, final BC loss {bc_loss:.4g}; an object moved "
        f"> 2 cm in {100 * statistics['moved']:.0f}% of the episodes -> {result.policy_dir}"
    )
    return {
        "run": str(run),
        "policy_dir": str(result.policy_dir),
        "dataset": str(run / "dataset"),
        "dataset_episodes": report.episodes_written,
        "bc_loss": bc_loss,
        "statistics": statistics,
    }


AFFORDANCE_ROW = "affordance (explored, position mode)"


def _stage_eval(out: Path, state: RunState, sizes: DemoSizes, seed: int, workers: int) -> dict[str, Any]:
    from affordhub.evaluation import evaluate, format_results_table, write_results_md
    from affordhub.exploration.evaluation import evaluate_position_mode, record_evaluation_in_card
    from affordhub.sim import TASK_NAMES

    rows, infos = {}, []
    for policy in ("scripted", "random"):
        result = evaluate(
            policy,
            list(TASK_NAMES),
            episodes=sizes.eval_episodes,
            seed=seed,
            workers=workers,
            out=out / "eval" / policy,
            videos=sizes.videos if policy == "scripted" else 1,
            overwrite=True,
        )
        infos.append(json.loads(result.eval_info_path.read_text()))
        rows[policy] = {
            "pc_success": {task: s.pc_success for task, s in result.per_task.items()} | {"overall": result.pc_success},
            "videos": [str(p) for p in result.video_paths],
            "problems": len(result.problem_episodes),
        }
    # The explored policy acts in position mode (absolute end-effector targets), evaluated as Table II does.
    explored = evaluate_position_mode(
        state.stages["explore"]["policy_dir"],
        out / "eval" / "affordance",
        sizes.eval_episodes,
        seed,
        workers,
        videos=1,
        progress=True,
        label=AFFORDANCE_ROW,
    )
    record_evaluation_in_card(state.stages["explore"]["policy_dir"], explored, sizes.eval_episodes)
    infos.insert(0, json.loads(Path(explored["eval_info"]).read_text()))
    rows["affordance"] = {
        "pc_success": {task: explored["tasks"][task]["pc_success"] for task in TASK_NAMES}
        | {"overall": explored["overall"]["pc_success"]},
        "videos": explored["videos"],
        "problems": explored["problems"],
    }
    table = write_results_md(infos, out / "results.md")
    print(format_results_table(infos))
    return {"table": str(table), "rows": rows}


def run_demo(out: Path, quick: bool = False, resume: bool = False, seed: int = 0, workers: int = 2) -> dict[str, Any]:
    """Run the whole demo into `out` and return its state (what each stage produced, with timings).

    An existing `out` is refused unless `resume`; with `resume`, completed stages are reused.
    """
    sizes = QUICK if quick else FULL
    out = Path(out)
    prepare_output_dir(out, resume=resume, can_overwrite=False, error=DemoError)
    out.mkdir(parents=True, exist_ok=True)
    state = RunState.load(out, "demo_state.json")
    started = time.perf_counter()
    run_stage(
        state,
        "simdata",
        f"simulated passive data: {sizes.sim_episodes} scripted episodes, eval objects held out",
        lambda: _stage_simdata(out, sizes, seed, workers),
    )
    run_stage(
        state,
        "convert",
        "sample clips in each real source format -> LeRobot datasets",
        lambda: _stage_convert(out, sizes, seed, workers),
    )
    run_stage(
        state,
        "vqvae",
        f"VQ-VAE, {_RECIPE.name} preset, {sizes.vqvae_steps} steps",
        lambda: _stage_vqvae(out, state, sizes, seed),
    )
    run_stage(
        state,
        "prior",
        f"Transformer prior p(z_goal | z_current), {_RECIPE.name} preset, {sizes.prior_steps} steps",
        lambda: _stage_prior(out, state, sizes, seed),
    )
    run_stage(
        state,
        "goals",
        "reload with from_pretrained and imagine goals for unseen evaluation scenes",
        lambda: _stage_goals(out, state, sizes, seed),
    )
    run_stage(
        state,
        "explore",
        f"affordance-guided exploration: {sizes.explore_episodes} episodes, goals from the prior, relabelled BC",
        lambda: _stage_explore(out, state, sizes, seed, workers),
    )
    evaluated = state.stages.get("eval")
    if evaluated is not None and "affordance" not in evaluated["rows"]:
        del state.stages["eval"]  # recorded by a demo from before the exploration stage: evaluate again, with it
    run_stage(
        state,
        "eval",
        "goal-reaching evaluation: the explored policy, the scripted expert and a random policy",
        lambda: _stage_eval(out, state, sizes, seed, workers),
    )
    _print_where(out, state, time.perf_counter() - started)
    return state.stages


def _print_where(out: Path, state: RunState, seconds: float) -> None:
    """The closing summary: where each artefact is and how to read its figures."""
    stages = state.stages
    vq, prior = stages["vqvae"]["metrics"], stages["prior"]["metrics"]
    rows, explored = stages["eval"]["rows"], stages["explore"]
    videos = rows["scripted"]["videos"] + rows["affordance"]["videos"]
    print(f"""
Demo finished in {seconds / 60:.1f} min. Everything is under {out}/
  data/sim/            simulated passive dataset (LeRobot v3; LeRobotDataset("local/sim", root=...) opens it)
  data/<source>/       the converted sample clips (ssv2, berkeley, costar), with meta/conversion_report.json
  runs/vqvae, runs/prior   training runs (checkpoints, metrics); the policy folder: {stages["prior"]["policy_dir"]}
  goals.png            each row: an evaluation scene with objects never seen in training, then imagined goals
  runs/explore/        affordance-guided exploration: episodes/ (replay buffer), dataset/ (the episodes as a
                       LeRobot dataset with the sampled goal images), the trained policy: {explored["policy_dir"]}
  results.md           goal-reaching success (Table II protocol) with 95% Wilson intervals
  eval/<policy>/eval_info.json   per-episode results in lerobot-eval's shape; videos: {", ".join(videos) or "none"}

How to read the figures:
  VQ-VAE PSNR / SSIM   reconstruction quality of held-out frames (higher is better; {_fmt(vq, "psnr")} dB here)
  codebook usage       share of codes the held-out frames use (a collapsed codebook uses few)
  prior bits           held-out negative log-likelihood of the move given the current codes: which cells
                       ({_fmt(prior, "plan_bits")} bits per plan token) and how far ({_fmt(prior, "offset_bits")} bits per move)
  goal quality         metrics/metrics.md: objects kept in colour, objects invented, change rate (an object
                       moved >= 2 cm), diversity; against copying the input and the real interactions' own figures
  exploration          goals from the prior guided {explored["dataset_episodes"]} episodes; an object moved > 2 cm in {100 * explored["statistics"]["moved"]:.0f}% of
                       them; final BC loss {explored["bc_loss"]:.3g} (hindsight-relabelled behaviour cloning)
  success rates        the explored affordance policy {rows["affordance"]["pc_success"]["overall"]:.0f}% (position mode, {EVAL_EPISODE_STEPS} steps per episode);
                       scripted expert (an upper reference) {rows["scripted"]["pc_success"]["overall"]:.0f}%; random actions (a floor) {rows["random"]["pc_success"]["overall"]:.0f}%.
                       Expect the explored policy near random actions at this budget, far below the paper's
                       (docs/exploration.md measures the small Table II budget, 40 episodes per method).
Load the policies yourself:
  from affordhub.policies.affordance import AffordancePolicy
  policy = AffordancePolicy.from_pretrained("{stages["prior"]["policy_dir"]}")   # goals
  explored = AffordancePolicy.from_pretrained("{explored["policy_dir"]}")   # goals + trained action head
""")


def _fmt(metrics: dict[str, Any], key: str) -> str:
    matches = [v for k, v in metrics.items() if key in k and isinstance(v, (int, float))]
    return f"{matches[0]:.3g}" if matches else "n/a"

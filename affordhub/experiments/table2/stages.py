"""Table II's stages, each a function of what earlier stages made that returns its record (a dict of JSON values):
the passive data, the goal models, the goal grids, one row's exploration and its evaluation, the references and the
exploration videos. `run.py` runs them in order, `rows.py` the rows side by side."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

from affordhub.experiments.table2.budgets import Budget
from affordhub.experiments.table2.options import METHOD_ORDER, REFERENCES
from affordhub.exploration.evaluation import evaluate_position_mode


def stage_data(out: Path, sizes: Budget, workers: int, progress: bool) -> dict:
    """Simulated passive interactions (scripted pushes, lifts, stacks), the evaluation cubes held out."""
    from dataset_builders.sim import generate

    root = out / "data" / "sim"
    report = generate(
        root,
        episodes=sizes.sim_episodes,
        seed=0,
        exclude_eval_objects=True,
        workers=workers,
        progress=progress,
        resume=root.exists(),
        image_format="png",
    )
    return {"root": str(root), "episodes": report.episodes_written, "frames": report.frames_written}


def stage_affordance(out: Path, state, sizes: Budget, progress: bool) -> dict:
    """The affordance model (VQ-VAE then prior) on the passive data: the budget's goal recipe at its sizes."""
    from affordhub.training import get_recipe, train_recipe

    recipe = replace(
        get_recipe(sizes.goal_recipe),
        sim_episodes=sizes.sim_episodes,
        vqvae_steps=sizes.vqvae_steps,
        prior_steps=sizes.prior_steps,
    )
    runs = out / "runs"  # runs/vqvae then runs/prior; each stage resumes from its checkpoints
    prior = train_recipe(recipe, [state.stages["data"]["root"]], runs, seed=0, resume=True, progress=progress)
    vq = json.loads((runs / "vqvae" / "summary.json").read_text())
    return {"policy_dir": str(prior.policy_dir), "vqvae_metrics": vq["metrics"], "prior_metrics": prior.metrics}


def stage_baseline(out: Path, state, kind: str, sizes: Budget, progress: bool) -> dict:
    """The baseline goal model `kind` (cvae or pix2pix) on the same passive data."""
    from affordhub.baselines import train_goal_model

    model_dir = train_goal_model(
        kind,
        [state.stages["data"]["root"]],
        out / "runs" / kind,
        steps=sizes.baseline_steps,
        batch_size=16,
        seed=0,
        progress=progress,
    )
    return {"model_dir": str(model_dir)}


def stage_goal_grids(out: Path, goal_models: dict[str, str], methods) -> dict:
    """A grid of goals per generative method for the evaluation scenes, and all of them side by side."""
    import torch

    from affordhub.evaluation.scenes import evaluation_scenes
    from affordhub.goals import load_goal_sampler
    from affordhub.utils.images import save_image_grid

    names, scenes = evaluation_scenes(0)
    grids, rows = {}, []
    for method in [m for m in METHOD_ORDER if m in goal_models and m in methods]:
        sampler = load_goal_sampler(goal_models[method])
        goals = sampler.sample_goals(scenes, num_samples=6, generator=torch.Generator().manual_seed(0))
        grid = torch.cat([scenes[:, None], goals], 1)
        grids[method] = str(save_image_grid(_enlarge(grid), out / "goals" / f"goals_{method}.png"))
        rows.append(goals[:, :3])
    if rows:  # Fig. 4 style: scene, then 3 goals of each method side by side
        combined = torch.cat([scenes[:, None], *rows], 1)
        grids["all"] = str(save_image_grid(_enlarge(combined), out / "goals" / "goals_all.png"))
    return {
        "scenes": names,
        "grids": grids,
        "methods_in_all": [m for m in METHOD_ORDER if m in goal_models and m in methods],
    }


def _enlarge(rows):
    import torch

    return torch.nn.functional.interpolate(rows.flatten(0, 1), scale_factor=2, mode="nearest").unflatten(
        0, rows.shape[:2]
    )


def stage_explore(out: Path, config, sizes: Budget, workers: int, datasets: bool, progress: bool) -> dict:
    """Explore one row (`config`), then export its episodes as a LeRobot dataset unless `datasets` is False."""
    from affordhub.exploration.dataset import export_dataset
    from affordhub.exploration.loop import explore
    from affordhub.exploration.report import exploration_statistics
    from affordhub.policies.affordance import AffordancePolicy

    run = out / "runs" / f"explore_{config.method}_seed{config.seed}"
    result = explore(
        config, run, workers=workers, resume=run.exists(), progress=progress, snapshot_episodes=sizes.curve_points
    )
    report = export_dataset(run, workers=1, progress=False) if datasets else None
    vectors = AffordancePolicy.from_pretrained(config.encoder).vqvae.code_vectors
    return {
        "run": str(run),
        "policy_dir": str(result.policy_dir),
        "dataset": str(run / "dataset") if report else None,
        "dataset_episodes": report.episodes_written if report else 0,
        "history": result.history,
        "snapshots": {str(k): str(v) for k, v in result.snapshots.items()},
        "statistics": exploration_statistics(run, vectors),
    }


def stage_eval(out: Path, explored: dict, method: str, seed: int, sizes: Budget, workers: int, progress: bool) -> dict:
    """Evaluate the policy of one row's exploration (`explored`: its `stage_explore` result) and its snapshots."""
    base = out / "eval" / f"{method}_seed{seed}"
    final = evaluate_position_mode(
        explored["policy_dir"],
        base / "final",
        sizes.eval_episodes_per_goal,
        seed,
        workers,
        videos=2 if seed == 0 else 0,
        progress=progress,
        label=method,
    )
    curve = {}
    for count, directory in sorted(explored["snapshots"].items(), key=lambda kv: int(kv[0])):
        if int(count) == sizes.explore_episodes:
            continue
        curve[count] = evaluate_position_mode(
            directory,
            base / f"episodes_{int(count):06d}",
            sizes.curve_episodes_per_goal,
            seed,
            workers,
            videos=0,
            progress=progress,
            label=f"{method}@{count}",
        )
    return {"final": final, "curve": curve}


def stage_references(out: Path, sizes: Budget, seeds: int, workers: int, progress: bool) -> dict:
    """The scripted expert and random actions on the rows' test goals, per seed."""
    rows = {}
    for policy in REFERENCES:
        rows[policy] = {
            f"seed{seed}": evaluate_position_mode(
                policy,
                out / "eval" / f"{policy}_seed{seed}",
                sizes.eval_episodes_per_goal,
                seed,
                workers,
                videos=1 if seed == 0 else 0,
                progress=progress,
                label=policy,
            )
            for seed in range(seeds)
        }
    return rows


def stage_videos(out: Path, methods) -> dict:
    """Per method (seed 0): the first two and the last two exploration episodes, observation | goal."""
    from affordhub.evaluation.video import Mp4Writer, compose_frame
    from affordhub.exploration.buffer import EpisodeRecord

    videos = {}
    for method in methods:
        files = sorted((out / "runs" / f"explore_{method}_seed0" / "episodes").glob("episode_*.npz"))
        if not files:
            continue
        chosen = files[:2] + files[-2:] if len(files) > 4 else files
        writer = Mp4Writer(out / "videos" / f"explore_{method}.mp4", fps=4)
        for path in chosen:
            episode = EpisodeRecord.load(path)
            for t, frame in enumerate(episode.frames):
                last = t == len(episode.frames) - 1
                caption = f"{method} episode {episode.index} " + ("final (arm retreated)" if last else f"step {t}")
                writer.add(compose_frame(frame, episode.goal_image, None, caption))
        videos[method] = str(writer.close())
    return {"videos": videos}

"""What an exploration run says about itself: model-card metadata and per-method exploration statistics."""

from __future__ import annotations

from affordhub.exploration.rollout import GOAL_MODEL_METHODS, GOAL_REDRAWS

METHOD_TITLES = {
    "ours": "ours (affordance model)",
    "cvae": "CVAE",
    "pix2pix": "Pix2Pix",
    "curiosity": "curiosity (ICM)",
    "oracle": "oracle goals",
    "none": "no goals",
}


def goal_sampler_description(config) -> str:
    """One line naming what guided the exploration."""
    if config.method in GOAL_MODEL_METHODS:
        line = f"{METHOD_TITLES[config.method]} goals from `{config.goal_model}` (temperature {config.temperature})"
        if config.goal_clearance:
            line += (
                f"; a goal that puts its object less than {config.goal_clearance} m beside another object is drawn "
                f"again, up to {GOAL_REDRAWS} times (not the paper's)"
            )
        return line
    return {
        "oracle": "oracle goals: reachable configurations of the same scene rendered by the simulator",
        "none": "no goals: exploration noise around the policy's action (goal input = first frame)",
        "curiosity": (
            f"curiosity: ICM forward-error predictor picks the best of {config.curiosity_candidates} "
            "noisy candidate actions each step (goal input = first frame)"
        ),
    }[config.method]


def exploration_card_metadata(config, episodes: int, extra: dict) -> dict:
    """The `exploration` block of a policy's training metadata (rendered into its model card)."""
    return {
        "method": config.method,
        "goal_sampler": goal_sampler_description(config),
        "encoder": config.encoder,
        "episodes": episodes,
        "episode_steps": config.episode_steps,
        "episodes_per_round": config.episodes_per_round,
        "updates_per_round": config.updates_per_round,
        "batch_size": config.batch_size,
        "noise_std": config.noise_std,
        "noise_mode": config.noise_mode,
        "random_waypoint_prob": config.random_waypoint_prob,
        "waypoint_targets": config.waypoint_targets,
        "relabel": config.relabel,
        "bc_tuples": config.bc_tuples,
        "contact_threshold": config.contact_threshold,
        "contact_window": config.contact_window,
        "bc_shift": config.bc_shift,
        "goal_clearance": config.goal_clearance,
        "head": config.head,
        "action_chunk": config.action_chunk,
        "action_ensemble": config.action_ensemble,
        "seed": config.seed,
        **extra,
    }


def exploration_statistics(run_dir, code_vectors=None) -> dict:
    """Per-run statistics over its exploration episodes, from the true simulator state recorded in each episode.

    - `moved` / `lifted` / `stacked`: shares of episodes in which an object moved > 2 cm, was lifted > 3 cm, ended
      resting on another (`affordhub.sim.interaction`);
    - `final_displacement_spread_cm`: sqrt of the trace of the covariance of the final xy displacements of all
      objects over all episodes (how widely exploration scattered the objects);
    - `oracle_goal_distance_cm` / `oracle_goal_reached`: for oracle goals, the moved object's final distance to its
      goal position and the share of episodes ending within 5 cm of it;
    - `goal_closeness`: with `code_vectors` (the encoder's codebook lookup), the mean over episodes of
      d(final frame, goal) / d(first frame, goal), d the mean distance between the frames' code vectors:
      below 1 means episodes ended closer to their sampled goal than they started (only for explorers with goals).
    """
    from pathlib import Path

    import numpy as np
    import torch

    from affordhub.exploration.buffer import EpisodeRecord
    from affordhub.sim.interaction import interaction_stats, summarize_interactions

    files = sorted((Path(run_dir) / "episodes").glob("episode_*.npz"))
    stats, displacements, oracle_distances, closeness = [], [], [], []
    unstable = 0
    method = None
    for path in files:
        episode = EpisodeRecord.load(path)
        method = episode.metadata.get("method")
        if episode.metadata.get("unstable"):
            unstable += 1
            continue
        half = [obj["half_size"] for obj in episode.metadata["objects"]]
        positions = episode.object_positions.astype(np.float64)
        stats.append(interaction_stats(positions, half))
        displacements.append(positions[-1, :, :2] - positions[0, :, :2])
        oracle = np.asarray(episode.metadata.get("oracle_goal_positions"), dtype=np.float64)
        sampler = episode.metadata.get("goal_sampler", {})
        if sampler.get("type") == "oracle" and np.isfinite(oracle).all():
            index = int(sampler["object_index"])
            oracle_distances.append(float(np.linalg.norm(positions[-1, index] - oracle[index])))
        if code_vectors is not None and method not in ("none", "curiosity"):
            codes = torch.from_numpy(
                np.stack([episode.codes[0], episode.codes[-1], episode.goal_codes]).astype(np.int64)
            )
            with torch.no_grad():
                first, final, goal = code_vectors(codes)
            start = float((first - goal).norm(dim=0).mean())
            end = float((final - goal).norm(dim=0).mean())
            if start > 0:
                closeness.append(end / start)
    summary = summarize_interactions(stats)
    flat = np.concatenate(displacements) if displacements else np.zeros((0, 2))
    result = {
        "episodes": len(files),
        "unstable_episodes": unstable,
        "moved": summary["moved"],
        "lifted": summary["lifted"],
        "stacked": summary["stacked"],
        "mean_final_displacement_cm": 100 * summary["mean_final_displacement"],
        "final_displacement_spread_cm": 100 * float(np.sqrt(np.trace(np.cov(flat.T)))) if len(flat) > 1 else 0.0,
    }
    if oracle_distances:
        result["oracle_goal_distance_cm"] = 100 * float(np.mean(oracle_distances))
        result["oracle_goal_reached"] = float(np.mean(np.array(oracle_distances) < 0.05))
    if closeness:
        result["goal_closeness"] = float(np.mean(closeness))
    return result

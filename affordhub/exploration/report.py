"""What an exploration run says about itself: model-card metadata and per-method exploration statistics."""

from __future__ import annotations

from affordhub.exploration.rollout import GOAL_MODEL_METHODS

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
        return f"{METHOD_TITLES[config.method]} goals from `{config.goal_model}` (temperature {config.temperature})"
    return {
        "oracle": "oracle goals: reachable configurations of the same scene rendered by the simulator",
        "none": "no goals: exploration noise around the policy's action (goal input = first frame)",
        "curiosity": (f"curiosity: ICM forward-error predictor picks the best of {config.curiosity_candidates} "
                      "noisy candidate actions each step (goal input = first frame)"),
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
        "relabel": config.relabel,
        "seed": config.seed,
        **extra,
    }

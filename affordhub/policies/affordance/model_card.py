"""Render the Hub model card (README.md) of an affordance policy from `model_cards/policy_card.md`."""

from __future__ import annotations

import re

from huggingface_hub import ModelCard, ModelCardData

from affordhub.policies.affordance.prior import PriorConfig
from model_cards import read_template

HUB_REPO_ID = re.compile(r"^[\w.-]+/[\w.-]+$")


def render_model_card(config, training_metadata: dict) -> ModelCard:
    """Model card with Hub YAML (library_name lerobot, tags, datasets, metrics) and the trained numbers.

    `training_metadata` holds what training recorded: `datasets` (names), `metrics` ({name: value}),
    `training` (one dict per stage: stage, steps, batch_size, lr, seed), `repo_id`, and optionally
    `goal_quality` (`affordhub metrics` figures: `rows` {name: markdown cell per column}, `columns`, `command`) and,
    for a head trained by exploration, `exploration` (goal sampler, budget, and the Table II row once evaluated).
    """
    metrics = training_metadata.get("metrics", {})
    preset = config.matching_preset()
    if preset is None:
        differences = ", ".join(
            f"{k} {mine} (not {theirs})" for k, (mine, theirs) in config.preset_differences().items()
        )
        preset_title = "custom configuration"
        preset_note = (
            f"This configuration matches no preset: it starts from `{config.preset}` and differs in {differences}.\n\n"
        )
    else:
        preset_title, preset_note = f"{preset} preset", ""
    card_data = ModelCardData(
        license=config.license or "apache-2.0",
        library_name="lerobot",
        pipeline_tag="robotics",
        tags=sorted(set(config.tags or []) | {"robotics", "lerobot", "affordance", "vq-vae", "affordhub"}),
        # Hub YAML lists only real Hub dataset ids; local folders appear in the card body.
        datasets=[
            d for d in training_metadata.get("datasets", []) if HUB_REPO_ID.match(d) and not d.startswith("local/")
        ]
        or None,
        metrics=sorted(metrics) or None,
        model_name=f"affordance-{preset or 'custom'}",
    )
    if config.action_head_type == "keypoint":
        widths = [2 * config.action_keypoints, *config.action_hidden_dims, config.action_dim]
        action_head = (
            f"pixels of o_t, o_g, o_g - o_t and two coordinate channels -> 3 convolutions "
            f"({config.action_conv_channels} channels) -> {config.action_keypoints} spatial soft-argmax keypoints -> "
            f"MLP {' -> '.join(str(w) for w in widths)} (the `keypoint` head, not the paper's)"
        )
    elif config.action_head_type == "keypoint_state":
        modes, chunk = config.action_modes, config.action_chunk
        outputs = modes * chunk * config.action_dim + (modes if modes > 1 else 0)
        widths = [2 * config.action_keypoints + 4, *config.action_hidden_dims, outputs]
        action_head = (
            f"pixels of o_t, o_g, o_g - o_t and two coordinate channels -> 3 convolutions "
            f"({config.action_conv_channels} channels) -> {config.action_keypoints} spatial soft-argmax keypoints, "
            f"with `observation.state` (hand x, y, z, gripper) -> MLP {' -> '.join(str(w) for w in widths)}; "
            + (f"{modes} action hypotheses and their scores (winner-take-all BC), " if modes > 1 else "")
            + (f"chunks of the next {chunk} actions, executed open loop, " if chunk > 1 else "")
            + "the target an offset from the hand's position (the `keypoint_state` head, not the paper's)"
            + (
                f"; an ensemble of {config.action_ensemble} such heads acting on the mean of their chunks"
                if config.action_ensemble > 1
                else ""
            )
        )
    else:
        widths = [2 * config.num_codes * config.action_code_channels, *config.action_hidden_dims, config.action_dim]
        action_head = f"codebook vectors of o_t and o_g -> MLP {' -> '.join(str(w) for w in widths)}"
    template = read_template("policy_card.md")
    prior = PriorConfig.from_affordance_config(config)
    return ModelCard.from_template(
        card_data,
        template_str=template,
        preset_title=preset_title,
        preset_note=preset_note,
        stage=config.stage,
        image_size=config.image_size,
        latent_size=config.latent_size,
        codebook_size=config.codebook_size,
        codebook_dim=config.codebook_dim,
        ema_decay=config.ema_decay,
        commitment_beta=config.commitment_beta,
        sequence_length=prior.sequence_length,
        decoding_steps=prior.decoding_steps,
        sequence_layout=(
            "[current codes ; plan], then a move"
            if config.prior_move_radius
            else "[current codes ; plan ; goal codes]"
            if config.prior_plan_cells
            else "[current codes ; goal codes]"
        ),
        plan_note=plan_note(config),
        prior_n_layer=config.prior_n_layer,
        prior_n_head=config.prior_n_head,
        prior_n_embd=config.prior_n_embd,
        prior_ffn_dim=config.prior_ffn_dim,
        copy_note=(
            ", with a gated copy of each cell's current code (not in the paper; see affordhub's docs/model.md)"
            if config.prior_copy_current and not config.prior_move_radius
            else ""
        ),
        action_head=action_head,
        action_status="trained" if config.stage == "action" else "untrained: trained by the exploration stage",
        repo_id=training_metadata.get("repo_id") or config.repo_id or "PATH_OR_REPO_ID",
        datasets=training_metadata.get("datasets", []),
        training=training_metadata.get("training", []),
        metrics={k: (f"{v:.4g}" if isinstance(v, float) else v) for k, v in metrics.items()},
        goal_quality=training_metadata.get("goal_quality"),
        exploration=training_metadata.get("exploration"),
    )


def plan_note(config) -> str:
    """The model card's words on the prior's change plan or move goal ("" without either)."""
    if config.prior_move_radius:
        return (
            f"; its goal is a move: it names up to {config.prior_plan_cells} cells of one object and by how many whole"
            f" cells (up to {config.prior_move_radius} each way) that object moves"
            + (", read partly as a pointer at the cells it lands on" if config.prior_move_footprint else "")
            + (
                ", read partly as a pointer at the cell it lands on"
                if config.prior_move_pointer and not config.prior_move_footprint
                else ""
            )
            + ", and the goal is the current codes with the object moved (not in the paper; see affordhub's"
            " docs/model.md)"
        )
    if config.prior_plan_cells:
        return (
            f"; it first names the {config.prior_plan_cells} cells where the scene changes most (a change plan, not in"
            " the paper; see affordhub's docs/model.md)"
        )
    return ""

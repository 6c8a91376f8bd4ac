"""Configuration of the `affordance` policy: VQ-VAE + autoregressive prior + goal-conditioned action head.

Presets (`PRESETS`), each a named model:
- `paper` follows the appendix of Bharadhwaj et al. (ICRA 2023) exactly;
- `small` is sized to train on a 2-core CPU in minutes (the default);
- `demo` and `cpu` are the goal model that `affordhub demo` and `experiment table2` train: `small` with cell-local
  codes on 4-px cells and a prior whose goal moves one object. Each is trained by the recipe of the same name
  (`affordhub.training.RECIPES`: its data and steps), and the two differ only there.
Image size and the number of downsampling steps are plain fields, so e.g. the official code's 128x128 input works
by setting `image_size=128, vq_num_downsamples=2`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from lerobot.configs import NormalizationMode, PreTrainedConfig
from lerobot.optim import AdamConfig

from affordhub.data.relabel import PairGap, goal_candidate_offsets
from affordhub.keys import OBS_IMAGE
from affordhub.sim import ACTION_MODES
from affordhub.utils.bounds import check_float_fields, check_int_fields

STAGES = ("vqvae", "prior", "action")
# The paper's head on VQ code vectors; a pixel keypoint head; the keypoint head with the state (keypoint_head.py).
ACTION_HEAD_TYPES = ("mlp", "keypoint", "keypoint_state", "spatial")

# Accepted ranges of the size fields, checked before any module is built (a checkpoint's config.json is input):
# generous for real models, but they keep a hostile or mistyped value from allocating gigabytes.
INT_RANGES: dict[str, tuple[int, int]] = {
    "image_size": (8, 1024),
    "vq_num_downsamples": (0, 8),
    "vq_hidden_channels": (1, 4096),
    "vq_res_channels": (1, 4096),
    "vq_num_res_blocks": (0, 64),
    "codebook_size": (2, 65536),
    "codebook_dim": (1, 4096),
    "prior_n_layer": (1, 128),
    "prior_n_head": (1, 256),
    "prior_n_embd": (1, 16384),
    "prior_ffn_dim": (1, 65536),
    "prior_plan_cells": (0, 4096),
    "prior_move_radius": (0, 64),
    "action_code_channels": (1, 4096),
    "action_conv_channels": (1, 1024),
    "action_keypoints": (1, 1024),
    "action_modes": (1, 64),
    "action_ensemble": (1, 64),
    "action_chunk": (1, 64),
    "action_dim": (1, 1024),
    "batch_size": (1, 65536),
    "dataset_fps": (1, 1000),
    "pair_goal_candidates": (1, 256),  # frames lerobot loads ahead of each training frame
}
FLOAT_RANGES: dict[str, tuple[float, float]] = {  # closed intervals
    "ema_decay": (0.0, 1.0),
    "ema_epsilon": (0.0, 1.0),
    "commitment_beta": (0.0, 100.0),
    "dead_code_threshold": (0.0, 1e6),
    "prior_dropout": (0.0, 1.0),
    "prior_plan_threshold": (0.0, 1.0),
    "vqvae_lr": (0.0, 10.0),
    "prior_lr": (0.0, 10.0),
    "action_lr": (0.0, 10.0),
    "pair_min_gap_s": (0.0, 3600.0),
    "pair_max_gap_s": (0.0, 3600.0),  # or None: up to the episode's end
}
MAX_ACTION_HIDDEN_LAYERS = 16
# The prior's sequence holds 2 x side**2 codes and its attention grows with the square of that: the paper's 32x32
# grid is 2048 tokens.
MAX_LATENT_SIDE = 64


def check_field_values(config) -> None:
    """Raise ValueError naming the first field whose type or value is outside what a model can be built from."""
    check_int_fields(config, INT_RANGES)
    check_float_fields(config, FLOAT_RANGES, optional=("pair_max_gap_s",))
    for name in (
        "prior_copy_current",
        "prior_plan_keeps_rest",
        "prior_move_pointer",
        "prior_move_footprint",
        "vq_local_codes",
    ):
        if type(getattr(config, name)) is not bool:
            raise ValueError(f"{name} must be true or false, got {getattr(config, name)!r}")
    hidden = config.action_hidden_dims
    if (
        not isinstance(hidden, list | tuple)
        or len(hidden) > MAX_ACTION_HIDDEN_LAYERS
        or any(type(width) is not int or not 1 <= width <= 65536 for width in hidden)
    ):
        raise ValueError(
            f"action_hidden_dims must be at most {MAX_ACTION_HIDDEN_LAYERS} integers in [1, 65536], got {hidden!r}"
        )
    side = config.image_size // 2**config.vq_num_downsamples
    if side > MAX_LATENT_SIDE:
        raise ValueError(
            f"image_size / 2**vq_num_downsamples must be at most {MAX_LATENT_SIDE} codes a side, got "
            f"{config.image_size} / 2**{config.vq_num_downsamples} = {side}"
        )


PRESETS: dict[str, dict] = {
    # Appendix of the paper: 64x64x3 -> 32x32 codes, codebook 1024 x 256, EMA gamma 0.99, Adam 5e-4, batch 32;
    # prior 16 layers, 4 heads, width 512, feed-forward 2048, vocab 1024, Adam 2e-4, batch 32;
    # action MLP 2048 -> 256 -> 64 -> 4.
    "paper": dict(
        image_size=64,
        vq_num_downsamples=1,
        vq_hidden_channels=256,
        vq_res_channels=256,
        vq_num_res_blocks=2,
        vq_local_codes=False,
        codebook_size=1024,
        codebook_dim=256,
        prior_n_layer=16,
        prior_n_head=4,
        prior_n_embd=512,
        prior_ffn_dim=2048,
        prior_copy_current=False,
        prior_plan_cells=0,
        prior_move_radius=0,
        vqvae_lr=5e-4,
        prior_lr=2e-4,
        batch_size=32,
        action_code_channels=1,
        action_hidden_dims=[256, 64],
    ),
    # 64x64 -> 8x8 codes (cond + goal = 128 tokens), codebook 512 x 64, 4-layer width-128 prior: both stages
    # train on a 2-core CPU in minutes.
    "small": dict(
        image_size=64,
        vq_num_downsamples=3,
        vq_hidden_channels=64,
        vq_res_channels=32,
        vq_num_res_blocks=2,
        vq_local_codes=False,
        codebook_size=512,
        codebook_dim=64,
        prior_n_layer=4,
        prior_n_head=4,
        prior_n_embd=128,
        prior_ffn_dim=512,
        prior_copy_current=True,
        prior_plan_cells=0,
        prior_move_radius=0,
        vqvae_lr=1e-3,
        prior_lr=1e-3,
        batch_size=16,
        action_code_channels=16,
        action_hidden_dims=[256, 64],
    ),
}
# `small` with cell-local codes on 4-px cells (16x16 codes at 64 px) and a codebook of 1024, and a prior whose goal
# moves one object (up to 6 of its cells named) by up to 8 cells each way, its destination scored by a pointer over
# the cells the object would cover.
MOVE_GOAL = dict(
    vq_num_downsamples=2,
    vq_local_codes=True,
    codebook_size=1024,
    prior_plan_cells=6,
    prior_move_radius=8,
    prior_move_pointer=True,
    prior_move_footprint=True,
)
PRESETS["demo"] = {**PRESETS["small"], **MOVE_GOAL}
PRESETS["cpu"] = {**PRESETS["small"], **MOVE_GOAL}


@PreTrainedConfig.register_subclass("affordance")
@dataclass
class AffordanceConfig(PreTrainedConfig):
    """Hyper-parameters of the affordance model and its policy head.

    Args:
        stage: which part `forward` trains: "vqvae" (reconstruction), "prior" (p(z_goal | z_current)) or
            "action" (the goal-conditioned MLP head). Also records how far a saved checkpoint was trained.
        image_size: side of the square RGB input, in pixels.
        vq_num_downsamples: stride-2 convolutions in the encoder; codes are image_size / 2**n on a side.
        vq_hidden_channels / vq_res_channels / vq_num_res_blocks: encoder/decoder widths (van den Oord et al.).
        vq_local_codes: the encoder sees each code's own cell only (`vqvae.Encoder`), so unchanged parts of a scene
            keep their codes (no "flicker") and the prior's copy path can keep them; not in the paper.
        codebook_size / codebook_dim: number and size of codebook vectors.
        ema_decay, ema_epsilon: EMA codebook update (replaces the codebook loss) and its Laplace smoothing.
        commitment_beta: weight of the commitment term ||E(o) - sg[e]||^2.
        dead_code_threshold: codes whose EMA usage count falls below this are restarted from encoder outputs.
        prior_*: decoder-only Transformer over [current codes ; goal codes] in raster order.
        prior_copy_current: the prior's gated copy of the current code of each goal cell (see `prior.py`); not in
            the paper, which trains on far more scenes. On in `small`, where it is what makes goals keep the scene.
        prior_plan_cells: the prior's change plan (see `prior_plan.py`): it first names this many cells where the scene
            changes, then draws the goal codes; 0 (`paper`, `small`) turns it off. Not in the paper.
        prior_plan_threshold: a training pair's cell enters its plan when its mean absolute pixel change (images in
            [0, 1]) is at least this.
        prior_plan_keeps_rest: at sampling, every goal cell the sampled plan does not name keeps its current code
            (a sampling-time rule; training is the same either way).
        prior_move_radius: R > 0 makes the goal a move (see `prior_plan.py`): the plan names one object's cells and the
            prior then draws by how many whole cells, up to R each way, they move; the goal is the current codes with
            that object moved. Needs a plan and is meant for cell-local codes; the copy path and
            `prior_plan_keeps_rest` do not apply. 0 (`paper`, `small`) off. Not in the paper.
        prior_move_pointer: with a move goal, the offset's logits also point at the current cell the move would
            put the object on (`prior_plan.py`, destination pointer), so "onto that object" (a stack) is easy to learn.
            On in `demo` and `cpu`. Not in the paper.
        prior_move_footprint: with the destination pointer, an offset's pointer score is the mean over every cell
            the moved object would cover of that cell's score, not the score of the one cell its first named cell
            lands on, so "the whole object on that object" is what scores highest. On in `demo` and `cpu`.
        action_code_channels: each code's (frozen) codebook vector is projected to this many channels before the
            MLP; with 2 images x 32x32 codes x 1 (paper) or 2 x 8x8 x 16 (small) the MLP input is 2048 wide.
        action_hidden_dims: hidden layers of the action MLP (paper: 256, 64).
        action_head_type: "mlp", the paper's head on the frozen codebook vectors of o_t and o_g (`ActionHead`), or
            "keypoint", not in the paper: convolutions on the pixels of o_t and o_g, spatial soft-argmax keypoints,
            then the same MLP widths (`keypoint_head.KeypointActionHead`); or "keypoint_state", the keypoint head
            that also reads `observation.state` and outputs the end-effector target as an offset from where the
            hand is (`keypoint_head.StateKeypointActionHead`); or "spatial", spatial action maps: pick and place
            heatmaps over o_t and o_g that plan one push or pick-and-place primitive at a time, executed as a short
            sequence of position-mode waypoints (`spatial_head.SpatialActionHead`).
        action_conv_channels / action_keypoints: width of the keypoint head's convolutions and its keypoint count
            (the spatial head's U-Net width at full resolution).
        action_modes: action hypotheses of the keypoint_state head (1: one action, trained by MSE; K > 1: K actions
            and a classifier over them, trained winner-take-all, for goals several behaviours reach).
        action_ensemble: keypoint_state heads (of one action mode) initialized independently, trained on the same
            batches and acting on the mean of their chunks (`keypoint_head.StateKeypointEnsemble`, a deep
            ensemble); 1, one head. Not in the paper.
        action_chunk: actions the keypoint_state head predicts at once (action chunking, as in ACT): 1, one action
            per observation; k > 1, the next k actions, trained on the next k executed actions of the same episode
            (the last repeated past its end) and executed open loop, k steps, before `select_action` plans again.
        action_dim: size of the action (paper: delta xyz + gripper = 4).
        vqvae_lr / prior_lr / action_lr / batch_size: optimiser settings of each stage.
        image_key: the camera the model sees. Under `lerobot-train` the pre-processor centre-crops and resizes
            its frames to `image_size` and turns them into `observation.image` / `observation.goal_image`.
        dataset_fps: frame rate of the dataset `lerobot-train` reads (lerobot's delta indices count frames);
            checked against the dataset's metadata when the policy is built.
        pair_min_gap_s / pair_max_gap_s: the goal is a later frame of the same episode at least / at most this
            many seconds ahead (None: up to the episode's end); the paper's pairs are >= 1 s apart.
        pair_last_frame_goal: the goal is the episode's last frame instead (the paper's relabelling for the
            policy, o_g = o_T).
        pair_goal_candidates: under `lerobot-train`, the goal is drawn among this many candidate frames loaded
            ahead of each frame (`affordhub.data.relabel.goal_candidate_offsets`).
        imagine_goals: `select_action` pursues a goal sampled from the prior even when the observation has one.
        save_predicted_video: `lerobot-eval` writes the goals the prior imagined as predicted videos.
        action_mode: the Panda env's action mode the action head was trained in, "delta" or "position"
            (`affordhub.sim`); `affordhub eval` and `lerobot-eval` run the env in this mode and refuse another.
    """

    stage: str = "vqvae"
    preset: str = "small"  # the preset this config started from; `matching_preset()` says whether it still is one
    push_to_hub: bool = False  # lerobot's default (True) demands a repo_id; opt in explicitly

    # The defaults below are exactly PRESETS["small"] (a test checks it).
    image_size: int = 64
    vq_num_downsamples: int = 3
    vq_hidden_channels: int = 64
    vq_res_channels: int = 32
    vq_num_res_blocks: int = 2
    vq_local_codes: bool = False
    codebook_size: int = 512
    codebook_dim: int = 64
    ema_decay: float = 0.99
    ema_epsilon: float = 1e-5
    commitment_beta: float = 0.25
    dead_code_threshold: float = 1.0

    prior_n_layer: int = 4
    prior_n_head: int = 4
    prior_n_embd: int = 128
    prior_ffn_dim: int = 512
    prior_dropout: float = 0.0
    prior_copy_current: bool = True
    prior_plan_cells: int = 0
    prior_plan_threshold: float = 0.08
    prior_plan_keeps_rest: bool = False
    prior_move_radius: int = 0
    prior_move_pointer: bool = False
    prior_move_footprint: bool = False

    action_code_channels: int = 16
    action_hidden_dims: list[int] = field(default_factory=lambda: [256, 64])
    action_head_type: str = "mlp"
    action_conv_channels: int = 16
    action_keypoints: int = 16
    action_modes: int = 1
    action_ensemble: int = 1
    action_chunk: int = 1
    action_dim: int = 4
    action_mode: str = "delta"

    vqvae_lr: float = 1e-3
    prior_lr: float = 1e-3
    action_lr: float = 1e-3
    batch_size: int = 16

    # How lerobot-train cuts (current, goal) pairs from a LeRobot dataset (see `affordhub.data.relabel`).
    image_key: str = OBS_IMAGE
    dataset_fps: int = 10
    pair_min_gap_s: float = 1.0
    pair_max_gap_s: float | None = None
    pair_last_frame_goal: bool = False
    pair_goal_candidates: int = 8
    imagine_goals: bool = False
    save_predicted_video: bool = True

    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.IDENTITY,
            "STATE": NormalizationMode.IDENTITY,
            "ACTION": NormalizationMode.MIN_MAX,
        }
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.stage not in STAGES:
            raise ValueError(f"stage must be one of {STAGES}, got {self.stage!r}")
        check_field_values(self)
        if self.action_head_type not in ACTION_HEAD_TYPES:
            raise ValueError(f"action_head_type must be one of {ACTION_HEAD_TYPES}, got {self.action_head_type!r}")
        if self.action_chunk > 1 and self.action_head_type != "keypoint_state":
            raise ValueError(
                f"action_chunk {self.action_chunk} needs action_head_type 'keypoint_state', got {self.action_head_type!r}"
            )
        if self.action_ensemble > 1 and (self.action_head_type != "keypoint_state" or self.action_modes != 1):
            raise ValueError(
                f"action_ensemble {self.action_ensemble} needs action_head_type 'keypoint_state' with action_modes 1, "
                f"got {self.action_head_type!r} with {self.action_modes}"
            )
        if self.action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode must be one of {ACTION_MODES}, got {self.action_mode!r}")
        if self.image_size % (2**self.vq_num_downsamples) != 0:
            raise ValueError(
                f"image_size {self.image_size} is not divisible by 2**vq_num_downsamples = {2**self.vq_num_downsamples}"
            )
        if self.prior_n_embd % self.prior_n_head != 0:
            raise ValueError(f"prior_n_embd {self.prior_n_embd} is not divisible by prior_n_head {self.prior_n_head}")
        if self.prior_move_radius and not self.prior_plan_cells:
            raise ValueError("prior_move_radius needs a change plan: set prior_plan_cells > 0")
        if self.prior_move_pointer and not self.prior_move_radius:
            raise ValueError("prior_move_pointer needs a move goal: set prior_move_radius > 0")
        if self.prior_move_footprint and not self.prior_move_pointer:
            raise ValueError("prior_move_footprint needs the destination pointer: set prior_move_pointer=true")
        if self.prior_plan_cells > self.num_codes:
            raise ValueError(f"prior_plan_cells {self.prior_plan_cells} exceeds the {self.num_codes} codes of an image")
        self.pair_gap()  # validates the gap
        goal_candidate_offsets(self.pair_gap(), self.dataset_fps, self.pair_goal_candidates)

    def matching_preset(self) -> str | None:
        """The name of the preset whose every field this config has, or None (a custom size); the preset it started
        from comes first (`demo` and `cpu` are the same model)."""
        for name in sorted(PRESETS, key=lambda name: name != self.preset):
            if all(getattr(self, key) == value for key, value in PRESETS[name].items()):
                return name
        return None

    def preset_differences(self, preset: str | None = None) -> dict[str, tuple]:
        """{field: (this config's value, the preset's value)} for the fields where this config leaves `preset`
        (default: the preset it started from)."""
        values = PRESETS.get(preset or self.preset, {})
        return {key: (getattr(self, key), value) for key, value in values.items() if getattr(self, key) != value}

    def pair_gap(self) -> PairGap:
        """How a goal frame is chosen for a frame: the `pair_*` fields as a `PairGap`."""
        if self.pair_last_frame_goal:
            return PairGap.last()
        return PairGap.seconds(self.pair_min_gap_s, self.pair_max_gap_s)

    @staticmethod
    def pair_fields(gap: PairGap) -> dict:
        """The `pair_*` field values that describe `gap` (the inverse of `pair_gap`; a `start` gap has none)."""
        if gap.mode == "seconds":
            return {"pair_min_gap_s": gap.min_seconds, "pair_max_gap_s": gap.max_seconds, "pair_last_frame_goal": False}
        return {"pair_last_frame_goal": True} if gap.mode == "last" else {}

    @classmethod
    def from_preset(cls, preset: str, **overrides) -> AffordanceConfig:
        """Build a config from a named preset (a key of `PRESETS`); keyword arguments override single fields."""
        if preset not in PRESETS:
            raise ValueError(f"unknown preset {preset!r}; choose one of {sorted(PRESETS)}")
        return cls(**{"preset": preset, **PRESETS[preset], **overrides})

    def with_prior_from(self, other: AffordanceConfig) -> AffordanceConfig:
        """Return a copy of this config whose prior and action-head fields come from `other` (VQ-VAE fields kept)."""
        taken = {
            f.name: getattr(other, f.name) for f in dataclasses.fields(self) if f.name.startswith(("prior_", "action_"))
        }
        return dataclasses.replace(self, **taken, preset=other.preset, batch_size=other.batch_size)

    @property
    def action_head_trained(self) -> bool:
        """Whether the goal-conditioned action head was trained (`stage` "action"); only then can the policy act."""
        return self.stage == "action"

    @property
    def latent_size(self) -> int:
        """Side of the square grid of codes (image_size / 2**vq_num_downsamples)."""
        return self.image_size // (2**self.vq_num_downsamples)

    @property
    def num_codes(self) -> int:
        """Codes per image; the prior's sequence is twice this long (current codes, then goal codes)."""
        return self.latent_size**2

    @property
    def observation_delta_indices(self) -> list[int]:
        """Frames lerobot loads for each sample: the current one (0), then the goal candidates ahead of it."""
        return [0, *goal_candidate_offsets(self.pair_gap(), self.dataset_fps, self.pair_goal_candidates)]

    @property
    def drop_n_last_frames(self) -> int:
        """Frames at the end of each episode lerobot's sampler never draws: they have no goal far enough ahead."""
        gap = self.pair_gap()
        return gap.offsets(10**9, self.dataset_fps)[0] if gap.mode == "seconds" else 1

    @property
    def action_delta_indices(self) -> list[int] | None:
        """Actions lerobot loads with each frame: the next `action_chunk` (lerobot repeats the episode's last past
        its end), or only the current one (None) without chunking."""
        return list(range(self.action_chunk)) if self.action_chunk > 1 else None

    @property
    def reward_delta_indices(self) -> None:
        return None

    def get_optimizer_preset(self) -> AdamConfig:
        lr = {"vqvae": self.vqvae_lr, "prior": self.prior_lr, "action": self.action_lr}[self.stage]
        return AdamConfig(lr=lr, grad_clip_norm=1.0)

    def get_scheduler_preset(self) -> None:
        return None

    def validate_features(self) -> None:
        """The camera `image_key` must be an input (any size: the pre-processor crops and resizes it)."""
        if self.input_features and self.image_key not in self.image_features:
            raise ValueError(
                f"image_key {self.image_key!r} is not a camera of the inputs "
                f"({', '.join(self.image_features) or 'none'}); pass --policy.image_key=<one of them>"
            )

"""The learner's options, declared once: `affordhub explore`, `affordhub experiment table2` and `ExploreConfig`
(which holds them) all take them from here.

- `LearnerOptions`: the policy's head, its BC (relabelling, tuples, augmentation, batch, learning rate), the
  exploration noise and the goal redraws; the same for every explorer of a run.
- `ExplorationSizes`: how long the exploration runs and how often BC updates.
- `LEARNERS`: named `LearnerOptions` (`--learner NAME`: `spatial`, the default; `paper`; `push-rule-ablation`); a flag
  given beside `--learner` overrides its value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from affordhub.exploration.relabel import BC_TUPLES, RELABEL_STRATEGIES
from affordhub.exploration.waypoints import STACK_RADIUS, WAYPOINT_TARGETS
from affordhub.policies.affordance.configuration_affordance import ACTION_HEAD_TYPES
from affordhub.utils.options import option

NOISE_MODES = ("step", "chunk")  # a fresh Gaussian draw per executed action, or one per planned chunk
GOAL_REDRAWS = 4  # further draws for a goal that crowds another object (`LearnerOptions.goal_clearance`)


@dataclass(frozen=True)
class ExplorationSizes:
    """How long an exploration runs: N episodes of T actions, in rounds of K episodes then M BC updates."""

    episodes: int = option(100, "exploration episodes (the budget)", metavar="N")
    episode_steps: int = option(
        25, "T, position-mode actions per episode (0.5 s each; 25: an evaluation episode's)", metavar="T"
    )
    episodes_per_round: int = option(10, "K, episodes explored between two rounds of BC updates", metavar="K")
    updates_per_round: int = option(50, "M, BC updates after each round", metavar="M")


@dataclass(frozen=True)
class LearnerOptions:
    """How the policy acts, explores and learns; every explorer of a run shares them."""

    head: str = option(
        "mlp",
        "the policy's action head: mlp, the paper's (VQ code vectors -> MLP); keypoint (pixels -> spatial soft-argmax "
        "keypoints -> MLP; not in the paper); keypoint_state (the keypoint head that also reads observation.state, the "
        "hand's position and gripper, and targets an offset from the hand); spatial (pick and place heatmaps over o_t "
        "and o_g planning one push or pick-and-place primitive at a time, Transporter-style; not in the paper)",
        choices=ACTION_HEAD_TYPES,
    )
    action_chunk: int = option(
        1,
        "actions the keypoint_state head plans at once and executes open loop before planning again, trained on the "
        "next K actions of each episode (action chunking)",
        metavar="K",
    )
    action_ensemble: int = option(
        1,
        "keypoint_state heads initialized independently, trained on the same batches, acting on the mean of their "
        "chunks (a deep ensemble; not the paper's)",
        metavar="E",
        aliases=("--ensemble",),
    )
    relabel: str = option(
        "final",
        "hindsight goal for BC: the final frame (the paper's), a random later frame (GCSL), or the next frame (the "
        "spatial head: the frame after the primitive)",
        choices=RELABEL_STRATEGIES,
    )
    bc_tuples: str = option(
        "all",
        "the tuples BC draws from: all transitions (the paper's); contact, those whose action chunk moved an object in "
        "the simulator (privileged hindsight; all of them until the first contact); or waypoint, the starts of the "
        "waypoint chunks of --random-waypoint-prob (the exploration rule's moves, not the policy's noisy chunks)",
        choices=BC_TUPLES,
    )
    contact_threshold: float = option(
        0.005,
        "with --bc-tuples contact: an object moved more than this (m) during the chunk makes a contact",
        metavar="M",
    )
    contact_window: int = option(
        0, "with --bc-tuples contact: also the N transitions before each contact chunk, the approach", metavar="N"
    )
    bc_shift: int = option(
        0,
        "shift augmentation for pixel heads: each BC tuple's o_t and o_g shifted together by up to PX pixels and its "
        "action targets and state by the table distance that covers (not the paper's)",
        metavar="PX",
    )
    batch_size: int = option(128, "BC batch size")
    lr: float = option(1e-3, "BC learning rate")
    noise_std: float = option(0.5, "exploration noise: the std of the Gaussian added to the policy's actions")
    noise_mode: str = option(
        "step",
        "step: a fresh noise draw for every action; chunk: one draw per planned action chunk, added to all its "
        "waypoints (a displaced motion rather than jitter)",
        choices=NOISE_MODES,
    )
    random_waypoint_prob: float = option(
        0.0,
        "probability that a planned chunk is replaced by a waypoint chunk (--waypoint-targets; epsilon-greedy "
        "exploration); spatial head: that a primitive is a uniformly random one in the workspace",
        metavar="EPS",
    )
    waypoint_targets: str = option(
        "uniform",
        "where those chunks go: uniform, one random waypoint low over the objects, gripper open or closed at random; "
        "goal, a push of the object the goal image shows moved toward where it shows it, read from the two images (a "
        "uniform waypoint when the goal shows no move; a written rule, not the paper's); goal_pick, the same but a "
        "pick-and-place onto the other object when the goal shows it stacked there",
        choices=WAYPOINT_TARGETS,
    )
    heatmap_temperature: float = option(
        1.0,
        "spatial head: exploration samples each primitive from softmax(heatmap logits / this); with probability "
        "--random-waypoint-prob a uniformly random primitive instead",
    )
    goal_clearance: float = option(
        0.0,
        f"ours / cvae / pix2pix: draw a goal again (up to {GOAL_REDRAWS} times) while it puts the object it moves less "
        "than M metres from another object of the first frame but not on it, where a push runs into that object's "
        "side (not the paper's; 0: off)",
        metavar="M",
    )

    def __post_init__(self):
        problems = self.learner_problems()
        if problems:
            raise ValueError("; ".join(problems))

    def learner_problems(self) -> list[str]:
        """What is wrong with these options (empty when nothing is)."""
        problems = []
        if self.relabel not in RELABEL_STRATEGIES:
            problems.append(f"relabel must be one of {', '.join(RELABEL_STRATEGIES)}, got {self.relabel!r}")
        if self.bc_tuples not in BC_TUPLES:
            problems.append(f"bc_tuples must be one of {', '.join(BC_TUPLES)}, got {self.bc_tuples!r}")
        if not math.isfinite(self.contact_threshold) or self.contact_threshold <= 0:
            problems.append(f"contact_threshold must be a finite number > 0 (m), got {self.contact_threshold}")
        if self.contact_window < 0:
            problems.append(f"contact_window must be >= 0, got {self.contact_window}")
        if self.bc_shift < 0:
            problems.append(f"bc_shift must be >= 0 px, got {self.bc_shift}")
        elif self.bc_shift and self.head == "mlp":
            problems.append("bc_shift needs a pixel head (keypoint or keypoint_state), not the mlp head's code grids")
        if self.head not in ACTION_HEAD_TYPES:
            problems.append(f"head must be one of {', '.join(ACTION_HEAD_TYPES)}, got {self.head!r}")
        if self.action_chunk != 1 and (self.head != "keypoint_state" or not 1 <= self.action_chunk <= 64):
            problems.append(f"action_chunk must be 1, or 2 .. 64 with head keypoint_state; got {self.action_chunk}")
        if self.action_ensemble != 1 and (self.head != "keypoint_state" or not 1 <= self.action_ensemble <= 64):
            problems.append(
                f"action_ensemble must be 1, or 2 .. 64 with head keypoint_state; got {self.action_ensemble}"
            )
        if self.batch_size < 1:
            problems.append(f"batch_size must be >= 1, got {self.batch_size}")
        for name in ("noise_std", "heatmap_temperature"):
            if not math.isfinite(getattr(self, name)) or getattr(self, name) < 0:
                problems.append(f"{name} must be a finite number >= 0, got {getattr(self, name)}")
        if self.head == "spatial" and (self.bc_tuples != "all" or self.waypoint_targets != "uniform"):
            problems.append("the spatial head learns from every primitive: bc_tuples all, waypoint_targets uniform")
        if not math.isfinite(self.lr) or self.lr <= 0:
            problems.append(f"lr must be a finite number > 0, got {self.lr}")
        if self.noise_mode not in NOISE_MODES:
            problems.append(f"noise_mode must be one of {', '.join(NOISE_MODES)}, got {self.noise_mode!r}")
        if self.waypoint_targets not in WAYPOINT_TARGETS:
            problems.append(
                f"waypoint_targets must be one of {', '.join(WAYPOINT_TARGETS)}, got {self.waypoint_targets!r}"
            )
        if self.goal_clearance and not (math.isfinite(self.goal_clearance) and self.goal_clearance > STACK_RADIUS):
            problems.append(
                f"goal_clearance must be 0 (off) or a finite number > {STACK_RADIUS} m, got {self.goal_clearance}"
            )
        if not 0.0 <= self.random_waypoint_prob <= 1.0:
            problems.append(f"random_waypoint_prob must be in [0, 1], got {self.random_waypoint_prob}")
        return problems


PAPER = LearnerOptions()
# The default learner: spatial action maps (`SpatialActionHead`) trained by hindsight-relabelled cross-entropy on
# their own exploration (`affordhub.exploration.spatial`), a third of the primitives uniformly random.
SPATIAL = replace(
    PAPER,
    head="spatial",
    relabel="future",
    bc_shift=4,
    batch_size=16,
    noise_std=0.0,
    random_waypoint_prob=0.3,
)
LEARNERS = {
    "spatial": SPATIAL,
    # The paper's learner: the MLP head on the VQ codes, BC on every relabelled transition, Gaussian noise.
    "paper": PAPER,
    # The learner of the measured Table II (README.md): a chunked keypoint_state head, half of whose planned chunks
    # are replaced by the written push rule (`--waypoint-targets goal`), BC on those chunks only. An ablation: the
    # rule reads the goal image.
    "push-rule-ablation": replace(
        PAPER,
        head="keypoint_state",
        action_chunk=4,
        random_waypoint_prob=0.5,
        waypoint_targets="goal",
        bc_tuples="waypoint",
    ),
}


def learner_help() -> str:
    """`--learner`'s help: the recipes and what each sets apart from the paper's."""
    described = []
    for name, options in LEARNERS.items():
        changed = {k: v for k, v in vars(options).items() if v != getattr(PAPER, k)}
        settings = " ".join(f"--{k.replace('_', '-')} {v}" for k, v in changed.items())
        described.append(f"{name}" + (f" ({settings})" if settings else ""))
    return (
        "named learner options, a flag given beside it overrides its value: "
        + "; ".join(described)
        + " (default: spatial)"
    )

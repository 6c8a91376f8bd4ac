"""Exploration and hindsight learning with spatial action maps (`SpatialActionHead`): one primitive at a time.

Exploring (`explore_primitives`, an episode of `RolloutContext.run` when the policy's head plans primitives): at
each primitive the explorer, conditioned on the episode's goal image, either samples a primitive from its own
heatmaps at `heatmap_temperature` (the policy is the exploration), or, with probability `random_waypoint_prob`, a
uniformly random primitive in the workspace (goal-agnostic noise: kind, start and end pixel uniform over the
object area, height uniform); curiosity picks, among `curiosity_candidates` primitives sampled so, the one its ICM
predicts it knows least. The primitive runs as its `PRIMITIVE_STEPS` position-mode waypoints; the episode stores
every step (so the buffer, dataset export and statistics are those of every explorer) and, in its metadata, each
primitive's first step and its pixels (`primitives`).

Learning (`SpatialLearner`): the executed primitive's start and end pixels are the labels of (o_t -> o_g) for the
frame after it and every later primitive's first frame and the final one (`relabel="future"`, GCSL), or the final
frame only (`"final"`); cross-entropy on the heatmaps (`SpatialActionHead.loss`), with image and labels translated
together by up to `shift_px` pixels (Transporter's equivariance makes the shifted tuple a valid one). No rule reads
the goal image or the simulator's state to choose, filter or weight a primitive.
"""

from __future__ import annotations

import json

import numpy as np
import torch

from affordhub.exploration.augment import shift_images
from affordhub.exploration.buffer import EpisodeRecord
from affordhub.policies.affordance.spatial_head import KINDS, OVERHEAD, Primitives, waypoint_tensor
from affordhub.utils.images import to_float

WORKSPACE_MARGIN = 0.02  # m around the object area where random primitives start and end


def workspace_pixels(size: int) -> tuple[np.ndarray, np.ndarray]:
    """The (row, col) pixel box, low and high (inclusive), of the object area plus `WORKSPACE_MARGIN`."""
    from affordhub.sim.scene import OBJECT_AREA_HIGH, OBJECT_AREA_LOW

    corners = OVERHEAD.table_to_pixel(
        np.array([OBJECT_AREA_LOW - WORKSPACE_MARGIN, OBJECT_AREA_HIGH + WORKSPACE_MARGIN]), size
    )
    low = np.clip(np.floor(corners.min(0)), 0, size - 1).astype(int)
    high = np.clip(np.ceil(corners.max(0)), 0, size - 1).astype(int)
    return low, high


def random_primitive(rng: np.random.Generator, size: int) -> Primitives:
    """One uniformly random primitive in the workspace: kind, start and end pixel, height."""
    low, high = workspace_pixels(size)
    pixels = rng.integers(low, high + 1, (2, 2))
    kind = int(rng.integers(len(KINDS)))
    level = int(rng.integers(2)) if kind else 0
    return Primitives(
        torch.tensor([kind]),
        torch.from_numpy(pixels[:1]).long(),
        torch.from_numpy(pixels[1:]).long(),
        torch.tensor([level]),
    )


def primitive_encoding(plan: Primitives, size: int) -> torch.Tensor:
    """(B, 4) start and end pixels in [-1, 1] (row, col, row, col): a primitive as the ICM's action input."""
    pixels = torch.cat([plan.pick, plan.place], 1).float()
    return pixels / (size - 1) * 2.0 - 1.0


@torch.no_grad()
def explore_primitives(
    context, first: np.ndarray, goal_image: np.ndarray, metadata: dict, noise: np.random.Generator
) -> dict:
    """Run an episode from its first frame `first` toward `goal_image`, one primitive at a time, drawing its
    exploration noise from `noise` (the episode's action-noise stream); returns the arrays of its `EpisodeRecord`
    (frames, states, actions, object positions) and completes `metadata`."""
    from affordhub.exploration.world import step_and_record

    config, world, head = context.config, context.world, context.policy.action_head
    sampling = torch.Generator().manual_seed(int(noise.integers(2**62)))
    size = config.image_size
    goal = to_float(goal_image[None])
    frames, states, actions, positions = [first], [world.state()], [], [world.object_positions()]
    arrays = {"frames": frames, "states": states, "actions": actions, "positions": positions}
    primitives: list[dict] = []
    image, unstable = first, ""
    while len(actions) < config.episode_steps and not unstable:
        current = to_float(image[None])
        if config.random_waypoint_prob > 0 and noise.random() < config.random_waypoint_prob:
            plan, source = random_primitive(noise, size), "random"
        elif context.icm is not None:
            candidates = head.plan(
                current.expand(config.curiosity_candidates, -1, -1, -1),
                goal.expand(config.curiosity_candidates, -1, -1, -1),
                max(config.heatmap_temperature, 1e-3),
                sampling,
            )
            scores = context.icm.predicted_error(torch.from_numpy(image[None]), primitive_encoding(candidates, size))
            best = int(torch.argmax(scores))
            plan = Primitives(*(field[best : best + 1] for field in vars(candidates).values()))
            source = "curiosity"
        else:
            plan, source = head.plan(current, goal, config.heatmap_temperature, sampling), "policy"
        primitives.append({"t": len(actions), **plan.row(0), "source": source})
        for action in waypoint_tensor(plan, size)[0].numpy()[: config.episode_steps - len(actions)]:
            image, unstable = step_and_record(world, action, arrays, config.episode_steps)
            if unstable:
                break
    final = image
    if not unstable:
        final = world.finish()
        unstable = world.unstable()
    positions.append(world.object_positions())
    frames.append(final)
    states.append(world.state())
    metadata["unstable"] = unstable
    metadata["primitives"] = primitives
    metadata["random_primitives"] = sum(p["source"] == "random" for p in primitives)
    return {
        "frames": np.stack(frames),
        "states": np.stack(states).astype(np.float32),
        "actions": np.stack(actions),
        "object_positions": np.stack(positions).astype(np.float32),
    }


def primitive_frames(episode: EpisodeRecord) -> tuple[np.ndarray, Primitives]:
    """The frames at each primitive's start, then the final frame ((P + 1, S, S, 3)), and the primitives."""
    rows = episode.metadata.get("primitives")
    if not rows:
        raise ValueError(f"exploration episode {episode.index} records no primitives (not a spatial-head run)")
    starts = [int(row["t"]) for row in rows]
    if starts != sorted(starts) or starts[-1] >= episode.num_actions:
        raise ValueError(f"exploration episode {episode.index}: primitive starts {starts} do not fit its actions")
    return np.concatenate([episode.frames[starts], episode.frames[-1:]]), Primitives.from_rows(rows)


def curiosity_view(episode: EpisodeRecord) -> EpisodeRecord:
    """The episode as the ICM's transitions: frames at the primitives' starts (and the final one), primitive
    encodings as actions."""
    frames, plan = primitive_frames(episode)
    encodings = primitive_encoding(plan, frames.shape[1]).numpy().astype(np.float32)
    return EpisodeRecord(
        episode.index, frames, episode.codes[: len(frames)], episode.states[: len(frames)], encodings,
        episode.goal_image, episode.goal_codes, episode.object_positions, json.loads(json.dumps(episode.metadata)),
    )  # fmt: skip


def shift_labels(plan: Primitives, rows: torch.Tensor, cols: torch.Tensor, size: int) -> Primitives:
    """The primitives' pixels moved with their images (`augment.shift_images`), kept inside the image."""
    offset = torch.stack([rows, cols], 1)
    return Primitives(
        plan.kind, (plan.pick + offset).clamp(0, size - 1), (plan.place + offset).clamp(0, size - 1), plan.level
    )


class SpatialLearner:
    """Hindsight-relabelled cross-entropy training of a `SpatialActionHead` on the buffer's primitives.

    The interface of `learner.BehaviourCloning` (add, update, heldout_loss, head, optimizer), so the exploration
    loop, its state files and resume treat both alike. Batches are a pure function of the buffer and the generator.
    """

    def __init__(self, policy, lr: float, batch_size: int, relabel: str, shift_px: int = 0):
        from affordhub.exploration.relabel import RELABEL_STRATEGIES

        if relabel not in RELABEL_STRATEGIES:
            raise ValueError(f"unknown relabelling {relabel!r}; choose one of {', '.join(RELABEL_STRATEGIES)}")
        if not getattr(policy.action_head, "plans_primitives", False):
            raise ValueError("SpatialLearner trains a spatial head (action_head_type 'spatial')")
        self.policy, self.head = policy, policy.action_head
        self.head.requires_grad_(True)
        self.optimizer = torch.optim.Adam(self.head.parameters(), lr=lr)
        self.batch_size, self.relabel, self.shift_px = int(batch_size), relabel, int(shift_px)
        self._frames: list[torch.Tensor] = []  # per episode (P + 1, 3, S, S) uint8
        self._labels: list[Primitives] = []
        self._flat: tuple | None = None
        self.selected_tuples = 0  # every primitive is a tuple (the loop's report of filtered BC)

    def add(self, episode: EpisodeRecord) -> None:
        """Make an episode's primitives available to the updates."""
        frames, plan = primitive_frames(episode)
        self._frames.append(torch.from_numpy(frames).permute(0, 3, 1, 2).contiguous())
        self._labels.append(plan)
        self._flat = None

    def __len__(self) -> int:
        return sum(len(plan) for plan in self._labels)

    def _flattened(self):
        if self._flat is None:
            counts = torch.tensor([len(plan) for plan in self._labels])
            frame_offsets = torch.cumsum(counts + 1, 0) - (counts + 1)
            episode = torch.repeat_interleave(torch.arange(len(counts)), counts)
            step = torch.cat([torch.arange(int(n)) for n in counts])
            labels = Primitives(*(torch.cat([getattr(p, f) for p in self._labels]) for f in vars(self._labels[0])))
            self._flat = torch.cat(self._frames), frame_offsets[episode], step, counts[episode], labels
        return self._flat

    def relabelled_batch(self, generator: torch.Generator, batch_size: int | None = None):
        """(o_t, o_g, labels): uint8 (B, 3, S, S) twice and the primitives executed at o_t; o_g is a later frame of
        the same episode (`relabel`)."""
        frames, offsets, step, count, labels = self._flattened()
        flat = torch.randint(len(step), (batch_size or self.batch_size,), generator=generator)
        later = count[flat] - step[flat]  # boundary frames after o_t: the next primitives' starts and the final one
        if self.relabel == "final":
            goal_step = count[flat]
        elif self.relabel == "next":
            goal_step = step[flat] + 1
        else:
            goal_step = (
                step[flat] + 1 + (torch.rand(len(flat), generator=generator) * later).long().clamp(max=later - 1)
            )
        current = frames[offsets[flat] + step[flat]]
        goal = frames[offsets[flat] + goal_step]
        return current, goal, Primitives(*(getattr(labels, f)[flat] for f in vars(labels)))

    def batch_loss(self, generator: torch.Generator, batch_size: int | None = None, augment: bool = True) -> dict:
        """The head's losses on one relabelled batch (translated by up to `shift_px` pixels when `augment`)."""
        current, goal, labels = self.relabelled_batch(generator, batch_size)
        if augment and self.shift_px:
            shifts = torch.randint(-self.shift_px, self.shift_px + 1, (len(current), 2), generator=generator)
            rows, cols = shifts[:, 0], shifts[:, 1]
            current, goal = shift_images(current, rows, cols), shift_images(goal, rows, cols)
            labels = shift_labels(labels, rows, cols, current.shape[-1])
        return self.head.loss(current.float() / 255.0, goal.float() / 255.0, labels)

    def update(self, steps: int, generator: torch.Generator) -> float:
        """`steps` Adam steps; the mean loss (nan when the buffer is empty or `steps` < 1)."""
        if not self._labels or steps < 1:
            return float("nan")
        self.head.train()
        total = 0.0
        for _ in range(steps):
            loss = self.batch_loss(generator)["loss"]
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.optimizer.step()
            total += loss.item()
        self.head.eval()
        return total / steps

    def heldout_loss(self, episodes: list[EpisodeRecord], generator: torch.Generator, batches: int = 4) -> float:
        """The current head's loss on relabelled batches of `episodes` it has not trained on (no shift, no update);
        nan when none of them is usable."""
        probe = SpatialLearner(self.policy, 1.0, self.batch_size, self.relabel)
        for episode in episodes:
            if not episode.metadata.get("unstable"):
                probe.add(episode)
        if not probe._labels:
            return float("nan")
        with torch.no_grad():
            return sum(probe.batch_loss(generator, augment=False)["loss"].item() for _ in range(batches)) / batches


@torch.no_grad()
def next_frame_hits(head, episodes: list[EpisodeRecord], tolerance_px: int = 1) -> dict:
    """On (o_t -> the frame after the primitive) of `episodes`: how often the heatmaps' argmax start pixel (over
    both kinds) is the executed primitive's, and, given its kind and start pixel, the end pixel, within `tolerance_px`
    (Chebyshev)."""
    picks = places = total = 0
    for episode in episodes:
        frames, plan = primitive_frames(episode)
        images = torch.from_numpy(frames).permute(0, 3, 1, 2).float() / 255.0
        current, goal = images[:-1], images[1:]
        features = head.features(current, goal)
        pick_logits = head.pick_map(features)
        h, w = pick_logits.shape[-2:]
        pixel = pick_logits.logsumexp(1).flatten(1).argmax(1)
        predicted = torch.stack([pixel // w, pixel % w], 1)
        picks += int(((predicted - plan.pick).abs().amax(1) <= tolerance_px).sum())
        logits = head.place_map(features, plan.pick)
        logits = logits.masked_fill(~head.place_mask(plan.kind)[:, :, None, None], float("-inf"))
        second = logits.flatten(1).argmax(1) % (h * w)
        predicted = torch.stack([second // w, second % w], 1)
        places += int(((predicted - plan.place).abs().amax(1) <= tolerance_px).sum())
        total += len(plan)
    return {"pick": picks / max(total, 1), "place": places / max(total, 1), "transitions": total}

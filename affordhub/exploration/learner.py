"""Goal-conditioned behaviour cloning with hindsight relabelling on the replay buffer.

The policy is the affordance policy's head: the paper's (`ActionHead`: codebook vectors of o_t and o_g -> MLP ->
4-D action, on the frozen VQ-VAE of the affordance model), the pixel keypoint head (`KeypointActionHead`, the
images of o_t and o_g) or the keypoint head with the state (`StateKeypointActionHead`: also s_t, the end effector's
position and gripper opening recorded with o_t); only the head is trained, by MSE between its output and the
executed action (actions are position-mode targets in [-1, 1]; a state head with several action hypotheses uses its
own winner-take-all loss; with `action_chunk` k > 1 it regresses the next k executed actions of the trajectory).
Batches come from `sample_relabelled` with a generator seeded per round, so
training is a pure function of the buffer and the seed. `bc_tuples="contact"` draws them only from the contact
transitions (`relabel.contact_transitions`), `bc_tuples="waypoint"` only from the starts of the waypoint chunks
(`relabel.waypoint_chunk_transitions`); until the buffer holds one, from all transitions. A pixel head can train
on batches shifted on the table (`shift_px`, `augment.shift_scene`: images, state and targets moved together).
"""

from __future__ import annotations

import dataclasses

import torch
import torch.nn.functional as F
from torch import nn

from affordhub.exploration.augment import shift_scene
from affordhub.exploration.buffer import EpisodeRecord
from affordhub.exploration.relabel import (
    BC_TUPLES,
    action_chunk_indices,
    contact_transitions,
    sample_relabelled,
    waypoint_chunk_transitions,
)


def reset_parameters(module: nn.Module, seed: int) -> None:
    """Re-initialize every layer of `module` from `seed` (the untrained starting policy)."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        for layer in module.modules():
            if hasattr(layer, "reset_parameters") and layer is not module:
                layer.reset_parameters()


def use_action_head(policy, head_type: str, action_chunk: int = 1, action_ensemble: int = 1) -> None:
    """Give `policy` an action head of type `head_type` ("mlp", "keypoint" or "keypoint_state") predicting chunks of
    `action_chunk` actions (an ensemble of `action_ensemble` such heads), in its config too (an encoder folder may
    have been saved with another); a head of the right type, chunk and ensemble already there is kept."""
    from affordhub.policies.affordance.modeling_affordance import make_action_head

    wanted = {"action_head_type": head_type, "action_chunk": action_chunk, "action_ensemble": action_ensemble}
    if all(getattr(policy.config, name) == value for name, value in wanted.items()):
        return
    policy.config = dataclasses.replace(policy.config, **wanted)
    policy.action_head = make_action_head(policy.config).to(policy.device).eval()


class BehaviourCloning:
    """Relabelled BC of `policy.action_head` on the buffer's episodes: their code grids (the paper's head) or frames
    (a pixel head), and actions.

    `bc_tuples`: "all" draws tuples uniformly over every transition (the paper's); "contact" only over the transitions
    whose action chunk moved an object more than `contact_threshold` m, or that come at most `contact_window`
    transitions before one (`relabel.contact_transitions`); "waypoint" only over the starts of the waypoint chunks
    that the exploration rule executed (`relabel.waypoint_chunk_transitions`); over all transitions while there is
    none yet.

    `shift_px` > 0 (pixel heads only) trains on every batch translated on the table by up to that many pixels
    (`augment.shift_scene`), a fresh shift per tuple and update.
    """

    def __init__(
        self,
        policy,
        lr: float,
        batch_size: int,
        relabel: str,
        bc_tuples: str = "all",
        contact_threshold: float = 0.005,
        contact_window: int = 0,
        shift_px: int = 0,
    ):
        if bc_tuples not in BC_TUPLES:
            raise ValueError(f"bc_tuples must be one of {', '.join(BC_TUPLES)}, got {bc_tuples!r}")
        if shift_px and not policy.action_head.takes_pixels:
            raise ValueError("shift augmentation needs a pixel head (keypoint or keypoint_state), not code grids")
        self.policy = policy
        self.head = policy.action_head
        self.head.requires_grad_(True)  # a loaded policy trains only its `config.stage`'s part: here the head
        self.batch_size = int(batch_size)
        self.relabel = relabel
        self.optimizer = torch.optim.Adam(self.head.parameters(), lr=lr)
        self.takes_pixels = bool(self.head.takes_pixels)
        self.shift_px = int(shift_px)
        # Per episode: (T+1, h, w) int64 code grids, or (T+1, 3, S, S) uint8 frames for a pixel head.
        self._codes: list[torch.Tensor] = []
        self._actions: list[torch.Tensor] = []  # per episode (T, 4)
        self.takes_state = bool(getattr(self.head, "takes_state", False))
        self.action_chunk = int(policy.config.action_chunk)
        self._states: list[torch.Tensor] = []  # per episode (T+1, 4), for a head that reads the state
        self._flat_states: torch.Tensor | None = None
        self._flat_codes: torch.Tensor | None = None
        self._flat_actions: torch.Tensor | None = None
        self.bc_tuples, self.contact_threshold, self.contact_window = bc_tuples, contact_threshold, contact_window
        self._selected: list[torch.Tensor] = []  # per episode (T,) bool: the tuples BC draws from, unless "all"
        self._flat_selected: torch.Tensor | None = None

    @property
    def selected_tuples(self) -> int:
        """How many transitions of the buffer BC may draw from under `bc_tuples` "contact" or "waypoint" (0 with
        "all", and while none qualifies: then it draws from all)."""
        return int(sum(int(mask.sum()) for mask in self._selected))

    def add(self, episode: EpisodeRecord) -> None:
        """Make an episode's transitions available to the updates."""
        if self.takes_pixels:
            self._codes.append(torch.from_numpy(episode.frames).permute(0, 3, 1, 2).contiguous())
        else:
            self._codes.append(torch.from_numpy(episode.codes.astype("int64")))
        self._actions.append(torch.from_numpy(episode.actions.astype("float32")))
        self._states.append(torch.from_numpy(episode.states.astype("float32")))
        if self.bc_tuples == "contact":
            mask = contact_transitions(
                episode.object_positions, self.action_chunk, self.contact_threshold, self.contact_window
            )
            self._selected.append(torch.from_numpy(mask))
        elif self.bc_tuples == "waypoint":
            try:
                mask = waypoint_chunk_transitions(episode.metadata.get("chunk_starts"), episode.num_actions)
            except ValueError as error:
                raise ValueError(f"exploration episode {episode.index}: {error}") from None
            self._selected.append(torch.from_numpy(mask))
        self._flat_codes = self._flat_actions = self._flat_states = self._flat_selected = None

    def _flat(self):
        if self._flat_codes is None:
            self._flat_codes = torch.cat(self._codes)
            self._flat_actions = torch.cat(self._actions)
            self._flat_states = torch.cat(self._states)
            self._lengths = torch.tensor([len(a) for a in self._actions])
            frames = torch.tensor([len(c) for c in self._codes])
            self._frame_offsets = torch.cumsum(frames, 0) - frames
            self._action_offsets = torch.cumsum(self._lengths, 0) - self._lengths
            if self._selected:  # flat indices of the selected transitions; None (draw from all) while there is none
                selected = torch.cat(self._selected).nonzero().flatten()
                self._flat_selected = selected if selected.numel() else None
        return self._flat_codes, self._flat_actions

    def relabelled_batch(
        self, generator: torch.Generator
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """One relabelled batch: o_t, its goal o_g from the same episode, the actions a_t .. a_{t+k-1} (B, k, 4) of
        the same episode (k = `action_chunk`, the last repeated past the episode's end) and s_t (B, 4), the state
        recorded with o_t; o_t and o_g are code grids (B, h, w), or uint8 frames (B, 3, S, S) for a pixel head."""
        codes, actions = self._flat()
        episode, t, goal_t = sample_relabelled(
            self._lengths, self.batch_size, self.relabel, generator, transitions=self._flat_selected
        )
        current_index = self._frame_offsets[episode] + t
        goal = codes[self._frame_offsets[episode] + goal_t]
        chunk = self._action_offsets[episode][:, None] + action_chunk_indices(
            t, self._lengths[episode], self.action_chunk
        )
        return codes[current_index], goal, actions[chunk], self._flat_states[current_index]

    def batch_loss(self, generator: torch.Generator) -> torch.Tensor:
        """The MSE of one relabelled batch."""
        current, goal, target, state = self.relabelled_batch(generator)
        if self.shift_px:
            current, goal, state, target = shift_scene(current, goal, state, target, self.shift_px, generator)
        if self.takes_pixels:
            images = (current.float() / 255.0, goal.float() / 255.0)
            if self.takes_state:  # the head's own loss (action chunks; several hypotheses train winner-take-all)
                return self.head.loss(*images, state, target)
            return F.mse_loss(self.head(*images), target[:, 0])
        vectors = self.policy.vqvae.code_vectors
        predicted = self.head(vectors(current).detach(), vectors(goal).detach())
        return F.mse_loss(predicted, target[:, 0])

    def heldout_loss(self, episodes: list[EpisodeRecord], generator: torch.Generator, batches: int = 4) -> float:
        """The current head's BC loss on `batches` relabelled batches from `episodes` it has not trained on (the
        same tuple selection, no shift, no update): on a round's fresh episodes, how the policy generalises.
        nan when none of them is usable."""
        probe = BehaviourCloning(
            self.policy, 1.0, self.batch_size, self.relabel, self.bc_tuples, self.contact_threshold, self.contact_window
        )
        for episode in episodes:
            if not episode.metadata.get("unstable"):
                probe.add(episode)
        if not probe._codes:
            return float("nan")
        with torch.no_grad():
            return sum(probe.batch_loss(generator).item() for _ in range(batches)) / batches

    def update(self, steps: int, generator: torch.Generator) -> float:
        """`steps` Adam steps on relabelled batches; the mean loss (nan when there is nothing to learn from)."""
        if not self._codes or steps < 1:
            return float("nan")
        self.head.train()
        total = 0.0
        for _ in range(steps):
            loss = self.batch_loss(generator)
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.optimizer.step()
            total += loss.item()
        self.head.eval()
        return total / steps

"""One exploration episode: pick a goal, roll out the current policy with exploration noise, retreat, record.

Explorers (the rows of the experiment; everything else is shared):
- `ours`, `cvae`, `pix2pix`: a goal image sampled from the goal model for the first frame o_1
  (`affordhub.goals.load_goal_sampler`);
- `oracle`: a really reachable configuration of the same scene rendered by the simulator (`world.draw_oracle_goal`);
- `none`: no goal (the policy's goal input is o_1 itself), noise only;
- `curiosity`: no goal either; each step executes the candidate action with the highest predicted ICM
  forward error (`curiosity.ICM`).

Exploration noise, the same for every explorer (`LearnerOptions`, `options.py`): each executed action is the policy's plus
N(0, noise_std^2), drawn per action (`noise_mode="step"`) or once per planned action chunk and added to all its
waypoints (`"chunk"`, a displaced motion rather than jitter); and with probability `random_waypoint_prob` a planned
chunk is replaced by a waypoint chunk (epsilon-greedy on chunks, `waypoints.py`): one random waypoint low over the
objects (`waypoint_targets="uniform"`), or a push of the object that the goal image shows moved toward where it
shows it (`"goal"`; a random waypoint when the goal shows no move), and with `"goal_pick"` a pick-and-place onto
the other object when the goal shows it stacked there.

Every episode draws its scene, goal and noise from `(seed, episode index)` alone, and the policy weights are
those at the start of its round, so an episode is the same whichever process runs it. The goal models sample the
goals of a whole round in one batched call (`RolloutContext.round_goals`: the round's first frames, each with its
episode's own random stream), always over all the round's episodes, so a goal does not depend on which process
asked for it or on which of the round's episodes a resumed run still has to explore.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass

import numpy as np
import torch

from affordhub.exploration.buffer import EpisodeRecord
from affordhub.exploration.options import GOAL_REDRAWS, ExplorationSizes, LearnerOptions
from affordhub.exploration.relabel import BC_TUPLE_DEFAULTS
from affordhub.exploration.waypoints import (
    crowds_another_object,
    current_position,
    goal_place_chunk,
    goal_push,
    goal_push_chunk,
    random_waypoint_chunk,
    stack_base,
)
from affordhub.utils.images import to_float, to_uint8

GOAL_MODEL_METHODS = ("ours", "cvae", "pix2pix")
METHODS = (*GOAL_MODEL_METHODS, "oracle", "none", "curiosity")
ENCODE_BATCH = 4  # frames per encoder call after an episode (`RolloutContext._encode_frames`)
# The options added after the first runs, at what a run made before each of them did: a `run.json` (or an
# experiment's settings) without one of these keys is read with its value here.
OPTIONS_BEFORE_THEY_EXISTED = {
    "head": "mlp",
    "action_chunk": 1,
    "action_ensemble": 1,
    "noise_std": 0.5,
    "noise_mode": "step",
    "random_waypoint_prob": 0.0,
    "waypoint_targets": "uniform",
    **BC_TUPLE_DEFAULTS,
    "bc_shift": 0,
    "goal_clearance": 0.0,
    "batch_size": 128,  # in every run.json; in an experiment's settings since they record all `LearnerOptions`
    "lr": 1e-3,
    "heatmap_temperature": 1.0,
}


@dataclass(frozen=True, kw_only=True)
class ExploreConfig(LearnerOptions, ExplorationSizes):
    """Everything that determines an exploration run (saved as `run.json`; a resume must match it): the explorer,
    its models, the run's sizes (`ExplorationSizes`) and the learner's options (`LearnerOptions`)."""

    method: str
    encoder: str  # affordance policy folder / repo: its VQ-VAE is the policy's image encoder, its head the policy
    goal_model: str = ""  # goal sampler folder / repo for ours / cvae / pix2pix
    seed: int = 0
    temperature: float = 1.0
    curiosity_candidates: int = 16
    curiosity_updates_per_round: int = 50
    image_size: int = 64

    def __post_init__(self):
        problems = self.learner_problems()
        if self.method not in METHODS:
            problems.append(f"unknown method {self.method!r}; choose one of {', '.join(METHODS)}")
        if self.method in GOAL_MODEL_METHODS and not self.goal_model:
            problems.append(f"method {self.method} needs a goal model path")
        if self.bc_shift > self.image_size // 4:
            problems.append(f"bc_shift must be in 0 .. {self.image_size // 4} px, got {self.bc_shift}")
        for name in ("episodes", "episode_steps", "episodes_per_round", "curiosity_candidates"):
            if getattr(self, name) < 1:
                problems.append(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("updates_per_round", "curiosity_updates_per_round"):
            if getattr(self, name) < 0:
                problems.append(f"{name} must be >= 0, got {getattr(self, name)}")
        if not math.isfinite(self.temperature) or self.temperature < 0:
            problems.append(f"temperature must be a finite number >= 0, got {self.temperature}")
        if self.goal_clearance and self.method not in GOAL_MODEL_METHODS:
            problems.append(f"goal_clearance redraws a goal model's goals; method {self.method} samples none")
        if problems:
            raise ValueError("; ".join(problems))

    @classmethod
    def of(cls, sizes: ExplorationSizes, learner: LearnerOptions, **explorer) -> ExploreConfig:
        """The config of `explorer`'s fields (method, encoder, ...) with `sizes` and `learner`."""
        return cls(**vars(sizes), **vars(learner), **explorer)

    @property
    def num_rounds(self) -> int:
        """Rounds of K episodes then M updates (the last may hold fewer episodes)."""
        return -(-self.episodes // self.episodes_per_round)

    def round_episodes(self, round_index: int) -> range:
        """Episode indices explored in round `round_index`."""
        start = round_index * self.episodes_per_round
        return range(start, min(start + self.episodes_per_round, self.episodes))

    def to_dict(self) -> dict:
        """JSON-ready fields."""
        return dataclasses.asdict(self)


def episode_rng(seed: int, index: int, stream: int) -> np.random.Generator:
    """The random stream `stream` of episode `index` (0 scene, 1 goal, 2 action noise, 3 goal-model sampling)."""
    return np.random.default_rng([seed, index, stream])


def goal_generator(seed: int, index: int) -> torch.Generator:
    """The torch generator episode `index`'s goal is sampled with (its row of the round's batched call)."""
    return torch.Generator().manual_seed(int(episode_rng(seed, index, 3).integers(2**62)))


@dataclass(frozen=True)
class SampledGoal:
    """A goal model's goal for one episode: the first frame it was sampled for, the goal image and its VQ codes."""

    first_frame: np.ndarray  # uint8 (S, S, 3), o_1
    image: np.ndarray  # uint8 (S, S, 3)
    codes: np.ndarray  # int64 (h, w), the encoder's codes of `image`
    draws: int = 1  # how many goals were sampled for the episode (more than one: `ExploreConfig.goal_clearance`)


class RolloutContext:
    """What a process needs to run episodes: the scene, the encoder + policy head, the goal model, the ICM."""

    def __init__(self, config: ExploreConfig):
        from affordhub.exploration.learner import use_action_head
        from affordhub.exploration.world import ExplorationWorld
        from affordhub.policies.affordance import AffordancePolicy

        self.config = config
        self.policy = AffordancePolicy.from_pretrained(config.encoder)
        use_action_head(self.policy, config.head, config.action_chunk, config.action_ensemble)
        self.world = ExplorationWorld(config.image_size)
        self.sampler = None
        if config.method in GOAL_MODEL_METHODS:
            from affordhub.goals import load_goal_sampler

            self.sampler = load_goal_sampler(config.goal_model)
            if self.sampler.image_size != config.image_size:
                raise ValueError(
                    f"{config.goal_model}: goal model takes {self.sampler.image_size}px images, "
                    f"the policy {config.image_size}px"
                )
        self.icm = None
        if config.method == "curiosity":
            from affordhub.exploration.curiosity import ICM

            self.icm = ICM(config.image_size)
            self.icm.eval()
        self._goals: tuple[int, dict[int, SampledGoal]] | None = None  # the last round's goals (round, goals)

    def set_weights(self, head_state: dict[str, torch.Tensor], icm_state: dict[str, torch.Tensor] | None) -> None:
        """Load the policy head (and ICM) of the current round."""
        self.policy.action_head.load_state_dict(head_state)
        if self.icm is not None and icm_state is not None:
            self.icm.load_state_dict(icm_state)

    def close(self) -> None:
        """Release the simulators."""
        self.world.close()

    def _encode_frames(self, frames: list[np.ndarray]) -> torch.Tensor:
        """The encoder's codes of `frames` (N, h, w), `ENCODE_BATCH` frames per call: the fastest batch on one core
        (a larger one spills the quantizer's distances out of the cache), and codes equal to one frame's at a time."""
        batches = [np.stack(frames[i : i + ENCODE_BATCH]) for i in range(0, len(frames), ENCODE_BATCH)]
        return torch.cat([self.policy.encode(to_float(batch)) for batch in batches])

    @torch.no_grad()
    def round_goals(self, round_index: int) -> dict[int, SampledGoal]:
        """The goal-model goals of every episode of round `round_index`, sampled in one batched call.

        Each episode's first frame is rendered (the scene reset its episode will start from) and its row draws from
        its own generator (`goal_generator`), so each goal is what sampling that episode alone would give, up to
        the float rounding of the batched network; the batch is always the whole round, so it is exactly the same
        goal whoever asks and whenever. With `goal_clearance`, the goals that crowd another object
        (`waypoints.crowds_another_object`) are drawn again from their episodes' streams, all of them in one call,
        up to `GOAL_REDRAWS` times; the last draw is kept.
        """
        from affordhub.exploration.world import draw_scene

        config = self.config
        if self.sampler is None:
            raise ValueError(f"method {config.method} samples no goals from a goal model")
        indices = list(config.round_episodes(round_index))
        if not indices:
            raise ValueError(f"round {round_index} is not in a run of {config.num_rounds} rounds")
        firsts = np.stack([self.world.reset(draw_scene(episode_rng(config.seed, i, 0))) for i in indices])
        generators = [goal_generator(config.seed, i) for i in indices]
        images = self._sample_goals(firsts, generators)
        draws = np.ones(len(indices), dtype=int)
        crowded = list(range(len(indices))) if config.goal_clearance else []
        for _ in range(GOAL_REDRAWS):
            crowded = [j for j in crowded if crowds_another_object(firsts[j], images[j], config.goal_clearance)]
            if not crowded:
                break
            images[crowded] = self._sample_goals(firsts[crowded], [generators[j] for j in crowded])
            draws[crowded] += 1
        codes = self.policy.encode(to_float(images)).numpy()
        return {
            i: SampledGoal(first, image, code, int(n))
            for i, first, image, code, n in zip(indices, firsts, images, codes, draws)
        }

    def _sample_goals(self, firsts: np.ndarray, generators: list[torch.Generator]) -> np.ndarray:
        """One goal image per first frame (uint8 (B, S, S, 3)), row j drawn from `generators[j]`."""
        goals = self.sampler.sample_goals(
            to_float(firsts), num_samples=1, temperature=self.config.temperature, generator=generators
        )
        return to_uint8(goals[:, 0])

    def goal_for(self, index: int) -> SampledGoal:
        """Episode `index`'s goal-model goal (its round's goals are sampled on the first request and kept)."""
        round_index = index // self.config.episodes_per_round
        if self._goals is None or self._goals[0] != round_index:
            self._goals = (round_index, self.round_goals(round_index))
        return self._goals[1][index]

    def _noisy_action(self, image: np.ndarray, mean: np.ndarray, noise: np.random.Generator) -> np.ndarray:
        """`mean` plus one N(0, noise_std^2) draw, clipped to [-1, 1]; with curiosity, the best of
        `curiosity_candidates` draws by the ICM's predicted forward error on `image`."""
        config = self.config
        if self.icm is None:
            return np.clip(mean + noise.normal(0.0, config.noise_std, 4), -1.0, 1.0)
        candidates = np.clip(mean + noise.normal(0.0, config.noise_std, (config.curiosity_candidates, 4)), -1, 1)
        scores = self.icm.predicted_error(torch.from_numpy(image[None]), torch.from_numpy(candidates).float())
        return candidates[int(torch.argmax(scores))]

    @torch.no_grad()
    def run(self, index: int, goal: SampledGoal | None = None) -> EpisodeRecord:
        """Explore episode `index` with the weights set by `set_weights`.

        `goal`: the episode's goal-model goal from `round_goals` (sampled here with its round when not given).
        """
        from affordhub.exploration.world import draw_oracle_goal, draw_scene, step_and_record

        config, world = self.config, self.world
        if config.method in GOAL_MODEL_METHODS and goal is None:  # before the reset: it resets the scene
            goal = self.goal_for(index)
        scene = draw_scene(episode_rng(config.seed, index, 0))
        first = world.reset(scene)
        metadata: dict = {
            "method": config.method,
            "seed": config.seed,
            "episode_index": index,
            "round": index // config.episodes_per_round,
            "noise_std": config.noise_std,
            "noise_mode": config.noise_mode,
            "random_waypoint_prob": config.random_waypoint_prob,
            "waypoint_targets": config.waypoint_targets,
            "objects": [
                {"name": o.name, "shape": o.shape, "color": o.color, "half_size": o.half_size} for o in scene.objects
            ],
        }
        oracle_positions = np.full_like(scene.positions, np.nan, dtype=np.float32)
        goal_codes = None
        if config.method in GOAL_MODEL_METHODS:
            if not np.array_equal(goal.first_frame, first):
                raise RuntimeError(f"episode {index}: its goal was sampled for another first frame")
            goal_image, goal_codes = goal.image, torch.from_numpy(goal.codes[None])
            metadata["goal_sampler"] = {
                "type": config.method,
                "source": config.goal_model,
                "temperature": config.temperature,
                "goal_clearance": config.goal_clearance,
                "draws": goal.draws,
            }
        elif config.method == "oracle":
            oracle = draw_oracle_goal(episode_rng(config.seed, index, 1), scene)
            goal_image = world.render_configuration(oracle.positions, oracle.yaws)
            oracle_positions = oracle.positions.astype(np.float32)
            metadata["goal_sampler"] = {
                "type": "oracle",
                "behaviour": oracle.behaviour,
                "object_index": oracle.object_index,
                "other_index": oracle.other_index,
            }
        else:
            goal_image = first.copy()
            metadata["goal_sampler"] = {"type": config.method, "note": "no goal: the goal input is o_1"}
        metadata["oracle_goal_positions"] = oracle_positions.tolist()
        goal_tensor = to_float(goal_image[None])
        if goal_codes is None:
            goal_codes = self.policy.encode(goal_tensor)
        if getattr(self.policy.action_head, "plans_primitives", False):
            from affordhub.exploration.spatial import explore_primitives

            arrays = explore_primitives(self, first, goal_image, metadata, episode_rng(config.seed, index, 2))
            return EpisodeRecord(
                index=index,
                codes=self._encode_frames(list(arrays["frames"])).numpy().astype(np.int16),
                goal_image=goal_image,
                goal_codes=goal_codes[0].numpy().astype(np.int16),
                metadata=json.loads(json.dumps(metadata)),
                **arrays,
            )
        noise = episode_rng(config.seed, index, 2)
        push = goal_push(first, goal_image) if config.waypoint_targets != "uniform" else None
        pushed_xy = None if push is None else push.start_xy
        base = stack_base(first, push) if push is not None and config.waypoint_targets == "goal_pick" else None
        metadata["goal_push"] = None if push is None else push.to_dict()
        metadata["goal_stack_base"] = None if base is None else base.tolist()

        frames, codes, states, actions = [first], [], [world.state()], []
        # The paper's head acts on the codes of o_t, so they are encoded step by step; a pixel head acts on the image
        # and its episode's frames are encoded after it, a few per call (`_encode_frames`).
        encode_each_step = not self.policy.action_head.takes_pixels
        positions = [world.object_positions()]
        arrays = {"frames": frames, "states": states, "actions": actions, "positions": positions}
        image = first
        unstable = ""
        planned: list[np.ndarray] = []  # the rest of the current action chunk, executed open loop (plus noise)
        chunk_noise = None  # noise_mode "chunk": the current chunk's one draw, (4,)
        random_chunk, random_chunks, push_chunks, place_chunks = False, 0, 0, 0
        # [t, "policy" | "waypoint" | "goal_push" | "goal_place"] wherever the policy would plan a chunk
        chunk_starts: list[list] = []
        for _ in range(config.episode_steps):
            image_tensor = to_float(image[None])
            current = None
            if encode_each_step:
                current = self.policy.encode(image_tensor)
                codes.append(current[0])
            if not planned:
                state = torch.from_numpy(states[-1][None])
                chunk = self.policy._action_chunk(current, goal_codes, image_tensor, goal_tensor, state)[0]
                planned = list(chunk.numpy().astype(np.float64))
                # Epsilon-greedy on chunks: the whole chunk becomes a waypoint chunk instead (no noise added).
                random_chunk = config.random_waypoint_prob > 0 and noise.random() < config.random_waypoint_prob
                source, length = "policy", len(planned)
                if random_chunk and base is not None:
                    pushed_xy = current_position(image, push, pushed_xy)
                    planned = goal_place_chunk(pushed_xy, base)
                    place_chunks += 1
                    source = "goal_place"
                elif random_chunk and push is not None:
                    pushed_xy = current_position(image, push, pushed_xy)
                    planned = goal_push_chunk(noise, push, pushed_xy, len(planned))
                    push_chunks += 1
                    source = "goal_push"
                elif random_chunk:
                    planned = random_waypoint_chunk(noise, len(planned))
                    random_chunks += 1
                    source = "waypoint"
                elif config.noise_mode == "chunk":
                    chunk_noise = self._noisy_action(image, planned[0], noise) - planned[0]
                # A waypoint chunk longer than the policy's: it would have planned again every `length` steps (a
                # start only where those `length` steps all lie within this chunk).
                chunk_starts += [[len(actions) + k, source] for k in range(0, len(planned) - length + 1, length)]
            mean = planned.pop(0)
            if random_chunk:
                action = mean
            elif config.noise_mode == "chunk":
                action = np.clip(mean + chunk_noise, -1.0, 1.0)
            else:
                action = self._noisy_action(image, mean, noise)
            image, unstable = step_and_record(world, action, arrays, config.episode_steps)
            if unstable:
                break
        # Frames, states (and codes, step by step) now hold o_1 .. o_T (fewer if the simulation went unstable); then
        # the final frame.
        if not unstable:
            final = world.finish()
            unstable = world.unstable()
        else:
            final = image
        positions.append(world.object_positions())
        frames.append(final)
        states.append(world.state())
        codes = (
            torch.stack([*codes, *self._encode_frames([final])]) if encode_each_step else self._encode_frames(frames)
        )
        metadata["unstable"] = unstable
        metadata["random_waypoint_chunks"] = random_chunks
        metadata["goal_push_chunks"] = push_chunks
        metadata["goal_place_chunks"] = place_chunks
        metadata["chunk_starts"] = [start for start in chunk_starts if start[0] < len(actions)]
        return EpisodeRecord(
            index=index,
            frames=np.stack(frames),
            codes=codes.numpy().astype(np.int16),
            states=np.stack(states).astype(np.float32),
            actions=np.stack(actions),
            goal_image=goal_image,
            goal_codes=goal_codes[0].numpy().astype(np.int16),
            object_positions=np.stack(positions).astype(np.float32),
            metadata=json.loads(json.dumps(metadata)),
        )

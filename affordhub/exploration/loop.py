"""The exploration loop: K episodes with the current policy, then M relabelled BC updates, repeated.

    from affordhub.exploration import ExploreConfig, explore
    result = explore(ExploreConfig(method="ours", encoder="runs/prior/policy", goal_model="runs/prior/policy",
                                   episodes=200), out="runs/explore_ours", workers=2)
    result.policy_dir   # a normal policy folder: affordhub eval --policy runs/explore_ours/policy

Run folder:
    run.json                 the ExploreConfig (a resume must match it)
    episodes/episode_*.npz   the replay buffer, one atomic file per episode (`buffer.EpisodeRecord`)
    state/                   after each round: policy head, ICM, optimizers (safetensors), round metrics
    snapshots/episodes_N/    policy folders at the requested episode counts (learning curves)
    worker_weights/          while exploring with workers: the current round's weights they read
    policy/                  the final policy folder (with its model card)
    metrics.jsonl            one line per round

Kill-safety: every file is written to a temporary name and renamed; the state of round r is complete before
round r+1 starts. `resume=True` reloads the last complete round and the episodes already explored in the next
one (they depend only on the seed and that round's weights), so a resumed run ends with exactly the buffer and
policy of an uninterrupted one. Torch runs single-threaded in every process, so `workers` changes nothing but
the speed.
"""

from __future__ import annotations

import json
import shutil
import tempfile
import time
from concurrent.futures import Future
from dataclasses import dataclass, field
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file

from affordhub.errors import AffordhubError
from affordhub.exploration.buffer import EpisodeRecord, episode_path
from affordhub.exploration.rollout import (
    GOAL_MODEL_METHODS,
    OPTIONS_BEFORE_THEY_EXISTED,
    ExploreConfig,
    RolloutContext,
    SampledGoal,
)
from affordhub.utils.files import (
    fresh_staging_folder,
    prepare_output_dir,
    publish_folder,
    recover_folder,
    write_json_atomic,
    write_text_atomic,
)
from affordhub.utils.pool import one_math_thread, spawn_pool, start_all_workers
from affordhub.utils.weights import load_weights

STATE_DIR = "state"
RUN_FILE = "run.json"
WORKER_WEIGHTS_DIR = "worker_weights"


class ExploreError(AffordhubError, ValueError):
    """An exploration run that cannot start or resume (bad options, a run folder in the way)."""


@dataclass
class ExploreResult:
    """Where an exploration run's outputs are and its per-round metrics."""

    out_dir: Path
    policy_dir: Path
    config: ExploreConfig
    history: list[dict] = field(default_factory=list)
    snapshots: dict[int, Path] = field(default_factory=dict)
    elapsed_s: float = 0.0


# -- worker processes -----------------------------------------------------------------------------
_context: RolloutContext | None = None
_weights_file: str | None = None  # the round weights the worker's context holds


def _init_worker(config: ExploreConfig) -> None:
    global _context
    torch.set_num_threads(1)
    _context = RolloutContext(config)


def _run_in_worker(index: int, goal: SampledGoal | None, weights_file: str) -> EpisodeRecord:
    global _weights_file
    if weights_file != _weights_file:  # a new round: read its weights once
        _context.set_weights(*_split_weights(load_file(weights_file)))
        _weights_file = weights_file
    return _context.run(index, goal)


def _split_weights(tensors: dict[str, torch.Tensor]) -> tuple[dict, dict | None]:
    """The head and ICM states of a round's weights file (`_Explorers._publish_weights`)."""
    parts: dict[str, dict] = {"action_head": {}, "icm": {}}
    for key, tensor in tensors.items():
        part, name = key.split(".", 1)
        parts[part][name] = tensor
    return parts["action_head"], parts["icm"] or None


def _round_goals_in_worker(round_index: int) -> dict[int, SampledGoal]:
    return _context.round_goals(round_index)


class _Explorers:
    """Runs a round's episodes in this process or in `workers` spawned processes (same results).

    With workers, each round's policy weights go to one file in `scratch_dir / worker_weights` (a temporary folder
    without `scratch_dir`), which every worker reads once per round.

    With a goal model and workers, one worker samples a round's goals (one batched call) before its episodes are
    handed out, and the next round's goals are queued behind this round's episodes: they do not depend on the
    policy, so a worker that runs out of episodes samples them while the others finish and this process trains.
    """

    def __init__(self, config: ExploreConfig, workers: int, scratch_dir: Path | None = None):
        self.config, self.workers = config, workers
        self.pool = None
        self.local: RolloutContext | None = None
        self.goal_futures: dict[int, Future] = {}
        self.weights_dir: Path | None = None
        self.weights_version = 0
        if workers > 1:
            self.pool = spawn_pool(workers, initializer=_init_worker, initargs=(config,))
            start_all_workers(self.pool, workers)  # the first round's goals are one task: start the rest with it
            if scratch_dir is None:
                self.weights_dir = Path(tempfile.mkdtemp(prefix="affordhub-worker-weights-"))
            else:
                self.weights_dir = Path(scratch_dir) / WORKER_WEIGHTS_DIR
                shutil.rmtree(self.weights_dir, ignore_errors=True)  # left by a killed run
                self.weights_dir.mkdir(parents=True)
        else:
            self.local = RolloutContext(config)

    def run(self, indices: list[int], head_state: dict, icm_state: dict | None):
        """Yield the episodes `indices` in order."""
        if self.local is not None:
            self.local.set_weights(head_state, icm_state)
            for index in indices:
                yield self.local.run(index)
            return
        weights = self._publish_weights(head_state, icm_state)
        samples_goals = self.config.method in GOAL_MODEL_METHODS
        futures = []
        for index in indices:
            goal = self._goals(index // self.config.episodes_per_round).result()[index] if samples_goals else None
            futures.append(self.pool.submit(_run_in_worker, index, goal, weights))
        if samples_goals:
            self._goals(indices[-1] // self.config.episodes_per_round + 1)
        for future in futures:
            yield future.result()

    def _goals(self, round_index: int) -> Future:
        """The (queued) goals of round `round_index`; earlier rounds' are dropped."""
        for done in [r for r in self.goal_futures if r < round_index]:
            del self.goal_futures[done]
        if round_index not in self.goal_futures and round_index < self.config.num_rounds:
            self.goal_futures[round_index] = self.pool.submit(_round_goals_in_worker, round_index)
        return self.goal_futures.get(round_index)

    def _publish_weights(self, head_state: dict, icm_state: dict | None) -> str:
        """Write the round's weights to one file that each worker reads once (a tensor argument would be sent,
        through shared memory, with every task: about 3 ms of CPU on each side per episode)."""
        self.weights_version += 1
        path = self.weights_dir / f"weights_{self.weights_version:06d}.safetensors"
        tensors = {f"action_head.{k}": v.contiguous() for k, v in head_state.items()}
        tensors |= {f"icm.{k}": v.contiguous() for k, v in (icm_state or {}).items()}
        save_file(tensors, path)
        for previous in self.weights_dir.glob("weights_*.safetensors"):  # the last round's episodes are all done
            if previous != path:
                previous.unlink()
        return str(path)

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(cancel_futures=True)
            shutil.rmtree(self.weights_dir, ignore_errors=True)
        if self.local is not None:
            self.local.close()


def _prepare_run_dir(out: Path, config: ExploreConfig, resume: bool) -> bool:
    """Create or check the run folder (the shared output-folder policy); True when resuming an existing run."""
    run_file = out / RUN_FILE
    if out.is_dir() and any(out.iterdir()) and not run_file.is_file():
        raise ExploreError(f"{out} exists and is not an exploration run folder")
    action = prepare_output_dir(
        out,
        error=ExploreError,
        inputs=[config.encoder, config.goal_model],
        resume=resume,
        can_overwrite=False,
        occupied=lambda folder: run_file.is_file(),
    )
    if action == "resume":
        try:
            saved = {**OPTIONS_BEFORE_THEY_EXISTED, **json.loads(run_file.read_text())}
        except (json.JSONDecodeError, UnicodeDecodeError, TypeError) as error:
            raise ExploreError(f"{run_file}: not a valid exploration run configuration ({error})") from None
        if saved != config.to_dict():
            changed = sorted(k for k in config.to_dict() if saved.get(k) != config.to_dict()[k])
            raise ExploreError(f"cannot resume {out}: it was started with different {', '.join(changed)}")
        return True
    write_json_atomic(run_file, config.to_dict(), indent=2)
    return False


def _state_tensors(module: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone().contiguous() for k, v in module.state_dict().items()}


def _save_state(out: Path, round_index: int, bc, curiosity, history: list[dict]) -> None:
    from lerobot.optim import save_optimizer_state

    root = out / STATE_DIR
    tmp = fresh_staging_folder(root)
    save_file(_state_tensors(bc.head), tmp / "action_head.safetensors")
    optimizers = {"action_head": bc.optimizer}
    if curiosity is not None:
        save_file(_state_tensors(curiosity.icm), tmp / "icm.safetensors")
        optimizers["icm"] = curiosity.optimizer
    save_optimizer_state(optimizers, tmp / "optimizers")
    (tmp / "progress.json").write_text(json.dumps({"round": round_index, "history": history}))
    publish_folder(tmp, root)


def _load_state(out: Path, bc, curiosity) -> tuple[int, list[dict]]:
    """The last complete round and the history; -1 when no round finished yet."""
    from lerobot.optim import load_optimizer_state

    root = out / STATE_DIR
    recover_folder(root)  # killed between the two renames of _save_state
    if not (root / "progress.json").is_file():
        return -1, []
    load_weights(bc.head, str(root / "action_head.safetensors"))
    optimizers = {"action_head": bc.optimizer}
    if curiosity is not None:
        load_weights(curiosity.icm, str(root / "icm.safetensors"))
        optimizers["icm"] = curiosity.optimizer
    load_optimizer_state(optimizers, root / "optimizers")
    progress = json.loads((root / "progress.json").read_text())
    return int(progress["round"]), list(progress["history"])


def round_generator(seed: int, round_index: int, stream: int) -> torch.Generator:
    """The torch generator of round `round_index`'s updates (0 BC, 1 ICM)."""
    return torch.Generator().manual_seed(hash_seed(seed, round_index, stream))


def hash_seed(*parts: int) -> int:
    """A 62-bit seed from integers (numpy's SeedSequence mixing)."""
    import numpy as np

    return int(np.random.default_rng(list(parts)).integers(2**62))


def save_policy_folder(
    policy,
    directory: Path,
    config: ExploreConfig,
    history: list[dict],
    episodes: int,
    extra_metadata: dict | None = None,
) -> Path:
    """Save the goal-conditioned policy (encoder + prior + trained head) as a normal policy folder, atomically."""
    import dataclasses

    from affordhub.exploration.report import exploration_card_metadata

    directory = Path(directory)
    tmp = fresh_staging_folder(directory)
    previous = dict(policy.training_metadata)
    # The head was trained on position-mode actions: the config records it (`action_mode`, read by affordhub eval
    # and lerobot-eval) where this version of the config has the field.
    mode = {"action_mode": "position"} if "action_mode" in {f.name for f in dataclasses.fields(policy.config)} else {}
    policy.config = dataclasses.replace(policy.config, stage="action", **mode)
    # The features the evaluators map the env's observation onto (a trained prior's config may list none).
    from lerobot.configs.types import FeatureType, PolicyFeature

    from affordhub.keys import ACTION, OBS_GOAL_IMAGE, OBS_IMAGE, OBS_STATE

    image = PolicyFeature(type=FeatureType.VISUAL, shape=(3, config.image_size, config.image_size))
    policy.config.input_features = {OBS_IMAGE: image, OBS_GOAL_IMAGE: image}
    if getattr(policy.action_head, "takes_state", False):  # the env's agent_pos: ee x, y, z and gripper opening
        policy.config.input_features[OBS_STATE] = PolicyFeature(type=FeatureType.STATE, shape=(4,))
    policy.config.output_features = {ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(policy.config.action_dim,))}
    # Actions are position-mode targets already in [-1, 1]: min-max stats of [-1, 1] make the (un)normalizer
    # the identity, so lerobot-eval and affordhub eval feed the env exactly what the head outputs.
    dim = policy.config.action_dim
    policy.dataset_stats = {"action": {"min": -torch.ones(dim), "max": torch.ones(dim)}}
    policy._processor_source = None
    updates = sum(1 for row in history if row["episodes"] <= episodes) * config.updates_per_round
    policy.training_metadata = {
        **previous,
        "training": [
            *previous.get("training", []),
            {
                "stage": "action",
                "steps": updates,
                "batch_size": config.batch_size,
                "lr": config.lr,
                "seed": config.seed,
            },
        ],
        "exploration": exploration_card_metadata(config, episodes, extra_metadata or {}),
    }
    try:
        policy.save_pretrained(tmp)
    finally:
        policy.training_metadata = previous
    return publish_folder(tmp, directory)


def explore(
    config: ExploreConfig,
    out: str | Path,
    workers: int = 1,
    resume: bool = False,
    progress: bool = True,
    snapshot_episodes: tuple[int, ...] = (),
) -> ExploreResult:
    """Run (or resume) exploration + relabelled BC; returns where the policy folder and metrics are.

    `snapshot_episodes`: also save a policy folder after these many episodes (learning curves).
    Raises `ExploreError` for a run folder that cannot be used.
    """
    from tqdm import tqdm

    from affordhub.exploration.curiosity import CuriosityTrainer
    from affordhub.exploration.learner import BehaviourCloning, reset_parameters, use_action_head
    from affordhub.policies.affordance import AffordancePolicy

    if workers < 1:
        raise ExploreError(f"--workers must be >= 1, got {workers}")
    started = time.perf_counter()
    out = Path(out)
    resumed = _prepare_run_dir(out, config, resume)
    with one_math_thread():
        policy = AffordancePolicy.from_pretrained(config.encoder)
        if policy.config.image_size != config.image_size:
            raise ExploreError(
                f"{config.encoder}: the encoder takes {policy.config.image_size}px images, "
                f"the run was configured for {config.image_size}px"
            )
        use_action_head(policy, config.head, config.action_chunk, config.action_ensemble)
        reset_parameters(policy.action_head, hash_seed(config.seed, 7))
        if getattr(policy.action_head, "plans_primitives", False):
            from affordhub.exploration.spatial import SpatialLearner

            bc = SpatialLearner(policy, config.lr, config.batch_size, config.relabel, shift_px=config.bc_shift)
        else:
            bc = BehaviourCloning(
                policy,
                config.lr,
                config.batch_size,
                config.relabel,
                bc_tuples=config.bc_tuples,
                contact_threshold=config.contact_threshold,
                contact_window=config.contact_window,
                shift_px=config.bc_shift,
            )
        curiosity = None
        if config.method == "curiosity":
            from affordhub.exploration.curiosity import ICM

            icm = ICM(config.image_size)
            reset_parameters(icm, hash_seed(config.seed, 8))
            curiosity = CuriosityTrainer(icm)
        last_round, history = _load_state(out, bc, curiosity) if resumed else (-1, [])
        done_episodes = config.round_episodes(last_round).stop if last_round >= 0 else 0
        for index in range(done_episodes):
            _add_episode(EpisodeRecord.load(episode_path(out, index)), bc, curiosity)
        snapshots = {n: out / "snapshots" / f"episodes_{n:06d}" for n in snapshot_episodes if 0 < n <= config.episodes}
        bar = tqdm(
            total=config.episodes,
            initial=done_episodes,
            unit="ep",
            desc=f"explore {config.method}",
            disable=not progress,
            dynamic_ncols=True,
        )
        explorers = None
        try:
            for round_index in range(last_round + 1, config.num_rounds):
                indices = list(config.round_episodes(round_index))
                todo = [i for i in indices if not episode_path(out, i).is_file()]
                if todo and explorers is None:
                    explorers = _Explorers(config, workers, scratch_dir=out)
                fresh = {}
                if todo:
                    icm_state = _state_tensors(curiosity.icm) if curiosity is not None else None
                    for episode in explorers.run(todo, _state_tensors(bc.head), icm_state):
                        episode.save(episode_path(out, episode.index))
                        fresh[episode.index] = episode
                        bar.update(1)
                round_episodes = [fresh.get(i) or EpisodeRecord.load(episode_path(out, i)) for i in indices]
                bar.update(len(indices) - len(fresh))
                # Before BC sees them: the loss on episodes it never trained on (memorising vs generalising).
                heldout = bc.heldout_loss(round_episodes, round_generator(config.seed, round_index, 2))
                for episode in round_episodes:
                    _add_episode(episode, bc, curiosity)
                loss = bc.update(config.updates_per_round, round_generator(config.seed, round_index, 0))
                icm_logs = {}
                if curiosity is not None:
                    icm_logs = curiosity.update(
                        config.curiosity_updates_per_round, round_generator(config.seed, round_index, 1)
                    )
                row = {"round": round_index, "episodes": indices[-1] + 1, "bc_loss": loss, "bc_heldout_loss": heldout}
                row.update(icm_logs)
                if config.bc_tuples != "all":  # how many tuples BC drew from (0: it drew from all of them)
                    row[f"bc_{config.bc_tuples}_tuples"] = bc.selected_tuples
                history.append(row)
                # The round's snapshots before its state: a run killed between the two redoes the round on resume,
                # where one killed after the state would skip it and never write them.
                for count, directory in snapshots.items():
                    if indices[0] < count <= indices[-1] + 1 and not (directory / "config.json").is_file():
                        save_policy_folder(policy, directory, config, history, count)
                _save_state(out, round_index, bc, curiosity, history)
                bar.set_postfix(bc_loss=f"{loss:.4g}")
        finally:
            bar.close()
            if explorers is not None:
                explorers.close()
        write_text_atomic(out / "metrics.jsonl", "".join(json.dumps(row) + "\n" for row in history))
        policy_dir = save_policy_folder(policy, out / "policy", config, history, config.episodes)
    return ExploreResult(out, policy_dir, config, history, snapshots, time.perf_counter() - started)


def _add_episode(episode: EpisodeRecord, bc, curiosity) -> None:
    if episode.metadata.get("unstable"):
        return  # a blown-up simulation teaches nothing; the episode stays on disk, flagged
    bc.add(episode)
    if curiosity is not None:
        if episode.metadata.get("primitives"):  # the ICM learns what a primitive does, frame to frame
            from affordhub.exploration.spatial import curiosity_view

            episode = curiosity_view(episode)
        curiosity.add(episode)

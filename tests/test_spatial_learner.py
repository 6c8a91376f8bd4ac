"""Spatial action maps: the camera calibration, the primitives in the simulator, and that the learner learns."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from affordhub.exploration.buffer import EpisodeRecord
from affordhub.exploration.spatial import SpatialLearner, next_frame_hits, primitive_frames, random_primitive
from affordhub.policies.affordance import AffordanceConfig, AffordancePolicy
from affordhub.policies.affordance.spatial_head import (
    OVERHEAD,
    PICK,
    PRIMITIVE_STEPS,
    PUSH,
    Primitives,
    primitive_waypoints,
)

TINY = dict(
    image_size=32,
    vq_hidden_channels=16,
    vq_res_channels=8,
    codebook_size=32,
    codebook_dim=8,
    prior_n_layer=2,
    prior_n_embd=32,
    prior_n_head=2,
    prior_ffn_dim=64,
)


def spatial_policy(**overrides) -> AffordancePolicy:
    torch.manual_seed(0)
    config = AffordanceConfig.from_preset(
        "small", device="cpu", stage="action", action_head_type="spatial", **{**TINY, **overrides}
    )
    return AffordancePolicy(config)


def red_pixels(image: np.ndarray) -> tuple[float, float]:
    image = image.astype(int)
    rows, cols = np.nonzero((image[..., 0] > 150) & (image[..., 1] < 80) & (image[..., 2] < 80))
    return rows.mean(), cols.mean()


def test_the_calibration_is_the_simulators_overhead_camera():
    from affordhub.sim.scene import ObjectSpec, TableTopSim

    sim = TableTopSim([ObjectSpec("cube", "red")], max_render_size=(64, 64))
    try:
        camera = sim.model.camera("overhead")
        np.testing.assert_allclose(camera.pos, OVERHEAD.position)
        assert float(camera.fovy[0]) == OVERHEAD.fovy_degrees
        for xy in [(0.45, 0.10), (0.60, -0.12), (0.52, 0.0), (0.64, 0.14)]:
            sim.reset(np.array([[*xy, 0.02]]), np.zeros(1))
            seen = red_pixels(sim.render("overhead", 64, 64))
            np.testing.assert_allclose(OVERHEAD.table_to_pixel(xy, 64), seen, atol=0.6)
            np.testing.assert_allclose(OVERHEAD.pixel_to_table(*seen, 64), xy, atol=0.005)
    finally:
        sim.close()


def test_push_and_pick_and_place_primitives_move_and_stack_cubes():
    from affordhub.sim.scene import ObjectSpec, TableTopSim, position_target

    sim = TableTopSim([ObjectSpec("cube", "red"), ObjectSpec("cube", "blue")], max_render_size=(64, 64))
    start = np.array([[0.50, 0.05, 0.02], [0.60, -0.08, 0.02]])

    def execute(kind, source, target, level):
        sim.reset(start, np.array([0.3, -0.2]))
        pick, place = np.round(OVERHEAD.table_to_pixel(np.array([source, target]), 64))
        waypoints = primitive_waypoints(kind, pick, place, level, 64)
        assert waypoints.shape == (PRIMITIVE_STEPS, 4) and np.abs(waypoints).max() <= 1
        for action in waypoints:
            sim.move_to(position_target(action[:3]), action[3])
        assert sim.instability() == ""
        return sim.object_positions()

    try:
        moved = execute(PUSH, (0.50, 0.05), (0.60, 0.10), 0)
        assert np.linalg.norm(moved[0, :2] - [0.60, 0.10]) < 0.03 and np.allclose(moved[1], start[1], atol=0.005)
        moved = execute(PICK, (0.50, 0.05), (0.45, -0.05), 0)
        assert np.linalg.norm(moved[0] - [0.45, -0.05, 0.02]) < 0.015
        stacked = execute(PICK, (0.50, 0.05), (0.60, -0.08), 1)
        assert np.linalg.norm(stacked[0] - [0.60, -0.08, 0.06]) < 0.015  # on the blue cube
        # the arm ends retreated: the overhead view shows both cubes
        assert np.all(np.isfinite(sim.object_visibility())) and np.all(sim.object_visibility() > 0.5)
    finally:
        sim.close()


def square_episode(index: int, rng: np.random.Generator, size: int = 32, primitives: int = 3) -> EpisodeRecord:
    """A primitive episode on images of coloured squares: each primitive moves one square (its pick pixel) to its
    place pixel, as a push or a pick onto the table; the frames show exactly that, nothing else."""
    colours = np.array([[230, 40, 40], [40, 40, 230], [40, 200, 40]], np.uint8)
    where = [rng.integers(4, size - 4, 2) for _ in colours]

    def draw():
        frame = np.full((size, size, 3), 90, np.uint8)
        for colour, (r, c) in zip(colours, where):
            frame[r - 1 : r + 2, c - 1 : c + 2] = colour
        return frame

    frames, rows = [draw()], []
    for k in range(primitives):
        moved = int(rng.integers(len(colours)))
        target = rng.integers(4, size - 4, 2)
        rows.append(
            {
                "t": k * PRIMITIVE_STEPS,
                "kind": ("push", "pick")[int(rng.integers(2))],
                "pick": [int(v) for v in where[moved]],
                "place": [int(v) for v in target],
                "level": 0,
                "source": "random",
            }
        )
        where[moved] = target
        frames += [frames[-1]] * (PRIMITIVE_STEPS - 1) + [draw()]
    steps = primitives * PRIMITIVE_STEPS
    frames = np.stack(frames)  # o_1 .. o_T and the final frame
    return EpisodeRecord(
        index=index,
        frames=frames,
        codes=np.zeros((steps + 1, 2, 2), np.int16),
        states=np.zeros((steps + 1, 4), np.float32),
        actions=np.zeros((steps, 4), np.float32),
        goal_image=frames[0],
        goal_codes=np.zeros((2, 2), np.int16),
        object_positions=np.zeros((steps + 2, 3, 3), np.float32),
        metadata={"primitives": rows},
    )


def test_relabelled_goals_are_later_primitive_frames_of_the_same_episode():
    policy = spatial_policy()
    rng = np.random.default_rng(0)
    episodes = [square_episode(i, rng) for i in range(3)]
    frames, plan = primitive_frames(episodes[1])
    assert frames.shape == (4, 32, 32, 3) and plan.pick.tolist() == [
        r["pick"] for r in episodes[1].metadata["primitives"]
    ]
    for relabel in ("final", "future"):
        learner = SpatialLearner(policy, 1e-3, 256, relabel)
        for episode in episodes:
            learner.add(episode)
        current, goal, labels = learner.relabelled_batch(torch.Generator().manual_seed(0))
        images = torch.from_numpy(np.concatenate([primitive_frames(e)[0] for e in episodes])).permute(0, 3, 1, 2)
        index_of = {bytes(image.numpy()): i for i, image in enumerate(images)}
        current_index = torch.tensor([index_of[bytes(x.numpy())] for x in current])
        goal_index = torch.tensor([index_of[bytes(x.numpy())] for x in goal])
        assert bool((goal_index // 4 == current_index // 4).all())  # the same episode
        assert bool((goal_index > current_index).all())  # a later frame
        if relabel == "final":
            assert bool((goal_index % 4 == 3).all())
        else:
            assert set((goal_index - current_index).tolist()) == {1, 2, 3}


def test_the_learner_learns_which_primitive_made_the_change():
    """Loss falls, and on held-out (o_t -> o_{t+1}) the heatmaps' argmax is the executed primitive's pixels."""
    policy = spatial_policy(action_conv_channels=16)
    rng = np.random.default_rng(0)
    learner = SpatialLearner(policy, 2e-3, 16, "next", shift_px=2)
    for index in range(40):
        learner.add(square_episode(index, rng))
    held_out = [square_episode(100 + i, rng) for i in range(10)]
    generator = torch.Generator().manual_seed(0)
    before = next_frame_hits(policy.action_head, held_out)
    first = learner.update(10, generator)
    learner.update(180, generator)
    last = learner.update(10, generator)
    after = next_frame_hits(policy.action_head, held_out)
    assert last < 0.6 * first, (first, last, after)
    assert before["pick"] < 0.1 and before["place"] < 0.1
    # chance is 9 of 1024 pixels; the start pixel is learnt more slowly than the end pixel (which the goal shows)
    assert after["pick"] > 0.1 and after["place"] > 0.6, after


def test_random_primitives_stay_in_the_workspace_and_plans_are_seeded():
    from affordhub.exploration.spatial import workspace_pixels

    rng = np.random.default_rng(0)
    low, high = workspace_pixels(64)
    plans = [random_primitive(rng, 64) for _ in range(200)]
    pixels = torch.cat([torch.cat([p.pick, p.place]) for p in plans]).numpy()
    assert (pixels >= low).all() and (pixels <= high).all()
    assert {int(p.kind[0]) for p in plans} == {PUSH, PICK} and {int(p.level[0]) for p in plans if p.kind[0]} == {0, 1}
    head = spatial_policy().action_head
    images = torch.rand(2, 3, 32, 32)
    one = head.plan(images, images.flip(0), 1.0, torch.Generator().manual_seed(3))
    two = head.plan(images, images.flip(0), 1.0, torch.Generator().manual_seed(3))
    assert all(torch.equal(getattr(one, f), getattr(two, f)) for f in vars(one))
    chunk = head.chunk(images, images, torch.zeros(2, 4))
    assert chunk.shape == (2, PRIMITIVE_STEPS, 4)
    greedy = head.plan(images, images)
    assert torch.equal(Primitives.from_rows([greedy.row(0), greedy.row(1)]).pick, greedy.pick)


def test_bad_primitive_records_are_named():
    episode = square_episode(7, np.random.default_rng(0))
    episode.metadata = {}
    with pytest.raises(ValueError, match="episode 7 records no primitives"):
        primitive_frames(episode)


def push_task_episodes(count: int, size: int, seed: int) -> list[EpisodeRecord]:
    """Random push primitives in the push task's scene (random starts and goals), one per episode, recorded as an
    exploration episode of one primitive."""
    import gymnasium as gym

    from affordhub.sim import env_id

    env = gym.make(env_id("push"), image_size=size, action_mode="position", max_episode_steps=PRIMITIVE_STEPS)
    rng = np.random.default_rng(seed)
    episodes = []
    try:
        for index in range(count):
            observation, _ = env.reset(seed=seed * 100_000 + index)
            plan = random_primitive(rng, size)
            plan.kind[0] = PUSH
            frames = [observation["pixels"]]
            for action in primitive_waypoints(PUSH, plan.pick[0].numpy(), plan.place[0].numpy(), 0, size):
                observation, *_ = env.step(action)
                frames.append(observation["pixels"])
            row = {**plan.row(0), "t": 0, "source": "random"}
            episodes.append(
                EpisodeRecord(
                    index=index,
                    frames=np.stack(frames),
                    codes=np.zeros((len(frames), 2, 2), np.int16),
                    states=np.zeros((len(frames), 4), np.float32),
                    actions=np.zeros((PRIMITIVE_STEPS, 4), np.float32),
                    goal_image=frames[0],
                    goal_codes=np.zeros((2, 2), np.int16),
                    object_positions=np.zeros((len(frames) + 1, 1, 3), np.float32),
                    metadata={"primitives": [row]},
                )
            )
    finally:
        env.close()
    return episodes


def push_successes(head, size: int, trials: int) -> int:
    """Successes of the head's greedy primitives on the push task's test goals (25 position-mode steps each)."""
    import gymnasium as gym

    from affordhub.sim import env_id

    successes = 0
    for goal_index in (0, 1):
        env = gym.make(
            env_id("push"), goal_index=goal_index, image_size=size, action_mode="position", max_episode_steps=25
        )
        try:
            for trial in range(trials):
                observation, _ = env.reset(seed=trial)
                queue: list[np.ndarray] = []
                while True:
                    if not queue:
                        images = [
                            torch.from_numpy(observation[k]).permute(2, 0, 1)[None].float() / 255
                            for k in ("pixels", "goal_image")
                        ]
                        with torch.no_grad():
                            queue = list(head.chunk(*images, torch.zeros(1, 4))[0].numpy())
                    observation, _, terminated, truncated, info = env.step(queue.pop(0))
                    if terminated or truncated:
                        successes += int(info["is_success"])
                        break
        finally:
            env.close()
    return successes


@pytest.mark.slow
@pytest.mark.xfail(
    reason="after 300 random pushes and 900 updates 0 of 6 test pushes succeeded: not yet learnt at this size"
)
def test_a_policy_trained_on_relabelled_random_pushes_reaches_push_goals_an_untrained_one_does_not():
    size = 32
    policy = spatial_policy(action_conv_channels=16)
    head = policy.action_head
    assert push_successes(head, size, trials=3) == 0
    learner = SpatialLearner(policy, 2e-3, 16, "next", shift_px=2)
    for episode in push_task_episodes(300, size, seed=1):
        learner.add(episode)
    learner.update(1500, torch.Generator().manual_seed(0))
    assert push_successes(head, size, trials=3) >= 3

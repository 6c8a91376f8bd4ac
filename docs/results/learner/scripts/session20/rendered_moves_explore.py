"""Session 20 diagnostic (not a method: it reads the simulator's scene): `affordhub explore` with each goal-model
goal replaced by a render of the move it shows. The move is read back from the sampled image as the waypoint rule
reads it (`goal_push`, `stack_base`); the scene's object of that colour nearest the read-back start is put at the
read-back destination (on the table), or on top of the object there for a stacking goal, and the configuration is
rendered as oracle goals are (`ExplorationWorld.render_configuration`). A goal that shows no readable move keeps
its decoded image. So the goal images are renders, as the oracle's, and the moves are the goal model's: a row with
them against the same row with the decoded images tells what the images themselves cost.

    python rendered_moves_explore.py EXPLORE_ARGS...   (the arguments of `affordhub explore`; --workers 1 only)
"""

import sys

import numpy as np

from affordhub.cli import main
from affordhub.exploration import rollout
from affordhub.exploration.waypoints import goal_push, stack_base
from affordhub.exploration.world import draw_scene
from affordhub.utils.images import to_float

sample_round = rollout.RolloutContext.round_goals


def rendered_move(context, index: int, goal):
    """Episode `index`'s goal with its image replaced by the render of the move it shows (unchanged without one)."""
    push = goal_push(goal.first_frame, goal.image)
    if push is None:
        return goal
    scene = draw_scene(rollout.episode_rng(context.config.seed, index, 0))
    xy = scene.positions[:, :2]
    same_colour = [k for k, o in enumerate(scene.objects) if o.color == push.color]
    moved = min(same_colour, key=lambda k: float(np.linalg.norm(xy[k] - push.start_xy)))
    positions = scene.positions.copy()
    base_xy = stack_base(goal.first_frame, push)
    if base_xy is None:
        positions[moved, :2] = push.goal_xy
    else:
        base = min((k for k in range(len(xy)) if k != moved), key=lambda k: float(np.linalg.norm(xy[k] - base_xy)))
        half = scene.objects[moved].half_size + scene.objects[base].half_size
        positions[moved] = positions[base] + np.array([0.0, 0.0, half])
    context.world.reset(scene)  # render_configuration draws the current scene's objects
    image = context.world.render_configuration(positions, scene.yaws)
    codes = context.policy.encode(to_float(image[None])).numpy()[0]
    return rollout.SampledGoal(goal.first_frame, image, codes, goal.draws)


def round_goals_rendered(context, round_index: int):
    """`RolloutContext.round_goals` with every goal's image rendered from its move."""
    goals = sample_round(context, round_index)
    return {i: rendered_move(context, i, goal) for i, goal in goals.items()}


if __name__ == "__main__":
    if "--workers" in sys.argv and sys.argv[sys.argv.index("--workers") + 1] != "1":
        raise SystemExit("rendered_moves_explore.py patches this process only: --workers 1")
    rollout.RolloutContext.round_goals = round_goals_rendered
    sys.exit(main(["explore", *sys.argv[1:]]))

"""The waypoint chunks of epsilon-greedy exploration: where a chunk goes when it is not the policy's.

With probability `random_waypoint_prob` a planned action chunk is replaced by one of these (`rollout.py`):
- `uniform` (`random_waypoint_chunk`): one uniform random target low over the objects, the gripper open or closed
  at random: noise that touches things, the same whatever the goal says;
- `goal` (`goal_push_chunk`): when the episode's goal image shows an object somewhere else than the first frame
  does (`goal_push`: the objects read back from both images by colour), a push of that object from behind along
  the line to where the goal shows it, with random reach and aim; a uniform waypoint when the goal shows no move
  (no goals, curiosity, or a goal model's image that moves nothing recognisable);
- `goal_pick`: the same, except that when the goal shows the object put where another object of the first frame
  stands (`stack_base`: a stacking goal, which no push reaches), the chunk picks it up and puts it down on that
  object instead (`goal_place_chunk`).

`goal` is not the paper's. It is the same rule for every row of Table II; only the goal images differ, so it is how
a goal sampler's goals steer exploration before the policy has learnt to use them: from the two images alone (the
camera's geometry and the objects' colours), never from the simulator's state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

WAYPOINT_TARGETS = ("uniform", "goal", "goal_pick")
RANDOM_WAYPOINT_MARGIN = 0.03  # m: random waypoints reach this far beyond the area where objects are placed
RANDOM_WAYPOINT_HEIGHT = (0.012, 0.10)  # m: their heights, from the table to a low ceiling (cube tops: 4 cm)
MIN_GOAL_MOVE_PX = 2.0  # at 64 px (scaled with the image): a smaller centroid shift is rendering, not a move
PUSH_BEHIND = 0.05  # m behind the object's centre where a push starts (a cube's half size plus 3 cm)
PUSH_REACH = (0.6, 1.1)  # a push covers this fraction of the distance to the goal position, drawn per chunk
PUSH_AIM_STD = 0.01  # m: lateral offset of the push line, drawn per chunk
PUSH_LEAD = 0.025  # m the object's centre stays ahead of the hand while pushed (a cube's half size plus 5 mm)
OBJECT_TOP = 0.04  # m: the height at which the overhead image shows an object's centroid (a typical cube's top)
STACK_RADIUS = 0.025  # m: a goal position this close to another object's first-frame position puts it on that one
OBJECT_HALF_SIZE = 0.02  # m: the half height assumed for both objects of a stack (a 4 cm cube; images show no height)
GRASP_ABOVE_CENTRE = 0.005  # m: the hand's height above the object's centre when it grasps and when it puts down
STACK_CLEARANCE = 0.004  # m left between the two objects when the top one is put down (as `StackExpert`)
CARRY_ABOVE_PLACE = 0.06  # m above the put-down height at which the object is carried


def random_waypoint(rng: np.random.Generator) -> np.ndarray:
    """A position-mode action (x, y, z, gripper) to a uniform random target in the box where objects can be: the
    object area plus `RANDOM_WAYPOINT_MARGIN`, between `RANDOM_WAYPOINT_HEIGHT`; the gripper open or closed at random.

    A box fitted to the objects, with a low ceiling, is what makes random targets touch things
    (../shared/reference/EXPLORATION.md, "Random target positions").
    """
    from affordhub.sim.scene import OBJECT_AREA_HIGH, OBJECT_AREA_LOW, position_action

    low = np.array([*(OBJECT_AREA_LOW - RANDOM_WAYPOINT_MARGIN), RANDOM_WAYPOINT_HEIGHT[0]])
    high = np.array([*(OBJECT_AREA_HIGH + RANDOM_WAYPOINT_MARGIN), RANDOM_WAYPOINT_HEIGHT[1]])
    return np.array([*position_action(rng.uniform(low, high)), rng.choice([-1.0, 1.0])])


def random_waypoint_chunk(rng: np.random.Generator, length: int) -> list[np.ndarray]:
    """`length` actions to one `random_waypoint`; the gripper is drawn again for the chunk's second half, so a chunk
    can grasp (open then closed) or release at its target."""
    waypoint = random_waypoint(rng)
    second = np.array([*waypoint[:3], rng.choice([-1.0, 1.0])]) if length > 1 else waypoint
    return [waypoint if i < length // 2 else second for i in range(length)]


def pixel_to_table(row: float, col: float, image_size: int, height: float = OBJECT_TOP) -> np.ndarray:
    """The table-plane (x, y) in metres that the overhead camera shows at pixel (row, col) of an image of
    `image_size` px, for a point `height` above the table (the camera looks straight down from above (0.56, 0),
    image up = +x, image left = +y; `affordhub.sim.scene`)."""
    from affordhub.metrics.segmentation import metres_per_pixel

    centre = (image_size - 1) / 2
    metres = metres_per_pixel(image_size, height)
    return np.array([0.56 - (row - centre) * metres, -(col - centre) * metres])


@dataclass(frozen=True)
class GoalPush:
    """An object that the goal image shows elsewhere: its colour and where it is in the first frame and in the goal
    (table-plane metres, read from the images)."""

    color: str
    start_xy: np.ndarray
    goal_xy: np.ndarray

    def to_dict(self) -> dict:
        """JSON-ready fields (the episode's metadata)."""
        return {"color": self.color, "start_xy": self.start_xy.tolist(), "goal_xy": self.goal_xy.tolist()}


def goal_push(first: np.ndarray, goal: np.ndarray) -> GoalPush | None:
    """The object the goal image shows moved furthest from where the first frame shows it, or None.

    Both images are read back by colour (`affordhub.metrics.segmentation.find_objects`); a blob of the first frame
    that has a blob of its colour within `MIN_GOAL_MOVE_PX` in the goal has not moved. Each remaining first-frame
    blob is paired with the goal's blob of its colour that lies furthest from every first-frame blob of that colour
    (where the goal shows something new), and the pair with the longest move wins. Objects that share a colour can
    be paired wrongly; a goal that hides or invents objects gives None when nothing pairs.
    """
    size = first.shape[0]
    still = MIN_GOAL_MOVE_PX * size / 64
    first_blobs, goal_blobs = _objects(first), _objects(goal)
    best: tuple[float, GoalPush] | None = None
    for blob in first_blobs:
        same_color = [b for b in goal_blobs if b.color == blob.color]
        if not same_color or min(_pixels_apart(blob, b) for b in same_color) <= still:
            continue
        sources = [b for b in first_blobs if b.color == blob.color]
        target = max(same_color, key=lambda b: min(_pixels_apart(b, s) for s in sources))
        if min(_pixels_apart(target, s) for s in sources) <= still:
            continue  # every goal blob of this colour sits on a first-frame one: nothing new to push toward
        move = _pixels_apart(blob, target)
        if best is None or move > best[0]:
            push = GoalPush(blob.color, pixel_to_table(*blob.centroid, size), pixel_to_table(*target.centroid, size))
            best = (move, push)
    return None if best is None else best[1]


def stack_base(first: np.ndarray, push: GoalPush) -> np.ndarray | None:
    """Where (table-plane metres) the first frame shows the object onto which the goal puts `push`'s object: the
    other-coloured blob nearest the goal position, when it lies within `STACK_RADIUS`; None for a goal on the table."""
    size = first.shape[0]
    others = [pixel_to_table(*b.centroid, size) for b in _objects(first) if b.color != push.color]
    nearest = min(others, key=lambda xy: float(np.linalg.norm(xy - push.goal_xy)), default=None)
    if nearest is None or np.linalg.norm(nearest - push.goal_xy) > STACK_RADIUS:
        return None
    return nearest


def destination_clearance(first: np.ndarray, push: GoalPush) -> float:
    """How far (m) `push`'s goal position lies from the nearest other object of the first frame (any colour; the
    pushed object is the blob within 1 cm of `push.start_xy`); inf when the first frame shows no other object."""
    size = first.shape[0]
    centres = [pixel_to_table(*b.centroid, size) for b in _objects(first)]
    others = [xy for xy in centres if np.linalg.norm(xy - push.start_xy) > 0.01]
    return min((float(np.linalg.norm(xy - push.goal_xy)) for xy in others), default=math.inf)


def crowds_another_object(first: np.ndarray, goal: np.ndarray, clearance: float) -> bool:
    """Whether the goal image puts its moved object (`goal_push`) beside another object of the first frame: closer
    than `clearance` (m) to it but not on it (`STACK_RADIUS`, a stacking goal). Pushed there, the object runs into
    that one's side. False for a goal that shows no readable move."""
    push = goal_push(first, goal)
    return push is not None and STACK_RADIUS <= destination_clearance(first, push) < clearance


def goal_place_chunk(object_xy: np.ndarray, base_xy: np.ndarray) -> list[np.ndarray]:
    """Eight position actions that pick up the object at `object_xy` and put it down on the object at `base_xy`:
    above it with the gripper open, down, close, lift, carry, lower onto the base, open, back up."""
    from affordhub.sim.experts import SAFE_HEIGHT
    from affordhub.sim.scene import position_action

    grasp = OBJECT_HALF_SIZE + GRASP_ABOVE_CENTRE
    place = 3 * OBJECT_HALF_SIZE + STACK_CLEARANCE + GRASP_ABOVE_CENTRE
    carry = place + CARRY_ABOVE_PLACE
    open_, closed = -1.0, 1.0
    targets = [
        ([*object_xy, SAFE_HEIGHT], open_),
        ([*object_xy, grasp], open_),
        ([*object_xy, grasp], closed),
        ([*object_xy, carry], closed),
        ([*base_xy, carry], closed),
        ([*base_xy, place], closed),
        ([*base_xy, place], open_),
        ([*base_xy, carry], open_),
    ]
    return [np.array([*position_action(np.array(target)), gripper]) for target, gripper in targets]


def _objects(image: np.ndarray) -> list:
    """The object blobs of an overhead image (`find_objects`, at least 4 px per 64x64 image's worth of area)."""
    from affordhub.metrics.segmentation import find_objects, rendered_palette

    size = image.shape[0]
    return find_objects(image, rendered_palette(size), max(1, round(4 * (size / 64) ** 2)))


def _pixels_apart(a, b) -> float:
    return math.hypot(a.centroid[0] - b.centroid[0], a.centroid[1] - b.centroid[1])


def current_position(image: np.ndarray, push: GoalPush, last_xy: np.ndarray) -> np.ndarray:
    """Where the pushed object is in `image`: its colour's blob nearest `last_xy`, or `last_xy` when the arm hides
    it."""
    size = image.shape[0]
    places = [pixel_to_table(*b.centroid, size) for b in _objects(image) if b.color == push.color]
    if not places:
        return last_xy
    return min(places, key=lambda xy: float(np.linalg.norm(xy - last_xy)))


def goal_push_chunk(rng: np.random.Generator, push: GoalPush, object_xy: np.ndarray, length: int) -> list[np.ndarray]:
    """`max(length, 4)` position actions that push the object at `object_xy` toward `push.goal_xy`, gripper closed:
    above the point `PUSH_BEHIND` behind it on the line, down to push height, then along the line in equal steps
    until the object would have covered a random `PUSH_REACH` fraction of the distance, the line shifted sideways by N(0, `PUSH_AIM_STD`^2)."""
    from affordhub.sim.experts import PUSH_HEIGHT, SAFE_HEIGHT
    from affordhub.sim.scene import position_action

    offset = push.goal_xy - object_xy
    distance = float(np.linalg.norm(offset))
    direction = offset / max(distance, 1e-9)
    aim = np.array([-direction[1], direction[0]]) * rng.normal(0.0, PUSH_AIM_STD)
    behind = object_xy - PUSH_BEHIND * direction + aim
    end = object_xy + (rng.uniform(*PUSH_REACH) * distance - PUSH_LEAD) * direction + aim
    steps = max(length, 4) - 2
    targets = [[*behind, SAFE_HEIGHT], [*behind, PUSH_HEIGHT]]
    targets += [[*(behind + (end - behind) * (i + 1) / steps), PUSH_HEIGHT] for i in range(steps)]
    return [np.array([*position_action(np.array(t)), 1.0]) for t in targets]

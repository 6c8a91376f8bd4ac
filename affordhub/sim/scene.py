"""The table-top scene: a Franka Panda, a table and a few objects, assembled with `mujoco.MjSpec`.

Coordinates: the robot base is at the origin, the table top at z = 0, +x points away from the robot.
The object area is x in [0.42, 0.65], y in [-0.15, 0.15]; the arm reaches x in [0.30, 0.70],
y in [-0.25, 0.25], z in [0.012, 0.30] with the gripper pointing down.

Cameras:
- `overhead` (the policy camera, like the paper's): straight down from 1.2 m above (0.56, 0), fovy 22°,
  which spans about 0.47 m so a 4 cm block covers about 6×6 px at 64×64. Image up = +x (away from the robot).
  The arm starts retreated at `START_EE_POSITION`, nearly out of view.
- `side`: a pitched camera looking back at the robot from the far side of the table, for videos.

`TableTopSim` owns one compiled model, its data and renderers, and does the 10 Hz control step
(damped-least-squares IK to ramped position-servo targets over 50 × 2 ms physics substeps).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from affordhub.sim.control import EndEffectorIK
from affordhub.sim.rendering import make_renderer, mujoco

ASSET_DIR = Path(__file__).parent / "assets" / "franka_emika_panda"

CONTROL_HZ = 10
PHYSICS_TIMESTEP = 0.002
SUBSTEPS = round(1 / (CONTROL_HZ * PHYSICS_TIMESTEP))  # 50
_RAMP_FRACTIONS = np.arange(1, SUBSTEPS + 1) / SUBSTEPS
MAX_EE_STEP = 0.04  # metres of end-effector displacement per control step at |action| = 1
WORKSPACE_LOW = np.array([0.30, -0.25, 0.012])
WORKSPACE_HIGH = np.array([0.70, 0.25, 0.30])
OBJECT_AREA_LOW = np.array([0.42, -0.15])
OBJECT_AREA_HIGH = np.array([0.65, 0.15])
HOME_ARM_QPOS = np.array([0.0, 0.2, 0.0, -2.2, 0.0, 2.4, math.pi / 4])  # IK rest pose, gripper down
START_EE_POSITION = np.array([0.36, 0.0, 0.20])  # retreated, so the overhead camera sees the objects at reset
# "position" action mode: a[:3] in [-1, 1] maps linearly onto this box (the object area + 5 cm, table contact
# height to a low ceiling), and each step drives the end effector there along a straight line in
# POSITION_MOVE_SUBSTEPS substeps (minimum-jerk timing), then holds it for the rest of POSITION_SUBSTEPS.
POSITION_BOX_LOW = np.array([0.37, -0.20, 0.012])
POSITION_BOX_HIGH = np.array([0.70, 0.20, 0.18])
POSITION_SUBSTEPS = 250  # 0.5 s per position-mode step (2 Hz)
POSITION_MOVE_SUBSTEPS = 200
POSITION_TOLERANCE = 0.005  # m: end-effector error at the end of a position step, free space, anywhere in the box
WAYPOINT_SUBSTEPS = 10  # IK waypoints along a Cartesian line, joint targets interpolated between them
RETREAT_SPEED = 0.5  # m/s, mean speed of each retreat segment
RETREAT_OPEN_SUBSTEPS = 100  # 0.2 s holding still in place (opening the gripper) before the retreat
RETREAT_BACK_OFF = 0.03  # m, level move away from objects the fingers still touch, before rising
RETREAT_PUT_DOWN_GAP = 0.002  # m above its support where a held object is let go
RETREAT_SETTLE_SUBSTEPS = 100  # 0.2 s at the start pose at the end of the retreat
GRIPPER_OPEN_CTRL = 255.0
FINGER_MAX_OPENING = 0.04  # per finger, metres
TABLE_HALF_SIZE = np.array([0.55, 0.6, 0.02])
TABLE_CENTER = np.array([0.35, 0.0, -0.02])
MAX_OBJECT_SPEED = 5.0  # m/s; faster means the contact solver blew up
OBJECT_MASS = 0.05
# Rolling friction (m) of the objects; only cylinders use it (condim 6): knocked over, one would otherwise roll
# off the table. Boxes keep condim 4 (sliding + torsional friction).
CYLINDER_ROLLING_FRICTION = 0.002

COLORS: dict[str, tuple[float, float, float, float]] = {
    "red": (0.92, 0.12, 0.10, 1.0),
    "green": (0.10, 0.78, 0.22, 1.0),
    "blue": (0.12, 0.32, 0.95, 1.0),
    "yellow": (0.98, 0.86, 0.08, 1.0),
    "orange": (1.00, 0.50, 0.05, 1.0),
    "purple": (0.58, 0.20, 0.85, 1.0),
    "cyan": (0.08, 0.85, 0.88, 1.0),
}
SHAPES = ("cube", "cylinder", "bar")
BAD_VALUE_WARNINGS = (  # MuJoCo resets the state silently after these; count them to report the episode
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADCTRL,
)


@dataclass(frozen=True)
class ObjectSpec:
    """One graspable object: its shape, colour and half-height (all shapes are 2 × half_size tall).

    cube: a box with half-extents (s, s, s); cylinder: radius s, half-height s, upright;
    bar: a box with half-extents (1.6 s, s, s), long along its own x axis.
    """

    shape: str
    color: str
    half_size: float = 0.02

    def __post_init__(self):
        if self.shape not in SHAPES:
            raise ValueError(f"unknown object shape {self.shape!r}; choose one of {', '.join(SHAPES)}")
        if self.color not in COLORS:
            raise ValueError(f"unknown object colour {self.color!r}; choose one of {', '.join(COLORS)}")
        if not 0.01 <= self.half_size <= 0.03:
            raise ValueError(f"object half_size {self.half_size} m is outside [0.01, 0.03] (the gripper opens 8 cm)")

    @property
    def name(self) -> str:
        """A readable identifier, e.g. `red_cube`."""
        return f"{self.color}_{self.shape}"

    @property
    def description(self) -> str:
        """Words for a task sentence, e.g. `red block`."""
        noun = {"cube": "block", "cylinder": "cylinder", "bar": "bar"}[self.shape]
        return f"{self.color} {noun}"

    @classmethod
    def from_name(cls, name: str) -> ObjectSpec:
        """Parse `colour_shape` (e.g. `red_cube`), optionally with a size in cm: `red_cube_4.4`."""
        parts = name.strip().split("_")
        if len(parts) not in (2, 3):
            raise ValueError(f"object name {name!r} is not colour_shape[_sizecm], e.g. red_cube or blue_bar_3.6")
        half_size = float(parts[2]) / 200 if len(parts) == 3 else 0.02
        return cls(shape=parts[1], color=parts[0], half_size=half_size)


def object_geom_size(obj: ObjectSpec) -> np.ndarray:
    """MuJoCo `size` of the object's geom: box half-extents, or cylinder (radius, half-height, 0)."""
    s = obj.half_size
    return np.array({"cube": (s, s, s), "bar": (1.6 * s, s, s), "cylinder": (s, s, 0.0)}[obj.shape])


def object_half_extents(obj: ObjectSpec) -> np.ndarray:
    """Half-extents of the object's axis-aligned bounding box in its own frame."""
    size = object_geom_size(obj)
    return np.array([size[0], size[0], size[1]]) if obj.shape == "cylinder" else size


def object_inertia(obj: ObjectSpec) -> np.ndarray:
    """Principal moments of inertia of the solid object of mass `OBJECT_MASS` (what the compiler computes)."""
    if obj.shape == "cylinder":
        r, h = obj.half_size, obj.half_size
        side = OBJECT_MASS * (3 * r * r + 4 * h * h) / 12
        return np.array([side, side, OBJECT_MASS * r * r / 2])
    a, b, c = object_geom_size(obj) ** 2
    return OBJECT_MASS / 3 * np.array([b + c, a + c, a + b])


def _panda_spec() -> mujoco.MjSpec:
    """The vendored Panda with its (absent) visual meshes removed and its collision geoms shown instead."""
    panda = mujoco.MjSpec.from_file(str(ASSET_DIR / "panda.xml"))
    for geom in list(panda.geoms):
        if geom.classname.name == "visual":
            panda.delete(geom)
    used_meshes = {geom.meshname for geom in panda.geoms if geom.type == mujoco.mjtGeom.mjGEOM_MESH}
    for mesh in list(panda.meshes):
        mesh_name = mesh.name or Path(mesh.file).stem  # implicit mesh names are the file stem
        if mesh_name not in used_meshes:
            panda.delete(mesh)
    for geom in panda.geoms:
        geom.group = 2
        # The arm touches the world but not itself (IK keeps it in sane poses): half the collision work.
        geom.contype, geom.conaffinity = 2, 1
        is_finger = geom.parent.name in ("left_finger", "right_finger")
        geom.rgba = (0.25, 0.25, 0.28, 1.0) if is_finger else (0.86, 0.87, 0.89, 1.0)
        geom.material = ""
    for element in [*panda.lights, *panda.keys]:
        panda.delete(element)
    for body in panda.bodies:
        body.gravcomp = float(body.name != "world")
    panda.body("hand").add_site(name="ee", pos=[0, 0, 0.1034], size=[0.005, 0, 0], group=4)
    return panda


def build_model(objects: list[ObjectSpec], max_render_size: tuple[int, int] = (480, 640)) -> mujoco.MjModel:
    """Compile the scene with `objects` (bodies `object0`, `object1`, ... on free joints) and hidden goal sites."""
    spec = mujoco.MjSpec()
    spec.option.timestep = PHYSICS_TIMESTEP
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST  # not inherited through attach
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10
    spec.visual.quality.offsamples = 0
    spec.visual.quality.shadowsize = 0  # shadows are off: no 4096² shadow map (~60 MB per renderer)
    spec.visual.global_.offheight = max(max_render_size[0], 64)
    spec.visual.global_.offwidth = max(max_render_size[1], 64)
    spec.visual.headlight.ambient = (0.3, 0.3, 0.3)
    spec.visual.headlight.diffuse = (0.3, 0.3, 0.3)
    spec.visual.headlight.specular = (0.0, 0.0, 0.0)
    world = spec.worldbody
    world.add_light(
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        castshadow=False,
        pos=(0.5, 0, 2.0),
        dir=(0, 0, -1),
        diffuse=(0.45, 0.45, 0.45),
        specular=(0, 0, 0),
    )
    world.add_geom(
        name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=(3, 3, 0.1), pos=(0, 0, -0.8), rgba=(0.3, 0.3, 0.32, 1)
    )
    world.add_geom(
        name="table",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=TABLE_HALF_SIZE,
        pos=TABLE_CENTER,
        rgba=(0.42, 0.36, 0.30, 1),
        friction=(1, 0.005, 0.0001),
    )
    overhead = world.add_camera(name="overhead", pos=(0.56, 0, 1.2), fovy=22)
    overhead.alt.type = mujoco.mjtOrientation.mjORIENTATION_XYAXES
    overhead.alt.xyaxes = (0, -1, 0, 1, 0, 0)
    side = world.add_camera(name="side", pos=(1.05, 0, 0.8), fovy=45)
    side.alt.type = mujoco.mjtOrientation.mjORIENTATION_XYAXES
    side.alt.xyaxes = (0, 1, 0, -0.8, 0, 0.6)
    for index, obj in enumerate(objects):
        # A size-independent rest pose (qpos0), so restyle() leaves the model equal to a fresh compile.
        body = world.add_body(name=f"object{index}", pos=(0.5, 0.0, 0.1 * (index + 1)))
        # Explicit inertia (the solid's), computed by the same function restyle() uses: bit-identical models.
        body.explicitinertial = True
        body.mass = OBJECT_MASS
        body.inertia = object_inertia(obj)
        body.ipos, body.iquat = (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)
        body.add_freejoint(name=f"object{index}_joint")
        s = obj.half_size
        geom_type = mujoco.mjtGeom.mjGEOM_CYLINDER if obj.shape == "cylinder" else mujoco.mjtGeom.mjGEOM_BOX
        body.add_geom(
            name=f"object{index}_geom",
            type=geom_type,
            size=object_geom_size(obj),
            mass=OBJECT_MASS,
            rgba=COLORS[obj.color],
            condim=6 if obj.shape == "cylinder" else 4,
            friction=(1, 0.005, CYLINDER_ROLLING_FRICTION),
            solref=(0.01, 1),
            solimp=(0.95, 0.99, 0.001, 0.5, 2),
        )
        world.add_site(
            name=f"goal{index}",
            pos=(0, 0, -1),
            size=(s, 0, 0),
            group=4,
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            rgba=(*COLORS[obj.color][:3], 0.35),
        )
    spec.attach(_panda_spec(), prefix="panda/", frame=world.add_frame())
    return spec.compile()


def position_target(action_xyz: np.ndarray) -> np.ndarray:
    """The end-effector target of a position-mode action: [-1, 1]^3 mapped linearly onto the position box."""
    return POSITION_BOX_LOW + (np.asarray(action_xyz, float) + 1.0) / 2.0 * (POSITION_BOX_HIGH - POSITION_BOX_LOW)


def position_action(target: np.ndarray) -> np.ndarray:
    """The position-mode action components in [-1, 1]^3 for an end-effector target (clipped to the box)."""
    unit = (np.asarray(target, float) - POSITION_BOX_LOW) / (POSITION_BOX_HIGH - POSITION_BOX_LOW)
    return np.clip(2.0 * unit - 1.0, -1.0, 1.0)


def _minimum_jerk(fraction: np.ndarray) -> np.ndarray:
    """The minimum-jerk timing 10 t^3 - 15 t^4 + 6 t^5: zero velocity and acceleration at both ends."""
    return fraction**3 * (10.0 - 15.0 * fraction + 6.0 * fraction**2)


def yaw_quaternion(yaw: float) -> np.ndarray:
    """The (w, x, y, z) quaternion of a rotation by `yaw` radians about world z."""
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


class TableTopSim:
    """One compiled scene with its state, IK controller and offscreen renderers.

    `step(action)` is one 10 Hz control step: action[:3] in [-1, 1] scales to an end-effector displacement of
    at most `MAX_EE_STEP` m per axis from the *measured* end-effector position (clipped to the workspace);
    action[3] is the gripper command, +1 closed, -1 open (linear in between).
    """

    def __init__(self, objects: list[ObjectSpec], max_render_size: tuple[int, int] = (480, 640)):
        self.objects = list(objects)
        self.model = build_model(self.objects, max_render_size)
        self.data = mujoco.MjData(self.model)
        model = self.model
        arm_joints = [f"panda/joint{i}" for i in range(1, 8)]
        self.arm_qpos_addresses = np.array([model.jnt_qposadr[model.joint(j).id] for j in arm_joints])
        self.finger_qpos_addresses = np.array(
            [model.jnt_qposadr[model.joint(f"panda/finger_joint{i}").id] for i in (1, 2)]
        )
        self.arm_actuators = np.array([model.actuator(f"panda/actuator{i}").id for i in range(1, 8)])
        self.gripper_actuator = model.actuator("panda/actuator8").id
        first = int(self.arm_actuators[0])
        if not np.array_equal(self.arm_actuators, np.arange(first, first + 7)):
            raise ValueError(f"{ASSET_DIR / 'panda.xml'}: actuator1..7 must be consecutive")
        self._arm_ctrl_slice = slice(first, first + 7)
        self._servo_lag = -model.actuator_biasprm[self.arm_actuators, 2] / model.actuator_gainprm[self.arm_actuators, 0]
        self._arm_ctrl_low, self._arm_ctrl_high = model.actuator_ctrlrange[self.arm_actuators].T.copy()
        self.ee_site = model.site("panda/ee").id
        self.object_qpos_addresses = np.array(
            [model.jnt_qposadr[model.joint(f"object{i}_joint").id] for i in range(len(self.objects))], dtype=int
        )
        self.object_dof_addresses = np.array(
            [model.jnt_dofadr[model.joint(f"object{i}_joint").id] for i in range(len(self.objects))], dtype=int
        )
        self._object_position_index = (self.object_qpos_addresses[:, None] + np.arange(3)).reshape(-1, 3)
        self._object_velocity_index = (self.object_dof_addresses[:, None] + np.arange(3)).reshape(-1, 3)
        self.object_geoms = np.array([model.geom(f"object{i}_geom").id for i in range(len(self.objects))], dtype=int)
        self.goal_sites = np.array([model.site(f"goal{i}").id for i in range(len(self.objects))], dtype=int)
        finger_bodies = {model.body("panda/left_finger").id, model.body("panda/right_finger").id}
        self.finger_geoms = np.array([g for g in range(model.ngeom) if model.geom_bodyid[g] in finger_bodies])
        self.ik = EndEffectorIK(model, "panda/ee", arm_joints, HOME_ARM_QPOS)
        self.start_arm_qpos = HOME_ARM_QPOS
        self._set_start_pose(self.data)
        mujoco.mj_forward(model, self.data)
        self.down_quat = self.ik.site_quaternion(self.data)
        self.start_arm_qpos = self.ik.solve(self.data.qpos, START_EE_POSITION, self.down_quat)
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        self._scratch = mujoco.MjData(model)
        self._goal_option = mujoco.MjvOption()
        self._goal_option.sitegroup[4] = 1

    def restyle(self, objects: list[ObjectSpec]) -> None:
        """Give the objects new colours and sizes without recompiling; shapes must match slot by slot.

        Updates every size-dependent model field the compiler sets (geom size, bounding sphere and box, the
        body's bounding-volume node, inertia) and then `mj_setConst`, so the model equals a fresh compile.
        """
        objects = list(objects)
        if [o.shape for o in objects] != [o.shape for o in self.objects]:
            raise ValueError(
                f"restyle needs the shapes {[o.shape for o in self.objects]}, got {[o.shape for o in objects]}"
            )
        model = self.model
        for index, obj in enumerate(objects):
            geom, body = self.object_geoms[index], model.geom_bodyid[self.object_geoms[index]]
            half_extents = object_half_extents(obj)
            model.geom_size[geom] = object_geom_size(obj)
            model.geom_rbound[geom] = np.linalg.norm(half_extents)
            model.geom_aabb[geom] = [0.0, 0.0, 0.0, *half_extents]
            model.bvh_aabb[model.body_bvhadr[body]] = [0.0, 0.0, 0.0, *half_extents]
            model.body_inertia[body] = object_inertia(obj)
            model.geom_rgba[geom] = COLORS[obj.color]
            model.site_size[self.goal_sites[index], 0] = obj.half_size
            model.site_rgba[self.goal_sites[index]] = (*COLORS[obj.color][:3], 0.35)
        mujoco.mj_setConst(model, self.data)
        self.objects = objects

    def _set_start_pose(self, data: mujoco.MjData, arm_qpos: np.ndarray | None = None) -> None:
        arm_qpos = self.start_arm_qpos if arm_qpos is None else arm_qpos
        data.qpos[self.arm_qpos_addresses] = arm_qpos
        data.qpos[self.finger_qpos_addresses] = FINGER_MAX_OPENING
        data.ctrl[self.arm_actuators] = arm_qpos
        data.ctrl[self.gripper_actuator] = GRIPPER_OPEN_CTRL

    def _place_objects(self, data: mujoco.MjData, positions: np.ndarray, yaws: np.ndarray) -> None:
        for address, position, yaw in zip(self.object_qpos_addresses, positions, yaws):
            data.qpos[address : address + 3] = position
            data.qpos[address + 3 : address + 7] = yaw_quaternion(float(yaw))

    def reset(
        self, positions: np.ndarray, yaws: np.ndarray, settle_steps: int = 50, ee_start: np.ndarray | None = None
    ) -> None:
        """Put the arm at its start pose (gripper open, pointing down) and the objects at `positions` (n, 3) / `yaws`, then settle.

        `ee_start`: start the end effector there instead of at `START_EE_POSITION` (the arm posed by IK).
        """
        mujoco.mj_resetData(self.model, self.data)
        self._set_start_pose(self.data)
        if ee_start is not None:
            self._set_start_pose(self.data, self.ik.solve(self.data.qpos, np.asarray(ee_start, float), self.down_quat))
        self._place_objects(self.data, np.asarray(positions, float), np.asarray(yaws, float))
        mujoco.mj_forward(self.model, self.data)
        for _ in range(settle_steps):
            mujoco.mj_step(self.model, self.data)
        self._bad_value_warnings = self._count_bad_value_warnings()

    def _count_bad_value_warnings(self) -> int:
        return sum(int(self.data.warning[w].number) for w in BAD_VALUE_WARNINGS)

    def step(self, action: np.ndarray) -> None:
        """One control step with an already validated and clipped (4,) action."""
        target = np.minimum(np.maximum(self.ee_position() + MAX_EE_STEP * action[:3], WORKSPACE_LOW), WORKSPACE_HIGH)
        start = self.data.ctrl[self.arm_actuators]
        goal = self.ik.solve(self.data.qpos, target, self.down_quat)
        self.data.ctrl[self.gripper_actuator] = GRIPPER_OPEN_CTRL * (1.0 - float(action[3])) / 2.0
        # A linear ramp of the servo targets over the substeps: step targets jerk the hand and drop grasped objects.
        ramp = start + np.outer(_RAMP_FRACTIONS, goal - start)
        ctrl, model, data = self.data.ctrl, self.model, self.data
        arm = self._arm_ctrl_slice
        for targets in ramp:
            ctrl[arm] = targets
            mujoco.mj_step(model, data)

    def move_to(self, target: np.ndarray, gripper: float) -> None:
        """One position-mode step: the end effector goes to `target` (clipped to the position box) along a straight
        line in `POSITION_MOVE_SUBSTEPS` substeps, then holds there until `POSITION_SUBSTEPS`; `gripper` as in `step`."""
        target = np.minimum(np.maximum(np.asarray(target, float), POSITION_BOX_LOW), POSITION_BOX_HIGH)
        self.data.ctrl[self.gripper_actuator] = GRIPPER_OPEN_CTRL * (1.0 - float(gripper)) / 2.0
        start_ctrl = self.data.ctrl[self.arm_actuators].copy()
        plan = self._line_plan(
            self.ee_position(),
            target,
            start_ctrl,
            self.data.qpos[self.arm_qpos_addresses],
            POSITION_MOVE_SUBSTEPS,
            POSITION_SUBSTEPS,
        )
        for _ in self._run_plan(plan, len(plan)):
            pass

    def _line_plan(
        self,
        start: np.ndarray,
        end: np.ndarray,
        start_ctrl: np.ndarray,
        seed_arm_qpos: np.ndarray,
        move_substeps: int,
        total_substeps: int,
    ) -> np.ndarray:
        """(total_substeps, 7) servo targets moving the end effector from `start` to `end` on a straight line.

        IK waypoints every `WAYPOINT_SUBSTEPS` along the line (minimum-jerk timing over `move_substeps`), each
        solved from the previous one, with the servo targets interpolated linearly between them; then held.
        """
        count = max(1, int(np.ceil(move_substeps / WAYPOINT_SUBSTEPS)))
        qpos = self.data.qpos.copy()
        knots = [np.asarray(start_ctrl, float)]
        arm = np.asarray(seed_arm_qpos, float)
        for fraction in _minimum_jerk(np.arange(1, count + 1) / count):
            qpos[self.arm_qpos_addresses] = arm
            arm = self.ik.solve(qpos, start + fraction * (end - start), self.down_quat)
            knots.append(arm)
        knots = np.array(knots)
        position = np.minimum(np.arange(0, total_substeps + 1) / move_substeps, 1.0) * count  # in knot units
        index = np.minimum(np.floor(position).astype(int), count - 1)
        weight = (position - index)[:, None]
        path = knots[index] * (1.0 - weight) + knots[index + 1] * weight
        # Velocity feed-forward: a servo kp (q* - q) - kv dq lags a moving target by (kv / kp) dq; lead it by as much.
        velocity = np.diff(path, axis=0) / PHYSICS_TIMESTEP
        return np.clip(path[1:] + self._servo_lag * velocity, self._arm_ctrl_low, self._arm_ctrl_high)

    def _run_plan(self, plan: np.ndarray, chunk: int):
        """Feed the servo targets `plan` (one row per substep) to the arm; yields after every `chunk` substeps."""
        ctrl, model, data = self.data.ctrl, self.model, self.data
        arm = self._arm_ctrl_slice
        for index, targets in enumerate(plan, start=1):
            ctrl[arm] = targets
            mujoco.mj_step(model, data)
            if index % chunk == 0 or index == len(plan):
                yield index

    def held_object(self) -> int | None:
        """The object the gripper holds off its support (both fingers on it, lifted, resting on nothing), else None."""
        from affordhub.sim.interaction import resting_pairs

        positions = self.object_positions()
        half = [obj.half_size for obj in self.objects]
        supported = {top for top, _ in resting_pairs(positions, half)}
        for index in range(len(self.objects)):
            lifted = positions[index, 2] - half[index] > 0.005
            if lifted and index not in supported and self._between_fingers(index):
                return index
        return None

    def _both_fingers_touch(self, object_index: int) -> bool:
        geom = self.object_geoms[object_index]
        bodies = set()
        for contact in self.data.contact[: self.data.ncon]:
            pair = (int(contact.geom1), int(contact.geom2))
            if geom in pair:
                other = pair[1] if pair[0] == geom else pair[0]
                if other in self.finger_geoms:
                    bodies.add(int(self.model.geom_bodyid[other]))
        return len(bodies) == 2

    def retreat(self):
        """Take the arm out of the overhead view, back to the start pose, without disturbing the objects.

        A generator: it yields after every control step's worth (`SUBSTEPS`) of simulation, so callers can record
        frames; iterate it to the end. The path, each leg a straight line at most `RETREAT_SPEED` on average:
        1. hold still where the arm is (its last servo targets may press into an object, as a push ends);
        2. fingers against an object that is not between them (after a push): slide `RETREAT_BACK_OFF` away from it,
           level, since opening the fingers would shove it;
        3. open the gripper in place; an object held off its support is first put down straight below (on the
           table or the object under it) and then let go;
        4. rise straight up to the start height (or 5 cm above the highest object top if that is higher), go across
           to above the start position and down to it; then ramp the arm joints to exactly the start pose (the
           pose of the goal images) and hold it for `RETREAT_SETTLE_SUBSTEPS`.
        """
        data = self.data
        arm_qpos = data.qpos[self.arm_qpos_addresses].copy()
        held = self.held_object()
        ee = self.ee_position()
        positions = self.object_positions()
        pushed = [
            i for i in range(len(self.objects)) if i != held and self.fingers_touch(i) and not self._between_fingers(i)
        ]
        if not pushed and held is None:
            data.ctrl[self.gripper_actuator] = GRIPPER_OPEN_CTRL
        yield from self._run_plan(np.repeat(arm_qpos[None], RETREAT_OPEN_SUBSTEPS, axis=0), SUBSTEPS)
        ctrl = arm_qpos
        if held is not None:  # put it down straight below, where it would land, then let go
            obj = self.objects[held]
            below = [
                i
                for i in range(len(self.objects))
                if i != held
                and np.linalg.norm(positions[i, :2] - positions[held, :2]) < self.objects[i].half_size + obj.half_size
            ]
            support = max([positions[i, 2] + self.objects[i].half_size for i in below], default=0.0)
            down = ee - np.array([0.0, 0.0, positions[held, 2] - (support + obj.half_size + RETREAT_PUT_DOWN_GAP)])
            plan = self._retreat_leg(ee, down, ctrl)
            yield from self._run_plan(plan, SUBSTEPS)
            ctrl, ee = plan[-1], down
            data.ctrl[self.gripper_actuator] = GRIPPER_OPEN_CTRL
            yield from self._run_plan(np.repeat(ctrl[None], RETREAT_OPEN_SUBSTEPS, axis=0), SUBSTEPS)
        if pushed:
            away = ee[:2] - positions[pushed, :2].mean(axis=0)
            back = np.array([*(ee[:2] + RETREAT_BACK_OFF * away / max(np.linalg.norm(away), 1e-9)), ee[2]])
            plan = self._retreat_leg(ee, back, ctrl)
            yield from self._run_plan(plan, SUBSTEPS)
            ctrl, ee = plan[-1], back
            if held is None:
                data.ctrl[self.gripper_actuator] = GRIPPER_OPEN_CTRL
                yield from self._run_plan(np.repeat(ctrl[None], RETREAT_OPEN_SUBSTEPS, axis=0), SUBSTEPS)
        tops = [p[2] + obj.half_size for p, obj in zip(self.object_positions(), self.objects)]
        height = max(ee[2], START_EE_POSITION[2], max(tops, default=0.0) + 0.05)
        path = [ee, np.array([ee[0], ee[1], height]), np.array([*START_EE_POSITION[:2], height]), START_EE_POSITION]
        plans = []
        for start, end in itertools.pairwise(path):
            if np.linalg.norm(end - start) > 1e-4:
                plans.append(self._retreat_leg(start, end, ctrl))
                ctrl = plans[-1][-1]
        plans += [
            ctrl + np.outer(_RAMP_FRACTIONS, self.start_arm_qpos - ctrl),
            np.repeat(self.start_arm_qpos[None], RETREAT_SETTLE_SUBSTEPS, axis=0),
        ]
        yield from self._run_plan(np.concatenate(plans), SUBSTEPS)

    def _retreat_leg(self, start: np.ndarray, end: np.ndarray, ctrl: np.ndarray) -> np.ndarray:
        """Servo targets for one straight retreat leg, in whole control steps at `RETREAT_SPEED` on average."""
        seconds = float(np.linalg.norm(end - start)) / RETREAT_SPEED
        substeps = SUBSTEPS * max(1, int(np.ceil(seconds / (SUBSTEPS * PHYSICS_TIMESTEP))))
        return self._line_plan(start, end, ctrl, ctrl, substeps, substeps)

    def _between_fingers(self, object_index: int) -> bool:
        """Both fingers touch the object and the gripper is not closed: it is grasped (held up or not)."""
        return self.gripper_opening() >= 0.01 and self._both_fingers_touch(object_index)

    def ee_position(self, data: mujoco.MjData | None = None) -> np.ndarray:
        """World position of the gripper's pad centre."""
        return (data or self.data).site_xpos[self.ee_site].copy()

    def gripper_opening(self) -> float:
        """Distance between the two fingers in metres (0 closed, 0.08 fully open)."""
        return float(self.data.qpos[self.finger_qpos_addresses].sum())

    def object_positions(self) -> np.ndarray:
        """(n, 3) world positions of the object centres."""
        return self.data.qpos[self._object_position_index]

    def object_yaws(self) -> np.ndarray:
        """(n,) yaw of each object about world z (meaningful while it rests upright)."""
        yaws = []
        for address in self.object_qpos_addresses:
            w, x, y, z = self.data.qpos[address + 3 : address + 7]
            yaws.append(math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
        return np.array(yaws)

    def fingers_touch(self, object_index: int) -> bool:
        """Whether any finger geom is in contact with the object."""
        geom = self.object_geoms[object_index]
        contacts = self.data.contact[: self.data.ncon]
        pairs = np.stack([contacts.geom1, contacts.geom2], axis=1) if self.data.ncon else np.zeros((0, 2), int)
        touching_object = (pairs == geom).any(axis=1)
        touching_finger = np.isin(pairs, self.finger_geoms).any(axis=1)
        return bool((touching_object & touching_finger).any())

    def instability(self) -> str:
        """A reason when the simulation went wrong (NaN state, bad accelerations, object through the table), else ''."""
        data = self.data
        if not (np.isfinite(data.qpos).all() and np.isfinite(data.qvel).all()):
            return "NaN or inf in the simulation state"
        if self._count_bad_value_warnings() > self._bad_value_warnings:
            return "MuJoCo found NaN, inf or huge values in the state (it reset the simulation)"
        positions = self.object_positions()
        if positions.size and positions[:, 2].min() < 0.0:  # below the table top: over the table or fallen off?
            over_table = (np.abs(positions[:, :2] - TABLE_CENTER[:2]) < TABLE_HALF_SIZE[:2]).all(axis=1)
            for index in np.flatnonzero(over_table & (positions[:, 2] < 0.0)):
                return f"{self.objects[index].name} went through the table (z = {positions[index, 2]:.3f} m)"
        squared_speeds = (data.qvel[self._object_velocity_index] ** 2).sum(axis=1)
        if squared_speeds.size and squared_speeds.max() > MAX_OBJECT_SPEED**2:
            index = int(squared_speeds.argmax())
            return f"{self.objects[index].name} moves at {np.sqrt(squared_speeds[index]):.1f} m/s"
        return ""

    def configuration_data(
        self, positions: np.ndarray, yaws: np.ndarray, ee_position: np.ndarray | None, gripper_opening: float
    ) -> mujoco.MjData:
        """A scratch `MjData` posed (kinematics only) with objects at `positions` and the gripper at `ee_position`.

        `ee_position=None` leaves the arm at its start pose. Used to render goal images.
        """
        data = self._scratch
        mujoco.mj_resetData(self.model, data)
        self._set_start_pose(data)
        if ee_position is not None:
            data.qpos[self.arm_qpos_addresses] = self.ik.solve(data.qpos, np.asarray(ee_position), self.down_quat)
        data.qpos[self.finger_qpos_addresses] = np.clip(gripper_opening / 2, 0.0, FINGER_MAX_OPENING)
        self._place_objects(data, np.asarray(positions, float), np.asarray(yaws, float))
        mujoco.mj_forward(self.model, data)
        return data

    def render(
        self,
        camera: str,
        height: int,
        width: int,
        data: mujoco.MjData | None = None,
        show_goals: bool = False,
        goal_positions: np.ndarray | None = None,
    ) -> np.ndarray:
        """An (height, width, 3) uint8 RGB image from `camera`; `show_goals` draws the goal sites (videos only)."""
        renderer = self._renderers.get((height, width))
        if renderer is None:
            renderer = self._renderers[(height, width)] = make_renderer(self.model, height, width)
        if show_goals and goal_positions is not None:
            target = data or self.data
            for site, position in zip(self.goal_sites, goal_positions):
                # World-body sites: set the model pose and the already computed world pose alike.
                self.model.site_pos[site] = position
                target.site_xpos[site] = position
        renderer.update_scene(data or self.data, camera=camera, scene_option=self._goal_option if show_goals else None)
        return renderer.render().copy()

    def object_visibility(self, camera: str = "overhead", size: int = 64) -> np.ndarray:
        """(n,) share of each object's pixels that `camera` sees with the arm, of those it sees without the arm.

        Segmentation renders at `size` x `size`, with and without the Panda's geoms (group 2): 1.0 = the arm hides
        nothing of it. NaN for an object out of the camera's view even without the arm (off the table, or pushed
        out of the picture): the arm does not occlude it, it is simply not there.
        """
        renderer = self._renderers.get((size, size))
        if renderer is None:
            renderer = self._renderers[(size, size)] = make_renderer(self.model, size, size)
        no_arm = mujoco.MjvOption()
        no_arm.geomgroup[2] = 0
        counts = []
        renderer.enable_segmentation_rendering()
        try:
            for option in (None, no_arm):
                renderer.update_scene(self.data, camera=camera, scene_option=option)
                segmentation = renderer.render()
                geom_ids = np.where(segmentation[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), segmentation[..., 0], -1)
                counts.append(np.array([(geom_ids == geom).sum() for geom in self.object_geoms], dtype=float))
        finally:
            renderer.disable_segmentation_rendering()
        with_arm, without_arm = counts
        return np.divide(with_arm, without_arm, out=np.full_like(with_arm, np.nan), where=without_arm > 0)

    def close(self) -> None:
        """Release the OpenGL contexts."""
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers.clear()

"""End-effector control of the Panda: damped-least-squares inverse kinematics.

`EndEffectorIK.solve` maps an absolute end-effector target position (with the gripper pointing down) to
7 arm joint positions, which the caller feeds to the Panda's position servos. It iterates on a scratch
`MjData` from the measured joint positions, so the simulation state is never touched.

The rotation error is taken in the world frame (q_target * q_current^-1 -> angular velocity); the
local-frame `mju_subQuat` makes this task diverge.
"""

from __future__ import annotations

import numpy as np

from affordhub.sim.rendering import mujoco


def _as_slice_if_contiguous(indices: list[int]) -> slice | np.ndarray:
    """A slice for consecutive indices (views instead of copies in the inner loop), else an index array."""
    indices = [int(i) for i in indices]
    if indices == list(range(indices[0], indices[0] + len(indices))):
        return slice(indices[0], indices[0] + len(indices))
    return np.array(indices)


class EndEffectorIK:
    """6-D DLS IK (position + fixed orientation) for one site, with a null-space pull toward a rest pose."""

    def __init__(
        self,
        model: mujoco.MjModel,
        site: str,
        joint_names: list[str],
        rest_qpos: np.ndarray,
        *,
        damping: float = 0.01,
        rotation_weight: float = 0.5,
        nullspace_gain: float = 0.1,
        max_iterations: int = 20,
        tolerance: float = 1e-4,
    ):
        self.model = model
        self.scratch = mujoco.MjData(model)
        self.site_id = model.site(site).id
        joint_ids = [model.joint(name).id for name in joint_names]
        self.qpos_addresses = _as_slice_if_contiguous([model.jnt_qposadr[j] for j in joint_ids])
        self.dof_addresses = _as_slice_if_contiguous([model.jnt_dofadr[j] for j in joint_ids])
        self.joint_low = model.jnt_range[joint_ids, 0].copy()
        self.joint_high = model.jnt_range[joint_ids, 1].copy()
        self.rest_qpos = np.asarray(rest_qpos, dtype=float)
        self.damping = damping
        self.rotation_weight = rotation_weight
        self.nullspace_gain = nullspace_gain
        self.max_iterations = max_iterations
        self.tolerance = tolerance
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))
        self._damping_eye = damping**2 * np.eye(6)
        self._tolerance_squared = tolerance**2

    def site_quaternion(self, data: mujoco.MjData) -> np.ndarray:
        """The site's world orientation as a (w, x, y, z) quaternion."""
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, data.site_xmat[self.site_id])
        return quat

    def solve(self, qpos: np.ndarray, target_pos: np.ndarray, target_quat: np.ndarray) -> np.ndarray:
        """Arm joint positions that put the site at `target_pos` / `target_quat`, starting from full `qpos`."""
        data = self.scratch
        data.qpos[:] = qpos
        q = np.array(qpos[self.qpos_addresses])
        jac = np.empty((6, len(q)))
        error = np.empty(6)
        neg_quat, error_quat, current_quat = np.empty(4), np.empty(4), np.empty(4)
        for _ in range(self.max_iterations):
            data.qpos[self.qpos_addresses] = q
            mujoco.mj_kinematics(self.model, data)
            mujoco.mj_comPos(self.model, data)
            error[:3] = target_pos - data.site_xpos[self.site_id]
            mujoco.mju_mat2Quat(current_quat, data.site_xmat[self.site_id])
            mujoco.mju_negQuat(neg_quat, current_quat)
            mujoco.mju_mulQuat(error_quat, target_quat, neg_quat)
            mujoco.mju_quat2Vel(error[3:], error_quat, 1.0)
            error[3:] *= self.rotation_weight
            if error @ error < self._tolerance_squared:
                break
            mujoco.mj_jacSite(self.model, data, self._jacp, self._jacr, self.site_id)
            jac[:3] = self._jacp[:, self.dof_addresses]
            jac[3:] = self._jacr[:, self.dof_addresses]
            jac[3:] *= self.rotation_weight
            # DLS step plus the null-space pull z toward the rest pose: dq = J+ e + (I - J+ J) z = z + J+ (e - J z),
            # with J+ = J^T (J J^T + λ²I)^-1, so one 6x6 solve with one right-hand side does both.
            pull = self.nullspace_gain * (self.rest_qpos - q)
            dq = pull + jac.T @ np.linalg.solve(jac @ jac.T + self._damping_eye, error - jac @ pull)
            q = np.minimum(np.maximum(q + dq, self.joint_low), self.joint_high)  # np.clip is slower here
        return q

"""Kinematics of the panheads: where each pantograph's base and head are, and its contact nodes.

The base point follows the track (position and canted frame at the pantograph's nominal position); the
base pose moves it by ``dx, dy`` in the track frame and rotates the pantograph about it by
``Rz(yaw) Ry(pitch) Rx(roll)``, which moves the head by the rotated lever (base point to head reference)
and turns the panhead with it. :class:`PanheadKinematics` keeps two caches, speed tricks with the plain
evaluation beside them: the frames a step asks for several times, and the bases of a block of time steps
evaluated together on a curved track.
"""

from __future__ import annotations

import math

import numpy as np

from catsim_core.solver.state import NO_POSE, Pose
from catsim_core.solver.system import System

BASE_BLOCK = 256
"""Steps whose pantograph bases are evaluated together on a curved track (see :meth:`PanheadKinematics.base`)."""


def pose_rotation(pose: Pose) -> np.ndarray:
    """``Rz(yaw) Ry(pitch) Rx(roll)`` of a base pose, (3, 3)."""
    _dx, _dy, roll, pitch, yaw = pose
    cr, sr, cp, sp_, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                               math.cos(yaw), math.sin(yaw))
    return np.array([[cy * cp, cy * sp_ * sr - sy * cr, cy * sp_ * cr + sy * sr],
                     [sy * cp, sy * sp_ * sr + cy * cr, sy * sp_ * cr - cy * sr],
                     [-sp_, cp * sr, cp * cr]])


class PanheadKinematics:
    """Base points, head frames and contact-node positions of a system's pantographs.

    Parameters
    ----------
    system : System
    """

    def __init__(self, system: System):
        self.system = system
        self._base_cache: list[dict[float, tuple[np.ndarray, np.ndarray]]] = [{} for _ in system.pantographs]
        self._frame_cache: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}

    def base_point(self, pan: int, x_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Base point of pantograph ``pan`` at ``x_m`` along its track (m), (3,), and the track frame there, (3, 3)."""
        points, frames = self.system.plan.base_points(np.array([x_m], float),
                                                      self.system.pantographs[pan].model.base_height_m)
        return points[0], frames[0]

    def head_frame(self, pan: int, x_p: float, lever: float, pose: Pose) -> tuple[np.ndarray, np.ndarray]:
        """Head reference point in the static position (m), (3,), and the pantograph frame's axes, (3, 3).

        A step asks for the same frame several times (search, contact vectors, the pose's shift): the last
        ones are remembered (read-only arrays).
        """
        key = (pan, x_p, lever, pose)
        hit = self._frame_cache.get(key)
        if hit is None:
            if len(self._frame_cache) > 8:
                self._frame_cache.clear()
            hit = self._frame_cache[key] = self._head_frame_of(pan, x_p, lever, pose)
        return hit

    def _head_frame_of(self, pan: int, x_p: float, lever: float, pose: Pose) -> tuple[np.ndarray, np.ndarray]:
        base, frame = self.base(pan, x_p)
        if pose == NO_POSE:
            rot = frame
        else:
            rot = frame @ pose_rotation(pose)
            base = base + frame[:, 0] * pose[0] + frame[:, 1] * pose[1]
        return base + rot[:, 2] * lever, rot

    def base(self, pan: int, x_p: float) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`base_point` (read-only arrays), evaluated for a block of steps at once.

        On a curved track every base evaluates the alignment, a few hundred microseconds per call. The
        pantograph's nominal positions are known in advance (``t = n dt``), so the bases of the block of
        :data:`BASE_BLOCK` steps holding ``x_p`` are computed in one vectorised call and kept. Blocks start at
        multiples of :data:`BASE_BLOCK`, so a position is always computed within the same block, whatever the
        order of the calls (a state restored from another run gives bit-identical numbers).
        """
        cache = self._base_cache[pan]
        hit = cache.get(x_p)
        if hit is not None:
            return hit
        plan = self.system.plan
        v, dt = plan.speed_m_s, plan.dt
        step = round((x_p - plan.pantograph_position_m(pan, 0)) / (v * dt)) if v > 0 else -1
        if step < 0 or plan.pantograph_position_m(pan, step) != x_p:
            return self.base_point(pan, x_p)  # not a position of the time grid: one evaluation
        first = (step // BASE_BLOCK) * BASE_BLOCK
        steps = np.arange(first, first + BASE_BLOCK)
        xs = plan.pantograph_x_m(steps[:, None])[:, pan]  # the same numbers as pantograph_x_m(n)[pan]
        inside = (xs >= 0.0) & (xs <= plan.track.length_m)
        if not inside[step - first]:
            return self.base_point(pan, x_p)  # beyond the track: let the track report it
        points, frames = plan.base_points(xs[inside], self.system.pantographs[pan].model.base_height_m)
        cache.clear()
        cache.update(zip(xs[inside].tolist(), zip(points, frames)))
        return cache[x_p]

    def head_nodes(self, pan: int, origin: np.ndarray, rot: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Global positions of the panhead's contact nodes displaced by ``q`` (m), (n_nodes, 3).

        ``origin + local @ rot.T`` written out term by term, in the order ``_compiled.head_nodes`` sums them:
        the compiled contact search gets the same nodes bit for bit.
        """
        p = self.system.pantographs[pan].model
        d = p.node_dofs
        local = p.nodes_m + np.where(d >= 0, q[np.maximum(d, 0)], 0.0)
        return origin + local[:, 0:1] * rot[:, 0] + local[:, 1:2] * rot[:, 1] + local[:, 2:3] * rot[:, 2]

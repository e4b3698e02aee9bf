"""The one geometry query of the tunnelling detector: where a segment meets a geom's surface.

MuJoCo's error handler ends the process on a geom type a ray function does not handle
(`mju_rayGeom` with a mesh or a height field), so the type decides the function here, and a
type none handles is never cast at all: `castable` lists what is, and the detector leaves the
rest out of its candidates.
- primitives (sphere, capsule, ellipsoid, cylinder, box): `mju_rayGeom`, exact;
- meshes: `mj_rayMesh`, which reads the geom's pose from an MjData: a private one whose poses
  are all the identity, since the segment is already in the geom's own frame;
- planes and height fields are half-spaces (a solid below the surface) that nothing jumps
  over; how deep a body sinks into them is the penetration detector's measure;
- signed-distance geoms (sdf) are defined by plugins with no ray query: skipped.
"""

from __future__ import annotations

import math
from typing import Protocol

import mujoco
import numpy as np
from numpy.typing import NDArray

_PRIMITIVES = frozenset(int(t) for t in (
    mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_ELLIPSOID,
    mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_BOX))
_MESH = int(mujoco.mjtGeom.mjGEOM_MESH)
SKIPPED_TYPES: dict[int, str] = {
    int(mujoco.mjtGeom.mjGEOM_PLANE): "a half-space: depth into it is penetration's measure",
    int(mujoco.mjtGeom.mjGEOM_HFIELD): "a half-space: depth into it is penetration's measure",
    int(mujoco.mjtGeom.mjGEOM_SDF): "a plugin-defined signed distance field: no ray query",
}


def castable(model: mujoco.MjModel) -> NDArray[np.bool_]:
    """Per geom: can a crossing of its surface be tested."""
    kind = model.geom_type
    return np.array([int(t) in _PRIMITIVES or (int(t) == _MESH and model.geom_dataid[g] >= 0)
                     for g, t in enumerate(kind)], dtype=bool)


class RayCaster(Protocol):
    """The geometry queries the tunnelling detector needs, answered behind the adapter."""

    def crosses(self, geom: int, start: NDArray[np.float64], end: NDArray[np.float64]) -> float:
        """Fraction in [0, 1] along start -> end (in `geom`'s own frame) where the segment
        meets geom's surface, or -1 when it does not."""
        ...

    def depth_inside(self, geom: int, point: NDArray[np.float64]) -> float:
        """How far inside geom's surface `point` (in geom's own frame) lies; <= 0 outside,
        and 0 where the geom's type has no such query (meshes)."""
        ...


def depth_inside(kind: int, size: NDArray[np.float64], p: NDArray[np.float64]) -> float:
    """Distance from p to the surface of a primitive when p is inside it (<= 0 outside)."""
    x, y, z = float(p[0]), float(p[1]), float(p[2])
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return float(size[0]) - math.sqrt(x * x + y * y + z * z)
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        axial = max(abs(z) - float(size[1]), 0.0)
        return float(size[0]) - math.sqrt(x * x + y * y + axial * axial)
    if kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return min(float(size[0]) - math.hypot(x, y), float(size[1]) - abs(z))
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        return min(float(size[0]) - abs(x), float(size[1]) - abs(y), float(size[2]) - abs(z))
    if kind == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        # the scaled radius, back in lengths by the smallest semi-axis: exact on a sphere,
        # never more than the true depth elsewhere
        r = math.sqrt((x / size[0]) ** 2 + (y / size[1]) ** 2 + (z / size[2]) ** 2)
        return (1.0 - r) * float(min(size[0], size[1], size[2]))
    return 0.0


class MujocoRays:
    """Segment/geom intersection for the castable geoms of one model."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self._model = model
        self._type = model.geom_type
        self._size = model.geom_size
        self._castable = castable(model)
        self._origin = np.zeros(3)
        self._identity = np.eye(3).reshape(-1)
        # mj_rayMesh reads the mesh geom's pose from MjData: every geom at the origin here.
        self._local = mujoco.MjData(model) if (model.geom_type == _MESH).any() else None
        if self._local is not None:
            self._local.geom_xpos[:] = 0.0
            self._local.geom_xmat[:] = self._identity

    def crosses(self, geom: int, start: NDArray[np.float64], end: NDArray[np.float64]) -> float:
        if not self._castable[geom]:
            return -1.0
        kind = int(self._type[geom])
        if kind == _MESH:
            x = mujoco.mj_rayMesh(self._model, self._local, geom, start, end - start)
        else:
            x = mujoco.mju_rayGeom(self._origin, self._identity, self._size[geom], start,
                                   end - start, kind)
        return x if 0.0 <= x <= 1.0 else -1.0

    def depth_inside(self, geom: int, point: NDArray[np.float64]) -> float:
        kind = int(self._type[geom])
        if kind not in _PRIMITIVES:
            return 0.0
        return depth_inside(kind, self._size[geom], point)

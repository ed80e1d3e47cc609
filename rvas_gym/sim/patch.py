"""The collision patch: the square of terrain PyBullet holds under the chassis for its body and arm
collisions (the tires read the terrain's own maps and never touch it). See :mod:`rvas_gym.sim.world`'s
*Terrain in PyBullet* for why it is one heightfield refilled in place.

:class:`CollisionPatch` is the part of :class:`~rvas_gym.sim.world.World` that builds, refills and
follows it; :func:`triangulated_heights` and :func:`pinned_heightfield` are shared with the render's
ground (:mod:`rvas_gym.sim.render`).
"""

from __future__ import annotations

import math
import time
import warnings

import numpy as np
import pybullet as pb

from rvas_gym.sim import terrain as terrain_mod

QUARTER_TURN = (0.0, 0.0, math.sqrt(0.5), math.sqrt(0.5))  # +90 degrees about z
"""The patch's body orientation: its rows are stored a quarter turn round (see
:meth:`CollisionPatch._refill_patch`)."""


def pinned_heightfield(c, res: float, n: int, bound: float) -> int:
    """A new ``n x n`` heightfield shape of cell ``res``, flat but for two corners at ``-bound`` and
    ``+bound``: Bullet keeps a shape's first height bounds for its life and centres it between them,
    so every later fill in place (``replaceHeightfieldIndex``) within ``+-bound`` sits at its own
    heights about the body's origin."""
    data = [0.0] * (n * n)
    data[0], data[-1] = -bound, bound
    return c.createCollisionShape(pb.GEOM_HEIGHTFIELD, meshScale=[res, res, 1.0], numHeightfieldRows=n,
                                  numHeightfieldColumns=n, heightfieldData=data)

def triangulated_heights(t: terrain_mod.Terrain, x, y) -> np.ndarray:
    """The terrain's height at world points ``(x, y)`` (broadcast), on the triangulated surface the
    tires see (:func:`rvas_gym.sim.kernel.terrain_height`, vectorised), clamped at the edges."""
    h = t.heights
    ny, nx = h.shape
    fx = np.clip((np.asarray(x, float) - t.x0) / t.resolution, 0.0, nx - 1.0)
    fy = np.clip((np.asarray(y, float) - t.y0) / t.resolution, 0.0, ny - 1.0)
    fx, fy = np.broadcast_arrays(fx, fy)
    i = np.minimum(fx.astype(int), nx - 2)
    j = np.minimum(fy.astype(int), ny - 2)
    tx, ty = fx - i, fy - j
    h00, h11 = h[j, i], h[j + 1, i + 1]
    lower = tx >= ty
    h10, h01 = h[j, i + 1], h[j + 1, i]
    return np.where(lower, h00 + tx * (h10 - h00) + ty * (h11 - h10), h00 + ty * (h01 - h00) + tx * (h11 - h01))


class CollisionPatch:
    """The collision patch of a :class:`~rvas_gym.sim.world.World` (its part of the class): one
    heightfield shape for the world's whole life, refilled in place with the terrain's triangulated
    surface around the chassis."""

    def _build_patch(self) -> None:
        """The PyBullet heightfield under the chassis: one shape for the world's whole life."""
        c = self._client
        res = 0.2 * self.params.terrain_scale
        half = int(math.ceil(0.5 * self.collision_patch / res))
        n = 2 * half + 1
        self._patch_res = res
        self._patch_n = n
        self._patch_bound = 0.5 * self.collision_patch  # heights within +-half the side of the centre's
        self._patch_shape = pinned_heightfield(c, res, n, self._patch_bound)
        # Headless, the renderers draw the coarse ground of _update_visual_terrain instead: a body
        # without a visual shape is drawn from its collision shape, and this heightfield, even
        # with alpha 0, cost EGL a full-screen pass (about 11 ms of a 480x360 frame). A speck of a
        # visual, buried under the patch, leaves nothing of it to draw.
        speck = -1 if self.gui else c.createVisualShape(pb.GEOM_SPHERE, radius=1e-3, rgbaColor=[0, 0, 0, 0],
                                                        visualFramePosition=[0.0, 0.0, -self._patch_bound])
        self._terrain_body = c.createMultiBody(0, self._patch_shape, speck)
        c.changeDynamics(self._terrain_body, -1, lateralFriction=0.8, restitution=0.0)
        c.setCollisionFilterGroupMask(self._terrain_body, -1, self._terrain_group, self._vehicle_group)
        if self.gui:
            c.changeVisualShape(self._terrain_body, -1, rgbaColor=[0.55, 0.5, 0.42, 1])
        self._patch_centre: tuple[float, float] | None = None
        self.patch_refills = 0
        self.patch_refill_s = 0.0

    def _refill_patch(self, x: float, y: float) -> None:
        """Centre the PyBullet heightfield on ``(x, y)``: the terrain's triangulated surface sampled
        at the patch's nodes (exact where the grids align), relative to its height at the centre."""
        t0 = time.perf_counter()
        t = self.terrain
        res, n = self._patch_res, self._patch_n
        # centre on a node of the terrain's grid when the grids share a resolution (exact copy)
        step = t.resolution if abs(t.resolution - res) < 1e-12 else res
        cx = t.x0 + round((x - t.x0) / step) * step
        cy = t.y0 + round((y - t.y0) / step) * step
        k = (np.arange(n) - (n - 1) // 2) * res
        heights = triangulated_heights(t, cx + k[None, :], cy + k[:, None])
        z_ref = float(heights[(n - 1) // 2, (n - 1) // 2])
        rel = heights - z_ref
        b = self._patch_bound
        if np.any(np.abs(rel) > b):
            warnings.warn(f"the terrain rises more than {b:g} m within the collision patch at ({cx:.1f}, {cy:.1f}): "
                          "chassis collisions there see it clipped (the tires do not)", RuntimeWarning, stacklevel=3)
            rel = np.clip(rel, -b, b)
        # Bullet splits each cell along its (i+1, j)-(i, j+1) diagonal, the tires' kernel along
        # (i, j)-(i+1, j+1): the patch's rows are stored a quarter turn round (np.rot90) and its body
        # turned back by +90 degrees about z, which maps Bullet's diagonal onto the kernel's, so the
        # chassis and the tires see one triangulated surface (a test ray-casts it)
        data = np.rot90(rel, 1).ravel().tolist()
        data[0], data[-1] = -b, b  # Bullet keeps a shape's first height bounds: pin them at the corners
        c = self._client
        c.createCollisionShape(pb.GEOM_HEIGHTFIELD, meshScale=[res, res, 1.0], numHeightfieldRows=n,
                               numHeightfieldColumns=n, heightfieldData=data, replaceHeightfieldIndex=self._patch_shape)
        c.resetBasePositionAndOrientation(self._terrain_body, [cx, cy, z_ref], QUARTER_TURN)
        self._patch_centre = (cx, cy)
        self.patch_refills += 1
        self.patch_refill_s += time.perf_counter() - t0

    def _follow(self, x: float, y: float) -> None:
        """Recentre the collision patch once the chassis is a quarter side from its centre."""
        cx, cy = self._patch_centre
        if max(abs(x - cx), abs(y - cy)) > 0.25 * self.collision_patch:
            self._refill_patch(x, y)

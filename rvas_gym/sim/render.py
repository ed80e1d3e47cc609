"""Rendering a world to RGB arrays (DIRECT mode) or in the GUI: the camera that follows the chassis,
the coarse ground the renderers draw instead of the collision patch's own heightfield, and the EGL
renderer plugin. :class:`Rendering` is that part of :class:`~rvas_gym.sim.world.World`."""

from __future__ import annotations

import math

import numpy as np
import pybullet as pb

from rvas_gym.sim import client as client_mod
from rvas_gym.sim.patch import QUARTER_TURN, pinned_heightfield, triangulated_heights


class Rendering:
    """Rendering of a :class:`~rvas_gym.sim.world.World` (its part of the class)."""

    def render(self, width: int = 640, height: int = 480, distance: float | None = None,
               yaw_deg: float = 35.0, pitch_deg: float = -25.0) -> np.ndarray:
        """An RGB frame (``height x width x 3``, uint8) from a camera following the chassis.

        Headless (DIRECT mode): with the world's ``renderer="egl"`` (or ``"auto"`` where the plugin
        loads) PyBullet's EGL OpenGL renderer, else its CPU TinyRenderer; no segmentation mask is
        computed (a third of the TinyRenderer's time).
        """
        self._require_open()
        if not (isinstance(width, int) and isinstance(height, int) and 16 <= width <= 4096 and 16 <= height <= 4096):
            raise ValueError(f"render size must be two integers in [16, 4096], got {width!r} x {height!r}")
        c = self._client
        pos, orn = c.getBasePositionAndOrientation(self.body)
        yaw = math.degrees(c.getEulerFromQuaternion(orn)[2])
        dist = distance if distance is not None else 3.2 * self.params.body_size[0]
        view = c.computeViewMatrixFromYawPitchRoll(pos, dist, yaw + yaw_deg, pitch_deg, 0.0, 2)
        proj = c.computeProjectionMatrixFOV(50.0, width / height, 0.01 * dist, 100.0 * dist)
        if not self.gui:
            self._update_visual_terrain()
        which = pb.ER_BULLET_HARDWARE_OPENGL if self.renderer == "egl" else pb.ER_TINY_RENDERER
        _, _, rgba, _, _ = c.getCameraImage(width, height, view, proj, renderer=which, shadow=1,
                                            lightDirection=[0.4, -0.3, 1.0], flags=pb.ER_NO_SEGMENTATION_MASK)
        return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3].copy()

    render_resolution = 0.4
    """Cell of the rendered terrain mesh, m (times the vehicle's ``terrain_scale``)."""

    render_tile = 4.0
    """Side of one tile of the rendered ground, m (times the vehicle's ``terrain_scale``). EGL draws
    PyBullet's two-by-two checker on every heightfield, so on tiles laid on a world-fixed grid the
    ground shows a checker of half this side that stays put as the vehicle drives over it (the
    TinyRenderer draws the ground in one plain colour)."""

    def _update_visual_terrain(self) -> None:
        """Refill the render's coarse ground over the collision patch's square when the patch has
        moved or the terrain changed; built once, at the first render, with the patch's own
        heightfield kept out of the renderers (see :meth:`~rvas_gym.sim.patch.CollisionPatch._build_patch`).

        The ground is a square of :attr:`render_tile` tiles on a world-fixed grid, each a heightfield
        shape on a body that collides with nothing (collision group and mask 0), refilled in place
        like the patch (``replaceHeightfieldIndex``): PyBullet never frees a shape, so new meshes per
        refill would leak about a megabyte each time. Bullet draws a heightfield about the middle of
        the height bounds of its first fill; each tile's are pinned at +-half the patch's side at
        creation, so every later fill is drawn at the terrain's own height (nodes exact)."""
        key = (id(self.terrain), self._patch_centre)
        if self._patch_centre is None or key == self._visual_key:
            return
        c = self._client
        res = self.render_resolution * self.params.terrain_scale
        cells = max(1, int(round(self.render_tile / self.render_resolution)))  # cells per tile side
        tile = cells * res
        per_side = int(math.ceil(self.collision_patch / tile)) + 1  # covers the patch at any offset
        half = 0.5 * self.collision_patch
        cx, cy = self._patch_centre
        x0 = math.floor((cx - half) / tile) * tile
        y0 = math.floor((cy - half) / tile) * tile
        k = np.arange(per_side * cells + 1) * res
        heights = triangulated_heights(self.terrain, x0 + k[None, :], y0 + k[:, None])
        b = self._patch_bound
        n = cells + 1
        if not self._visual_bodies:
            for _ in range(per_side * per_side):
                shape = pinned_heightfield(c, res, n, b)
                body = c.createMultiBody(0, shape)
                c.setCollisionFilterGroupMask(body, -1, 0, 0)
                # plain colour: PyBullet's checker texture on heightfields costs the software
                # renderer a sixth of a frame (EGL keeps its checker whatever is asked)
                c.changeVisualShape(body, -1, rgbaColor=[0.55, 0.5, 0.42, 1], textureUniqueId=-1)
                self._visual_bodies.append((body, shape))
        for t, (body, shape) in enumerate(self._visual_bodies):
            i, j = divmod(t, per_side)
            h = heights[i * cells:(i + 1) * cells + 1, j * cells:(j + 1) * cells + 1]
            z_ref = float(h[cells // 2, cells // 2])
            # stored a quarter turn round and the body turned back, as the collision patch
            data = np.rot90(np.clip(h - z_ref, -b, b), 1).ravel().tolist()
            c.createCollisionShape(pb.GEOM_HEIGHTFIELD, meshScale=[res, res, 1.0], numHeightfieldRows=n,
                                   numHeightfieldColumns=n, heightfieldData=data, replaceHeightfieldIndex=shape)
            c.resetBasePositionAndOrientation(body, [x0 + (j + 0.5) * tile, y0 + (i + 0.5) * tile, z_ref], QUARTER_TURN)
        self._visual_key = key

    def _load_egl(self) -> None:
        """PyBullet's EGL renderer plugin (OpenGL without a display: a GPU's, or Mesa's llvmpipe on
        the CPU); ``renderer="auto"`` falls back to the TinyRenderer where it does not load."""
        pid = client_mod.load_egl_plugin(self._client)
        if pid < 0:
            if self._renderer_asked == "egl":
                raise ValueError("renderer='egl': PyBullet's EGL plugin did not load here (use 'tiny' or 'auto')")
            return
        self._egl_plugin = pid
        self.renderer = "egl"

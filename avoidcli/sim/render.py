"""The headless PyBullet camera: the world's scene (walls, ground, obstacles, their greys and
textures) rendered from the drone's pose, and the depth scan and per-pixel distances from its z-buffer."""

from __future__ import annotations

import atexit
import copy
import math
import shutil
import tempfile
from pathlib import Path

import numpy as np

from avoidcli.config import SimConfig
from avoidcli.formats.world import Obstacle, World
from avoidcli.sim.pose import Pose
from avoidcli.util.quiet import import_pybullet

pb = import_pybullet()
_texture_dir: Path | None = None  # where this process's texture PNGs are (texture_file)
WALL_THICKNESS_M = 0.1  # of the walls and the ground
TEXTURE_PIXELS = 64  # side of a texture image; PyBullet stretches it over each face


def body_rotation(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """The body's attitude as a rotation matrix (body to world): Rz(yaw) Ry(pitch) Rx(roll), the world's
    z up, the body's x forward and y left, pitch positive nose down (avoidcli/sim/quadrotor.py)."""
    cy, sy, cp, sp, cr, sr = (
        math.cos(yaw),
        math.sin(yaw),
        math.cos(pitch),
        math.sin(pitch),
        math.cos(roll),
        math.sin(roll),
    )
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


def texture_image(name: str) -> np.ndarray:
    """The pattern of texture ``name`` as a (64, 64) uint8 image. The renderer multiplies it
    with the surface's colour, so 255 keeps the colour and 128 halves it. Fixed patterns (no
    randomness): a world's look is its file."""
    n = TEXTURE_PIXELS
    yy, xx = np.indices((n, n))
    if name == "checker":
        on = ((yy // 8) + (xx // 8)) % 2 == 0
    elif name == "stripes":
        on = (xx // 6) % 2 == 0
    elif name == "noise":
        on = np.random.default_rng(12345).random((n // 4, n // 4)).repeat(4, 0).repeat(4, 1) < 0.5
    else:
        raise ValueError(f"unknown texture {name!r}")
    return np.where(on, 255, 128).astype(np.uint8)


def texture_file(name: str) -> Path:
    """A PNG of ``texture_image(name)`` (PyBullet loads textures only from files), written
    once per process into a temporary folder that is removed at exit."""
    global _texture_dir
    if _texture_dir is None:
        _texture_dir = Path(tempfile.mkdtemp(prefix="avoid-textures-"))
        atexit.register(shutil.rmtree, _texture_dir, True)
    path = _texture_dir / f"{name}.png"
    if not path.is_file():
        import cv2  # OpenCV loads only where pictures are written

        cv2.imwrite(str(path), np.repeat(texture_image(name)[:, :, None], 3, axis=2))
    return path


class Renderer:
    """The world as a PyBullet scene (DIRECT mode, TinyRenderer) and the forward camera.

    Bodies have visual shapes only: collision is computed exactly by ``Geometry``,
    so PyBullet's job is the picture.
    """

    def __init__(self, world: World, sim: SimConfig, mode: int | None = None):
        self.sim = sim = copy.deepcopy(sim)  # the scene is built for this config: later edits must not reach it
        cam = sim.camera
        # DIRECT (headless TinyRenderer) for every frame a policy sees; GUI only for avoid fly's window
        self.client = pb.connect(pb.DIRECT if mode is None else mode)
        # Per body: id, colour, and a bounding circle (x, y, r) for view culling.
        self.bodies: list[int] = []
        self.colours: list[list[float]] = []
        self._circles: list[tuple[float, float, float]] = []
        self._textures: dict[str, int] = {}
        self._add_panels(world)
        self._add_end_walls_and_obstacles(world)
        # Only a world that names a light direction passes one: the default picture stays PyBullet's own
        self.light = {"lightDirection": list(world.light_direction)} if world.light_direction is not None else {}
        self.world_width = world.width_m
        self.circles = np.array(self._circles, dtype=np.float64)
        self.shown = np.ones(len(self.bodies), dtype=bool)
        self.projection = pb.computeProjectionMatrixFOV(
            cam.fov_deg, cam.width / cam.height, cam.near_m, cam.far_m, physicsClientId=self.client
        )
        self.pitch = math.radians(cam.pitch_deg)
        # tan of half the horizontal field of view, widened a little so nothing pops at the edges
        self.tan_half_hfov = cam.width / cam.height * math.tan(math.radians(cam.fov_deg) / 2) * 1.05
        self.tan_half_diagonal = math.hypot(self.tan_half_hfov, math.tan(math.radians(cam.fov_deg) / 2) * 1.05)
        self._ray_lengths: np.ndarray | None = None  # per pixel, its ray's length per metre of depth (distance_m)
        self.t_s = 0.0  # seconds into the flight of the moving obstacles' places (move_obstacles)
        # which body each pixel shows, drawn only where image_flow needs it (the privileged flow, flow scans)
        self.segmentation = sim.privileged_flow

    def _add_body(self, shape: int, pos, rgb, radius_2d: float, texture: str | None = None, **kw) -> None:
        c = self.client
        vis = pb.createVisualShape(shape, rgbaColor=[*rgb, 1.0], physicsClientId=c, **kw)
        self.bodies.append(pb.createMultiBody(0, -1, vis, basePosition=pos, physicsClientId=c))
        self.colours.append([*rgb, 1.0])
        self._circles.append((pos[0], pos[1], radius_2d))
        if texture is not None:
            if texture not in self._textures:
                self._textures[texture] = pb.loadTexture(str(texture_file(texture)), physicsClientId=c)
            pb.changeVisualShape(self.bodies[-1], -1, textureUniqueId=self._textures[texture], physicsClientId=c)

    def _add_panels(self, world: World) -> None:
        """The ground and the long walls, cut into panels: TinyRenderer does not clip triangles at the
        near plane, so one 100 m box loses whole faces near the camera. On a long map only a window of
        panels around the camera can be seen: a fixed pool of panels per row follows the camera (panel i
        lives in slot i mod pool), so a frame costs the same on a 1 km map as on a 50 m one. Panels are
        identical boxes, so the picture is exactly that of the full row."""
        cam = self.sim.camera
        L, W, H, t = world.length_m, world.width_m, world.wall_height_m, WALL_THICKNESS_M
        n_panels = max(1, int(math.ceil(L / cam.panel_m)))
        self.panel_len = pl = L / n_panels
        ground = (0.0, -t / 2, [pl / 2, W / 2 + 1, t / 2], world.ground_rgb, math.hypot(pl / 2, W / 2 + 1))
        rows = [  # (centre y, centre z, half extents, colour, bounding radius, texture) of each row of panels
            (*ground, world.ground_texture),
            (-W / 2 - t / 2, H / 2, [pl / 2, t / 2, H / 2], world.wall_rgb, pl / 2, world.wall_texture),
            (W / 2 + t / 2, H / 2, [pl / 2, t / 2, H / 2], world.wall_rgb, pl / 2, world.wall_texture),
        ]
        # The frustum reaches far_m in depth, so along the map up to far_m / cos(half fov)
        tan_h = cam.width / cam.height * math.tan(math.radians(cam.fov_deg) / 2)
        reach = cam.far_m * math.sqrt(1 + tan_h**2) + W + 2 * pl
        self.pool = min(n_panels, int(math.ceil(reach / pl)) + 2) if cam.cull else n_panels
        self.n_panels = n_panels
        self.panel_rows = rows
        self.panel_bodies: list[list[int]] = []  # per row, per slot: index into self.bodies
        for yc, zc, half, rgb, rad, tex in rows:
            slots = []
            for i in range(self.pool):
                slots.append(len(self.bodies))
                self._add_body(pb.GEOM_BOX, [(i + 0.5) * pl, yc, zc], rgb, rad, tex, halfExtents=half)
            self.panel_bodies.append(slots)
        self.slot_panel = np.arange(self.pool)  # which panel each slot shows now

    def _add_end_walls_and_obstacles(self, world: World) -> None:
        L, W, H, t = world.length_m, world.width_m, world.wall_height_m, WALL_THICKNESS_M
        for x in (-t / 2, L + t / 2):
            half = [t / 2, W / 2 + t, H / 2]
            self._add_body(pb.GEOM_BOX, [x, 0, H / 2], world.wall_rgb, W / 2 + t, world.wall_texture, halfExtents=half)
        self.movers: list[tuple[int, Obstacle]] = []  # (index into self.bodies, obstacle) of each moving one
        for o in world.obstacles:
            if o.motion is not None:
                self.movers.append((len(self.bodies), o))
            pos = [o.x_m, o.y_m, o.height_m / 2]
            if o.shape == "cylinder":
                self._add_body(
                    pb.GEOM_CYLINDER, pos, o.rgb, o.radius_m, o.texture, radius=o.radius_m, length=o.height_m
                )
            else:
                half = [o.size_x_m / 2, o.size_y_m / 2, o.height_m / 2]
                self._add_body(pb.GEOM_BOX, pos, o.rgb, o.bounding_radius_m, o.texture, halfExtents=half)

    def move_obstacles(self, t_s: float) -> None:
        """Put every moving obstacle where its path has it ``t_s`` seconds into the flight (its bounding
        circle too, for the view culling); a world without any is left as it was built."""
        self.t_s = t_s  # where image_flow takes the moving obstacles' velocities
        for b, o in self.movers:
            y = o.y_at(t_s)
            if y != self.circles[b, 1]:
                pos = [o.x_m, y, o.height_m / 2]
                pb.resetBasePositionAndOrientation(self.bodies[b], pos, [0, 0, 0, 1], physicsClientId=self.client)
                self.circles[b, 1] = y

    def visible(self, pose: Pose) -> np.ndarray:
        """Which bodies can appear in the frame at ``pose``: bounding circle within the
        camera's range and horizontal field of view (conservative)."""
        c = self.circles
        dx, dy = c[:, 0] - pose.x_m, c[:, 1] - pose.y_m
        ch, sh = math.cos(pose.heading_rad), math.sin(pose.heading_rad)
        ahead = dx * ch + dy * sh
        side = np.abs(-dx * sh + dy * ch)
        r = c[:, 2]
        in_range = (ahead + r > 0) & (ahead - r < self.sim.camera.far_m)
        # a banked camera sees as far sideways as its diagonal: culled against that where the pose tilts
        tan_half = self.tan_half_hfov if pose.level else self.tan_half_diagonal
        in_fov = side - r <= np.maximum(ahead + r, 0) * tan_half + r
        return in_range & in_fov

    def place_panels(self, pose: Pose) -> None:
        """Move pooled wall and ground panels to the window of panels the camera can see."""
        if self.pool >= self.n_panels:
            return
        first = int(math.floor((pose.x_m - self.world_width - self.panel_len) / self.panel_len))
        first = min(max(first, 0), self.n_panels - self.pool)
        for i in range(first, first + self.pool):
            slot = i % self.pool
            if self.slot_panel[slot] == i:
                continue
            self.slot_panel[slot] = i
            xc = (i + 0.5) * self.panel_len
            for (yc, zc, *_), slots in zip(self.panel_rows, self.panel_bodies):
                b = slots[slot]
                pb.resetBasePositionAndOrientation(
                    self.bodies[b], [xc, yc, zc], [0, 0, 0, 1], physicsClientId=self.client
                )
                self.circles[b, 0] = xc

    def cull(self, pose: Pose) -> None:
        self.place_panels(pose)
        # A body with alpha 0 is skipped by TinyRenderer; toggling it costs ~1 us, far
        # less than drawing a body the camera cannot see (~10 us each).
        want = self.visible(pose)
        for i in np.flatnonzero(want != self.shown):
            rgba = self.colours[i] if want[i] else self.colours[i][:3] + [0.0]
            pb.changeVisualShape(self.bodies[i], -1, rgbaColor=rgba, physicsClientId=self.client)
        self.shown = want

    def view_matrix(self, pose: Pose):
        if not pose.level or any(self.sim.camera.mount_m):
            return self._body_view_matrix(pose)
        eye = [pose.x_m, pose.y_m, self.sim.altitude_m]
        cp = math.cos(self.pitch)
        target = [
            eye[0] + math.cos(pose.heading_rad) * cp,
            eye[1] + math.sin(pose.heading_rad) * cp,
            eye[2] - math.sin(self.pitch),
        ]
        return pb.computeViewMatrix(eye, target, [0, 0, 1], physicsClientId=self.client)

    def _body_view_matrix(self, pose: Pose):
        """The view of a camera fixed to the body (``sim.camera.mount_m``, ``pitch_deg``): it turns with the
        body's yaw, pitch and roll, so a bank tilts the horizon."""
        r = body_rotation(pose.heading_rad, pose.pitch_rad, pose.roll_rad)
        mx, my, mz = self.sim.camera.mount_m
        cp, sp = math.cos(self.pitch), math.sin(self.pitch)
        z = self.sim.altitude_m if pose.z_m is None else pose.z_m
        eye = [pose.x_m, pose.y_m, z] + r @ np.array([mx, my, mz])
        forward = r @ np.array([cp, 0.0, -sp])  # the camera's axis, pitched down in the body
        up = r @ np.array([sp, 0.0, cp])
        return pb.computeViewMatrix(eye.tolist(), (eye + forward).tolist(), up.tolist(), physicsClientId=self.client)

    def render(self, pose: Pose) -> np.ndarray:
        """The camera frame at ``pose``: (height, width, 3) uint8 RGB."""
        cam = self.sim.camera
        if cam.cull:
            self.cull(pose)
        _, _, rgba, depth, segmentation = pb.getCameraImage(
            cam.width,
            cam.height,
            self.view_matrix(pose),
            self.projection,
            renderer=pb.ER_TINY_RENDERER,
            # which body each pixel shows only where the privileged flow asks (image_flow)
            flags=0 if self.segmentation else pb.ER_NO_SEGMENTATION_MASK,
            physicsClientId=self.client,
            **self.light,
        )
        self.last_depth_buffer = depth  # the same draw's z-buffer: depth_scan reads it (a privileged target)
        self.last_segmentation = segmentation
        return np.asarray(rgba, dtype=np.uint8).reshape(cam.height, cam.width, 4)[:, :, :3].copy()

    def depth_scan(self) -> np.ndarray:
        """Per image column, the distance (m, along the camera's axis) to the nearest surface in the
        two middle rows (the horizon, with the camera level), from the z-buffer of the last ``render``:
        a laser scan's worth of
        geometry, (width,) float32. Privileged: training targets may use it, a policy never sees it."""
        cam = self.sim.camera
        z = np.asarray(self.last_depth_buffer, dtype=np.float64).reshape(cam.height, cam.width)
        mid = cam.height // 2
        band = z[max(0, mid - 1) : mid + 1]  # at the camera's height: the ground there lies >= 60 m away
        metres = self._linear_depth(band)
        # TinyRenderer leaves a hole (no depth, black pixels) where a panel's edge lies exactly in the
        # camera's plane (a straight flight crossing a panel boundary): read as nothing within range
        metres = np.where(np.isfinite(metres) & (metres > 0), np.minimum(metres, cam.far_m), cam.far_m)
        return metres.min(axis=0).astype(np.float32)

    def image_flow(self, pose: Pose, last_pose: Pose, t_s: float, dt_s: float) -> np.ndarray:
        """Per pixel of the last ``render`` (at ``pose``), how far the surface it shows moves sideways in
        the image per tick, in pixels (positive: to the right), from the simulator's state, not from the
        pixels: privileged (``sim.privileged_flow``), a diagnostic a shipped network never sees.

        Each pixel's point comes from the z-buffer (its depth along the camera's axis, pitch taken as
        0) and its column; its velocity is its obstacle's (a moving one's, from ``Obstacle.y_at``, by
        the body each pixel shows) or nothing; the camera's velocity is the drone's over the last tick
        (``last_pose`` to ``pose``). The camera's own turn is left out (the network knows its command):
        what is left is the flow of translation, which grows with nearness and bearing, and of the
        obstacles' own motion, the cue of a crossing obstacle that 8 frames of 32x32 show as tenths of a
        pixel. A point at bearing u/f (u pixels right of centre, f the focal length in pixels) and
        depth d moves by f (u' d - u d') / d^2 with u' = d(right)/dt over the point's lateral offset
        ``right = u d / f``. Sky and fog beyond far_m: 0."""
        cam = self.sim.camera
        z = np.asarray(self.last_depth_buffer, dtype=np.float64).reshape(cam.height, cam.width)
        depth = self._linear_depth(z)
        hit = (z < 1.0) & np.isfinite(depth) & (depth > 0)
        tan_h = cam.width / cam.height * math.tan(math.radians(cam.fov_deg) / 2)
        focal_px = (cam.width / 2) / tan_h
        u = ((np.arange(cam.width) + 0.5) - cam.width / 2)[None, :]  # pixels right of the centre
        d = np.where(hit, depth, 1.0)
        right = u * d / focal_px
        # the points' velocity in the world: a moving obstacle's along y, everything else still
        vy = np.zeros_like(d)
        seg = np.asarray(self.last_segmentation, dtype=np.int64).reshape(cam.height, cam.width)
        eps = 1e-3
        for b, o in self.movers:
            v = (o.y_at(t_s + eps) - o.y_at(t_s - eps)) / (2 * eps)
            if v:
                vy[seg == self.bodies[b]] = v
        h = pose.heading_rad
        cvx = (pose.x_m - last_pose.x_m) / dt_s  # the camera's velocity over the last tick
        cvy = (pose.y_m - last_pose.y_m) / dt_s
        rvx, rvy = -cvx, vy - cvy  # the points' velocity relative to the camera, in the world
        forward_dot = rvx * math.cos(h) + rvy * math.sin(h)
        right_dot = rvx * math.sin(h) - rvy * math.cos(h)  # the camera's right is (sin h, -cos h)
        flow = focal_px * (right_dot * d - right * forward_dot) / d**2 * dt_s
        return np.where(hit, flow, 0.0)

    def flow_scan(self, pose: Pose, last_pose: Pose, t_s: float, dt_s: float) -> np.ndarray:
        """Per image column, the sideways image motion (``image_flow``, pixels a tick) of the surface
        ``depth_scan`` measures: the nearest in the two middle rows; 0 where nothing is within range.
        (width,) float32. Privileged: a training target (train.flow_weight), never a policy's input."""
        cam = self.sim.camera
        flow = self.image_flow(pose, last_pose, t_s, dt_s)
        z = np.asarray(self.last_depth_buffer, dtype=np.float64).reshape(cam.height, cam.width)
        mid = cam.height // 2
        rows = slice(max(0, mid - 1), mid + 1)
        nearest = z[rows].argmin(axis=0)  # the z-buffer grows with depth: the smallest is the nearest
        return flow[rows][nearest, np.arange(cam.width)].astype(np.float32)

    def _linear_depth(self, z: np.ndarray) -> np.ndarray:
        """Metres along the camera's axis of z-buffer values ``z``: PyBullet's z-buffer holds
        non-linear depth in [0, 1]; this is its inverse projection (the renderer's near and far planes)."""
        cam = self.sim.camera
        with np.errstate(divide="ignore", invalid="ignore"):
            return cam.far_m * cam.near_m / (cam.far_m - (cam.far_m - cam.near_m) * z)

    def distance_m(self) -> np.ndarray:
        """Per pixel, the distance (m, along the pixel's ray from the camera) to the surface it shows, from
        the z-buffer of the last ``render``: (height, width) float64, ``inf`` where nothing lies within
        the far plane (the z-buffer's clear value, 1). What fog thins a pixel's contrast by."""
        cam = self.sim.camera
        z = np.asarray(self.last_depth_buffer, dtype=np.float64).reshape(cam.height, cam.width)
        if self._ray_lengths is None:
            # a pixel's ray is longer than its depth along the axis by |(u tan(hfov/2), v tan(vfov/2), 1)|,
            # (u, v) its centre in [-1, 1]
            tan_v = math.tan(math.radians(cam.fov_deg) / 2)
            u = ((np.arange(cam.width) + 0.5) / cam.width * 2 - 1) * tan_v * cam.width / cam.height
            v = ((np.arange(cam.height) + 0.5) / cam.height * 2 - 1) * tan_v
            self._ray_lengths = np.sqrt(1 + u[None, :] ** 2 + v[:, None] ** 2)
        metres = self._linear_depth(z) * self._ray_lengths
        return np.where(z < 1.0, metres, np.inf)

    def close(self) -> None:
        if self.client is not None and pb.isConnected(self.client):
            pb.disconnect(self.client)
        self.client = None

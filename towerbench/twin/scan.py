"""Simulated scan of the as-built tower by a depth camera on the robot's end effector.

The camera sits at the tool tip (TCP), looking along the tool axis ``+z``, with the tool's ``x`` axis as
image "up". Each viewpoint is an arm configuration; the camera pose in the *true* world is
``true_base @ fk(q)``. Images come from PyBullet's TinyRenderer in a DIRECT client that holds only the
as-built tower (``getCameraImage``); the depth buffer is converted to metric depth,
``z = f n / (f - (f - n) d)``, and back-projected through the pinhole model. The robot knows its joint
angles but not its true pose on the leg, so the cloud is expressed in the frame the robot *believes*
(the nominal world): ``p_believed = nominal_base @ inv(true_base) @ p_world``.

Sensor model: Gaussian range noise along each pixel ray (``sigma``, 1 mm by default, like a close-range
structured-light sensor at 0.3–0.6 m) and a fraction of outliers (mixed pixels / multipath) whose range is
off by 1–10 cm. The noise-free points, the owner each pixel sees and the outlier mask are kept for
evaluation.
"""

from __future__ import annotations

import contextlib
import math
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from towerbench._quiet import quiet_stdout

with quiet_stdout():
    import pybullet
    from pybullet_utils import bullet_client

from towerbench import robot as rb
from towerbench.tower import write_tower_urdf
from towerbench.tower.primitives import Primitive
from towerbench.tower.urdf import unit_cylinder_obj
from towerbench.types import FloatArray


@dataclass(frozen=True)
class Camera:
    """Pinhole depth camera.

    Attributes:
        width: Image width (px).
        height: Image height (px).
        fov_y: Vertical field of view (degrees).
        near: Near clipping plane (m).
        far: Far clipping plane (m).
        max_range: Points farther than this along the optical axis are dropped (m).
        sigma: Range noise standard deviation along the ray (m).
        outlier_fraction: Fraction of pixels replaced by outliers.
        outlier_range: (min, max) absolute range error of an outlier (m).
    """

    width: int = 160
    height: int = 120
    fov_y: float = 45.0
    near: float = 0.1
    far: float = 3.0
    max_range: float = 1.2
    sigma: float = 0.001
    outlier_fraction: float = 0.03
    outlier_range: tuple[float, float] = (0.01, 0.10)


@dataclass
class Scan:
    """A merged scan.

    Attributes:
        points: Noisy points ``(n, 3)`` in the robot's believed (nominal) world frame.
        clean: The same pixels without noise or outliers (true as-built surface), same frame.
        owner: Owner id seen by each pixel.
        outlier: Which points are simulated outliers.
        view: Viewpoint index of each point.
        viewpoints: The arm configurations used.
        origins: Sensor position of each point's view ``(n, 3)``, believed frame (for visibility).
    """

    points: FloatArray
    clean: FloatArray
    owner: np.ndarray
    outlier: np.ndarray
    view: np.ndarray
    viewpoints: FloatArray
    origins: FloatArray


def look_at_pose(eye: FloatArray, target: FloatArray, up_hint: FloatArray) -> FloatArray:
    """4×4 tool pose at ``eye`` with ``z`` toward ``target`` and ``x`` as close as possible to ``up_hint``."""
    z = np.asarray(target, float) - np.asarray(eye, float)
    z /= np.linalg.norm(z)
    x = np.asarray(up_hint, float) - np.dot(up_hint, z) * z
    if np.linalg.norm(x) < 1e-6:
        x = np.cross(z, [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    t = np.eye(4)
    t[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    t[:3, 3] = eye
    return t


def default_viewpoints(base_pose: FloatArray, mount_pose: FloatArray, n: int = 8) -> FloatArray:
    """Arm configurations that look at the leg and the members around it from the robot's side.

    Eyes lie on a ring around the shoulder on the robot's (outer) side of the leg; each looks at a point
    on the leg heel line at a height that varies with the view. Only configurations with analytic IK
    inside the joint limits are kept.

    Args:
        base_pose: Nominal arm-base pose (4×4, world).
        mount_pose: Nominal mount pose (4×4, world); its ``x`` points into the tower, ``z`` along the leg.
        n: Number of viewpoints wanted.
    """
    shoulder = base_pose[:3, :3] @ np.array([0.0, 0.0, rb.MDH_D[0]]) + base_pose[:3, 3]
    mx, my, mz = (mount_pose[:3, k] for k in range(3))
    heel = mount_pose[:3, 3]
    inv_base = np.linalg.inv(base_pose)
    out = []
    for k in range(4 * n):
        a = 2.0 * math.pi * k / n + 0.3 * (k // n)
        eye = shoulder - 0.12 * mx + 0.16 * math.cos(a) * my + 0.14 * math.sin(a) * mz
        h = float(np.dot(shoulder - heel, mz)) + 0.35 * math.sin(a + 1.0)
        target = heel + h * mz + 0.15 * math.cos(a) * my + 0.2 * mx
        pose = inv_base @ look_at_pose(eye, target, mz)
        qs, ok = rb.ik(pose)
        good = [q for q, o in zip(qs, ok, strict=True) if o]
        if good:
            # the branch with the largest manipulability: a comfortable scanning pose
            out.append(max(good, key=lambda q: float(rb.manipulability(q))))
        if len(out) == n:
            break
    return np.array(out)


class TowerScanner:
    """Renders depth images of a set of primitives in its own PyBullet DIRECT client.

    Args:
        primitives: The (as-built) tower primitives to render.
        camera: Camera model.
    """

    def __init__(self, primitives: Sequence[Primitive], camera: Camera | None = None) -> None:
        self.camera = camera or Camera()
        self._tmp = tempfile.TemporaryDirectory(prefix="towerbench-scan-")
        path = Path(self._tmp.name) / "as_built.urdf"
        # render bolts as fine meshes: PyBullet's own <cylinder> tessellation is ~1 mm off the true surface
        mesh = Path(self._tmp.name) / "unit_cylinder.obj"
        mesh.write_text(unit_cylinder_obj())
        self.link_names = write_tower_urdf(path, list(primitives), name="as_built", cylinder_mesh=str(mesh))
        with quiet_stdout():
            self._client = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
            self.tower_id = self._client.loadURDF(str(path), useFixedBase=True)

    def close(self) -> None:
        """Disconnect the client and remove the temporary URDF."""
        with contextlib.suppress(Exception):
            self._client.disconnect()
        self._tmp.cleanup()

    def __enter__(self) -> TowerScanner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def depth_points(self, cam_pose: FloatArray) -> tuple[FloatArray, FloatArray, np.ndarray]:
        """Noise-free world points, unit ray directions and link index of one depth image.

        Args:
            cam_pose: 4×4 camera pose in the world (``z`` = optical axis, ``x`` = image up).
        """
        cam = self.camera
        eye = cam_pose[:3, 3]
        fwd, up = cam_pose[:3, 2], cam_pose[:3, 0]
        right = np.cross(fwd, up)
        c = self._client
        view = c.computeViewMatrix(eye.tolist(), (eye + fwd).tolist(), up.tolist())
        aspect = cam.width / cam.height
        proj = c.computeProjectionMatrixFOV(fov=cam.fov_y, aspect=aspect, nearVal=cam.near, farVal=cam.far)
        _, _, _, depth, seg = c.getCameraImage(
            cam.width,
            cam.height,
            view,
            proj,
            renderer=pybullet.ER_TINY_RENDERER,
            flags=pybullet.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX,
        )
        d = np.reshape(np.asarray(depth, float), (cam.height, cam.width))
        seg = np.reshape(np.asarray(seg, np.int64), (cam.height, cam.width))
        z = cam.far * cam.near / (cam.far - (cam.far - cam.near) * d)  # metric depth along the axis
        tan = math.tan(math.radians(cam.fov_y) / 2.0)
        # TinyRenderer samples pixel (i, j) at image point (i, j + 1), not at the pixel centre (measured
        # against analytic planes: 1e-7 m RMS with this offset, ~1 mm with centres)
        u = (2.0 * np.arange(cam.width) / cam.width - 1.0) * tan * aspect
        v = (1.0 - 2.0 * (np.arange(cam.height) + 1.0) / cam.height) * tan
        uu, vv = np.meshgrid(u, v)
        keep = (seg >= 0) & (d < 1.0 - 1e-6) & (z < cam.max_range)
        rays = fwd + uu[keep, None] * right + vv[keep, None] * up  # z = 1 along the axis
        pts = eye + rays * z[keep, None]
        unit = rays / np.linalg.norm(rays, axis=1, keepdims=True)
        link = (seg[keep] >> 24) - 1
        return pts, unit, link

    def scan(
        self,
        viewpoints: FloatArray,
        true_base: FloatArray,
        believed_base: FloatArray,
        rng: np.random.Generator,
    ) -> Scan:
        """Scan from each arm configuration and merge the clouds in the believed frame.

        Args:
            viewpoints: Arm configurations ``(k, 6)``.
            true_base: True arm-base pose (4×4, world) used to place the camera.
            believed_base: The base pose the robot believes (nominal); the cloud is expressed with it.
            rng: Noise source.
        """
        cam = self.camera
        to_believed = np.asarray(believed_base, float) @ np.linalg.inv(true_base)
        pts, clean, owners, outl, views, eyes = [], [], [], [], [], []
        for k, q in enumerate(np.atleast_2d(viewpoints)):
            pose = true_base @ rb.fk(np.asarray(q, float))
            p, ray, link = self.depth_points(pose)
            r_noise = rng.normal(0.0, cam.sigma, len(p))
            bad = rng.random(len(p)) < cam.outlier_fraction
            lo, hi = cam.outlier_range
            r_noise[bad] = rng.uniform(lo, hi, int(bad.sum())) * rng.choice([-1.0, 1.0], int(bad.sum()))
            noisy = p + r_noise[:, None] * ray
            pts.append(noisy)
            clean.append(p)
            owners.append(np.array([self.link_names[j] if 0 <= j < len(self.link_names) else "" for j in link]))
            outl.append(bad)
            views.append(np.full(len(p), k))
            eyes.append(np.tile(pose[:3, 3], (len(p), 1)))
        rot, t = to_believed[:3, :3], to_believed[:3, 3]
        return Scan(
            points=np.concatenate(pts) @ rot.T + t,
            clean=np.concatenate(clean) @ rot.T + t,
            owner=np.concatenate(owners),
            outlier=np.concatenate(outl),
            view=np.concatenate(views),
            viewpoints=np.atleast_2d(np.asarray(viewpoints, float)),
            origins=np.concatenate(eyes) @ rot.T + t,
        )

"""An orbit camera that frames a mesh: yaw/pitch about the target, zoom by distance."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def perspective(fov_y_deg: float, aspect: float, near: float, far: float) -> np.ndarray:
    """(4, 4) float32 OpenGL projection (column vectors; upload transposed)."""
    f = 1.0 / math.tan(math.radians(fov_y_deg) / 2.0)
    m = np.zeros((4, 4), np.float64)
    m[0, 0] = f / aspect
    m[1, 1] = f
    m[2, 2] = (far + near) / (near - far)
    m[2, 3] = 2.0 * far * near / (near - far)
    m[3, 2] = -1.0
    return m.astype(np.float32)


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray:
    """(4, 4) float32 view matrix."""
    f = target - eye
    f = f / np.linalg.norm(f)
    s = np.cross(f, up)
    s = s / np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m.astype(np.float32)


@dataclass
class Camera:
    """Orbit camera. Angles in degrees; +Y up; yaw 0 looks at the character's front (+Z)."""

    target: np.ndarray
    distance: float
    yaw: float = 0.0
    pitch: float = 8.0
    fov: float = 30.0
    radius: float = 1.0  # of the framed object: sets the clip planes and the zoom range

    @classmethod
    def framing(cls, bounds: np.ndarray, fov: float = 30.0, margin: float = 1.12, aspect: float = 16 / 9) -> "Camera":
        """A front camera whose view holds the bounding box `bounds` (2, 3) with a small margin
        (a character fills the frame; orbiting may crop it, zoom out to see all)."""
        lo, hi = np.asarray(bounds, np.float64)
        center = (lo + hi) / 2.0
        ex, ey, ez = (hi - lo) / 2.0
        tan_y = math.tan(math.radians(fov) / 2.0)
        tan_x = tan_y * aspect
        # distance from the box's front face so that its half height / half width fit the view
        dist = ez + margin * max(ey / tan_y, ex / tan_x)
        radius = float(np.linalg.norm(hi - lo)) / 2.0
        return cls(target=center, distance=dist, pitch=4.0, fov=fov, radius=radius)

    @classmethod
    def fitting(cls, points: np.ndarray, fov: float = 30.0, margin: float = 1.10, aspect: float = 16 / 9,
                pitch: float = 4.0) -> "Camera":
        """A front camera (yaw 0, `pitch`) whose view holds every one of `points` (N, 3), centred,
        with `margin`: the character's silhouette, not its bounding box, fills the frame (a box's
        front face stands well ahead of a bust's widest part, so box framing leaves it small)."""
        p = np.asarray(points, np.float64).reshape(-1, 3)
        lo, hi = p.min(axis=0), p.max(axis=0)
        radius = float(np.linalg.norm(hi - lo)) / 2.0
        tan_y = math.tan(math.radians(fov) / 2.0)
        tan_x = tan_y * aspect
        cam = cls(target=(lo + hi) / 2.0, distance=1.0, pitch=pitch, fov=fov, radius=radius)
        for _ in range(4):  # fit the distance, then centre the projection on the target; repeat
            m = cam.view().astype(np.float64)
            rel = p - cam.target
            x, y, back = rel @ m[0, :3], rel @ m[1, :3], rel @ m[2, :3]
            cam.distance = float(np.max(back + margin * np.maximum(np.abs(x) / tan_x, np.abs(y) / tan_y)))
            depth = cam.distance - back
            nx, ny = x / (depth * tan_x), y / (depth * tan_y)
            shift = 0.5 * (nx.min() + nx.max()) * tan_x * m[0, :3] + 0.5 * (ny.min() + ny.max()) * tan_y * m[1, :3]
            cam.target = cam.target + shift * cam.distance
        m = cam.view().astype(np.float64)
        rel = p - cam.target
        x, y, back = rel @ m[0, :3], rel @ m[1, :3], rel @ m[2, :3]
        cam.distance = float(np.max(back + margin * np.maximum(np.abs(x) / tan_x, np.abs(y) / tan_y)))
        return cam

    def orbit(self, d_yaw: float, d_pitch: float) -> None:
        self.yaw = (self.yaw + d_yaw) % 360.0
        self.pitch = float(np.clip(self.pitch + d_pitch, -89.0, 89.0))

    def zoom(self, factor: float) -> None:
        """factor > 1 moves closer."""
        self.distance = float(np.clip(self.distance / factor, self.radius * 0.05, self.radius * 50.0))

    @property
    def eye(self) -> np.ndarray:
        y, p = math.radians(self.yaw), math.radians(self.pitch)
        offset = np.array([math.sin(y) * math.cos(p), math.sin(p), math.cos(y) * math.cos(p)])
        return self.target + self.distance * offset

    def view(self) -> np.ndarray:
        return look_at(self.eye, self.target, np.array([0.0, 1.0, 0.0]))

    def projection(self, aspect: float) -> np.ndarray:
        near = max(self.distance - 2.0 * self.radius, self.distance / 100.0)
        return perspective(self.fov, aspect, near, self.distance + 4.0 * self.radius)

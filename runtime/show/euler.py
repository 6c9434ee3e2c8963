"""Yaw, pitch and roll (degrees) of orientation quaternions, per source convention.

Two conventions, chosen per device from its URL (`convention_for`):

``unity`` — VMC bones and roots (Unity: Y up, Z forward, left-handed), the angles of
    Unity's ``transform.eulerAngles``: R = Ry(yaw)·Rx(pitch)·Rz(roll) (Unity applies
    roll about Z, then pitch about X, then yaw about Y). Quaternion components
    ``qx qy qz qw``. yaw = atan2(R02, R22), pitch = asin(−R12), roll = atan2(R10, R11).
``polhemus`` — FASTRAK / Flock stations: azimuth about Z, elevation about Y,
    roll about X, R = Rz(yaw)·Ry(pitch)·Rx(roll) (the trackers' own Euler output).
    Quaternion components ``qw qx qy qz``. yaw = atan2(R10, R00),
    pitch = asin(−R20), roll = atan2(R21, R22).

R is the rotation matrix of the unit quaternion (x, y, z, w) in the usual
column-vector form; quaternions are normalised first (a zero quaternion gives
NaN, which the mapping counts and never lets through). yaw and roll are in
(−180, 180], pitch in [−90, 90].
"""

from __future__ import annotations

import re

import numpy as np

__all__ = ["ANGLES", "CONVENTIONS", "euler_unity", "euler_polhemus", "convention_for"]

ANGLES = ("yaw", "pitch", "roll")
CONVENTIONS = ("unity", "polhemus")
_DEG = 180.0 / np.pi


def _asin(v):
    return np.arcsin(np.minimum(np.maximum(v, -1.0), 1.0))  # rounding can leave |v| a hair above 1


def euler_unity(angle: str, x, y, z, w) -> np.ndarray:
    """yaw | pitch | roll (degrees) of quaternions (x, y, z, w), Unity's eulerAngles order.

    Arrays of any one shape. A zero quaternion divides by zero (NaN): call under
    ``np.errstate`` where that is expected.
    """
    s = 2.0 / (x * x + y * y + z * z + w * w)
    if angle == "yaw":
        return np.arctan2(s * (x * z + w * y), 1.0 - s * (x * x + y * y)) * _DEG
    if angle == "pitch":
        return _asin(-s * (y * z - w * x)) * _DEG
    return np.arctan2(s * (x * y + w * z), 1.0 - s * (x * x + z * z)) * _DEG


def euler_polhemus(angle: str, w, x, y, z) -> np.ndarray:
    """yaw (azimuth) | pitch (elevation) | roll (degrees) of quaternions (w, x, y, z), Z-Y-X order."""
    s = 2.0 / (x * x + y * y + z * z + w * w)
    if angle == "yaw":
        return np.arctan2(s * (x * y + w * z), 1.0 - s * (y * y + z * z)) * _DEG
    if angle == "pitch":
        return _asin(-s * (x * z - w * y)) * _DEG
    return np.arctan2(s * (y * z + w * x), 1.0 - s * (x * x + y * y)) * _DEG


_STATION = re.compile(r"^s\d+$")


def convention_for(url: str | None, base: str) -> str:
    """The Euler convention of channel base `base` ("body.Head", "tracker.s1") on a device at `url`.

    vmc:// → unity; serial:// with protocol fastrak or flock, and sim://tracker →
    polhemus; any other source: polhemus for a station name ``sN``, else unity.
    """
    u = (url or "").lower()
    scheme = u.split("://", 1)[0] if "://" in u else ""
    if scheme == "vmc":
        return "unity"
    if scheme == "serial" and re.search(r"protocol=(fastrak|flock)\b", u):
        return "polhemus"
    if scheme == "sim" and u.split("://", 1)[1].startswith("tracker"):
        return "polhemus"
    return "polhemus" if _STATION.match(base.rsplit(".", 1)[-1]) else "unity"

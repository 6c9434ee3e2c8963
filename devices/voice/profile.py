"""A speaker's voice profile: the MFCC vowel templates `calibrate --visemes` records (TOML, atomic).

    # voice.toml (in the rig directory; voice.NAME.toml for ``--profile NAME``)
    [templates]
    aa = [12 numbers]   # one list of `features.N_MFCC` per vowel of `visemes.VOWELS`
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

from ..errors import DeviceError
from . import features
from .visemes import VOWELS


def profile_path(rig_dir, profile: str | None = None) -> Path:
    return Path(rig_dir) / (f"voice.{profile}.toml" if profile else "voice.toml")


def read_profile(path) -> dict:
    """{vowel: [N_MFCC floats]}; DeviceError naming the file and the entry for anything else."""
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib
    try:
        with open(path, "rb") as f:
            doc = tomllib.load(f)
    except (OSError, ValueError) as exc:
        raise DeviceError(f"voice profile {path}: {exc}") from None
    table = doc.get("templates")
    if not isinstance(table, dict):
        raise DeviceError(f"voice profile {path}: no [templates] table (expected one list per vowel "
                          f"{', '.join(VOWELS)})")
    out = {}
    for k, v in table.items():
        if k not in VOWELS:
            raise DeviceError(f"voice profile {path}: unknown vowel {k!r} (expected {', '.join(VOWELS)})")
        if (not isinstance(v, list) or len(v) != features.N_MFCC
                or not all(isinstance(x, (int, float)) and math.isfinite(x) for x in v)):
            raise DeviceError(f"voice profile {path}: {k} is not a list of {features.N_MFCC} finite numbers")
        out[k] = [float(x) for x in v]
    return out


def write_profile(path, templates: dict) -> Path:
    """Write the templates atomically (temp file + rename)."""
    path = Path(path)
    lines = ["# the speaker's vowel templates (MFCC 1..12), written by mimesys calibrate --visemes", "[templates]"]
    for v in VOWELS:
        if v in templates:
            lines.append(f"{v} = [{', '.join(repr(round(float(x), 6)) for x in templates[v])}]")
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            f.write("\n".join(lines) + "\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path

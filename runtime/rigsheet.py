"""``mimesys rig sheet RIG -o SHEET.png``: every motion at weight 1 and every expression on one contact sheet.

Tiles, in order: the rest pose, each Basic Motion of the library at weight 1 (clamped
to its range), then each ``[[expression]]`` of the rig's mapping file (its weights,
clamped). Each tile is labelled; the camera frames the upper part of the character
(its face) from the front, the same for every tile, so tiles compare at a glance — but
for a tile whose motions move something outside that frame (an arm's gesture), which
frames the face and all that moves, at rest and at the tile's weights (`tile_bounds`).
Rendered headless (EGL) with the runtime's own blender and renderer; written
atomically.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .errors import RigError
from .limits import load_toml

__all__ = ["sheet_entries", "render_sheet", "register", "cmd_rig_sheet"]

FACE_SHARE = 0.75  # the top share of the character's height that the camera frames
OUTSIDE_SHARE = 0.05  # how far (a share of the frame's size) a motion may leave it before its tile is reframed


def sheet_entries(rig) -> list[tuple[str, dict[str, float]]]:
    """[(label, {motion: weight})]: rest, every motion at 1, every expression of the rig's mapping."""
    library = rig.library
    entries: list[tuple[str, dict[str, float]]] = [("rest", {})]
    for m in library:
        entries.append((m.name, {m.name: 1.0}))
    path = rig.mapping_path
    if path is not None and Path(path).is_file():
        try:
            raw = load_toml(Path(path).read_text(encoding="utf-8"), str(path), RigError)
        except UnicodeDecodeError as exc:
            raise RigError(f"{path}: not valid TOML: {exc}") from exc
        expressions = raw.get("expression", []) or []
        for e in expressions if isinstance(expressions, list) else []:
            if not isinstance(e, dict) or not isinstance(e.get("weights"), dict) or "name" not in e:
                continue
            weights = {k: float(v) for k, v in e["weights"].items() if k in library
                       and isinstance(v, (int, float)) and not isinstance(v, bool)}
            entries.append((f"[{e['name']}]", weights))
    return entries


def _face_bounds(mesh) -> np.ndarray:
    lo, hi = mesh.bounds
    v = mesh.vertices
    top = v[v[:, 1] >= hi[1] - FACE_SHARE * (hi[1] - lo[1])]
    return np.stack([top.min(axis=0), top.max(axis=0)]).astype(np.float64)


def tile_bounds(mesh, library, weights: np.ndarray, face: np.ndarray) -> np.ndarray:
    """(2, 3) the box a tile frames: `face` (the sheet's frame) — grown to hold every vertex that the
    motions at `weights` move (by more than 1e-4 of the mesh's size), at rest and moved, where one
    leaves it across the picture by more than `OUTSIDE_SHARE` of its size."""
    d = library.displacement(weights)
    moved = np.linalg.norm(d, axis=1) > 1e-4 * mesh.d_max
    if not moved.any():
        return face
    v = mesh.vertices[moved].astype(np.float64)
    pts = np.concatenate([v, v + d[moved]])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    # across the picture only (x, y: the sheet's camera looks along z); a jaw that drops a little below the
    # frame stays framed with the rest
    slack = OUTSIDE_SHARE * (face[1] - face[0])
    if (lo[:2] >= face[0, :2] - slack[:2]).all() and (hi[:2] <= face[1, :2] + slack[:2]).all():
        return face
    return np.stack([np.minimum(face[0], lo), np.maximum(face[1], hi)])


def render_sheet(rig, out: str | os.PathLike, *, tile: tuple[int, int] = (256, 208), columns: int = 10,
                 blend: str | None = None) -> Path:
    """Render the contact sheet of `rig` to `out` (PNG). Returns the path."""
    from PIL import Image, ImageDraw, ImageFont

    from .blend import Blender
    from .render import Camera, HeadlessContext, Renderer

    mesh, library = rig.mesh, rig.library
    entries = sheet_entries(rig)
    w, h = tile
    hc = HeadlessContext(tile)
    try:
        blender = Blender(mesh, library, backend=blend, ctx=hc.ctx)
        renderer = Renderer(hc.ctx, mesh, blender.vertex_buffer, size=tile)
        face = _face_bounds(mesh)
        camera = Camera.framing(face, aspect=w / h)
        images = []
        for _, weights in entries:
            vec = np.zeros(len(library))
            for name, value in weights.items():
                k = library.index(name)
                vec[k] = library[k].clamp_weight(value)
            blender.update(vec)
            box = tile_bounds(mesh, library, vec, face)
            renderer.render(camera if box is face else Camera.framing(box, aspect=w / h))
            images.append(renderer.read())
        renderer.release()
    finally:
        hc.release()
    rows = (len(images) + columns - 1) // columns
    sheet = Image.new("RGB", (columns * w, rows * h), (20, 24, 32))
    font = ImageFont.load_default()
    draw = ImageDraw.Draw(sheet)
    for i, (img, (label, _)) in enumerate(zip(images, entries)):
        x, y = (i % columns) * w, (i // columns) * h
        sheet.paste(Image.fromarray(img[..., :3]), (x, y))
        draw.rectangle([x, y + h - 16, x + w - 1, y + h - 1], fill=(0, 0, 0))
        draw.text((x + 4, y + h - 14), label, fill=(255, 255, 255), font=font)
    p = Path(out)
    tmp = p.with_name(p.name + ".partial.png")
    sheet.save(tmp)
    os.replace(tmp, p)
    return p


def register(rsub) -> None:
    """Add ``sheet`` to the ``mimesys rig`` subcommands."""
    p = rsub.add_parser("sheet", help="every motion at weight 1 and every expression on one contact sheet (PNG)")
    p.add_argument("rig", help="rig directory or bundled rig name")
    p.add_argument("-o", "--output", required=True, metavar="SHEET.png")
    p.add_argument("--tile", default="256x208", help="WIDTHxHEIGHT of one tile (default 256x208)")
    p.add_argument("--columns", type=int, default=10)
    p.add_argument("--blend", choices=["auto", "cpu", "gpu"], default=None)
    p.set_defaults(func=cmd_rig_sheet)


def cmd_rig_sheet(args) -> int:
    from .rig import load_rig

    try:
        tw, th = (int(x) for x in args.tile.lower().split("x"))
    except ValueError:
        raise RigError(f"--tile must be WIDTHxHEIGHT, e.g. 256x208, got {args.tile!r}") from None
    if not (32 <= tw <= 4096 and 32 <= th <= 4096) or not 1 <= args.columns <= 100:
        raise RigError(f"--tile {args.tile} / --columns {args.columns}: out of range (32..4096 px, 1..100 columns)")
    rig = load_rig(args.rig)
    path = render_sheet(rig, args.output, tile=(tw, th), columns=args.columns, blend=args.blend)
    n = len(sheet_entries(rig))
    print(f"wrote {path}: {n} tiles ({len(rig.library)} motions, {n - 1 - len(rig.library)} expressions)")
    return 0

"""What ``mimesys rig check`` says about a rig's pieces, and what ``--suggest`` proposes.

`piece_report(rig)` lists every ``[[attach]]`` entry with what it is bound to, and warns of
pieces no motion can reach: connected components that no entry names and no line lies on
(a real head's lashes and teeth until they are attached). `suggest_attach(rig)` proposes
entries for those, as TOML to paste into rig.toml:

- an open component (a card: lashes, tear lines, brows) → ``surface`` (all in one entry);
- a closed one (eyeballs, teeth, a tongue) → ``rigid``, one entry each, its region the skin
  within ``radius``·d_max (the smallest of 0.03, 0.05, 0.08, 0.12, 0.2 that gives a region a
  rigid motion is defined on); a comment names the lines that region holds vertices of,
  since a piece that should stay still in their motions (eyeballs in a blink, upper teeth in
  a smile) needs ``to = "LINE"`` naming a steadier line (the skull, the jaw).

Parts are named by the mesh file's own names where one names exactly the component (OBJ
``o``/``g``/``usemtl``, glTF materials), else by vertex ranges.
"""

from __future__ import annotations

import json

import numpy as np

from runtime.errors import MimesysError
from runtime.parts import components

from .attach import RigidBinding, SurfaceBinding, loose_components, pieces_from_rig

__all__ = ["piece_report", "suggest_attach", "FAR_GAP"]

FAR_GAP = 0.05  # a surface vertex farther than this · d_max from the skin: warned (it swings with the skin)
RADII = (0.03, 0.05, 0.08, 0.12, 0.2)


def _lines(rig) -> dict[str, np.ndarray]:
    from .lines import line_from_rig

    out = {}
    for name in rig.lines:
        try:
            out[name] = line_from_rig(rig, name).vertices
        except MimesysError:
            continue  # rig check reports the line itself
    return out


def _label(rig, ids: np.ndarray) -> str:
    """The mesh's name for a vertex set, or its ranges."""
    name = _exact_name(rig, ids)
    return name if name is not None else ", ".join(_ranges(ids))


def _exact_name(rig, ids: np.ndarray) -> str | None:
    for name, part in rig.parts.items():
        if len(part) == len(ids) and np.array_equal(part, ids):
            return name
    return None


def _ranges(ids: np.ndarray) -> list[str]:
    ids = np.asarray(ids, np.int64)
    breaks = np.flatnonzero(np.diff(ids) != 1)
    starts = np.concatenate([[0], breaks + 1])
    ends = np.concatenate([breaks, [len(ids) - 1]])
    return [f"{ids[a]}" if a == b else f"{ids[a]}-{ids[b]}" for a, b in zip(starts, ends)]


def piece_report(rig) -> tuple[list[str], list[str], list[dict]]:
    """(problems, warnings, pieces) of a rig's bound pieces: problems are errors of ``[[attach]]``;
    warnings name loose or partly attached pieces, far surface pieces and skin inside a round
    piece; pieces describe every entry (`evolution.attach.describe`, plus the lines on it)."""
    problems: list[str] = []
    warnings: list[str] = []
    entries: list[dict] = []
    lines = _lines(rig)
    mesh = rig.mesh
    try:
        pieces = pieces_from_rig(rig)
    except MimesysError as exc:
        return [str(exc)], warnings, entries
    if pieces is not None:
        from .attach import describe

        for b in pieces.bindings:
            d = describe(b)
            on = sorted(n for n, v in lines.items() if np.isin(v, b.vertices).any())
            if on:
                d["lines_on_it"] = on  # those lines' motions move it by the material
            entries.append(d)
            if isinstance(b, SurfaceBinding) and len(b.vertices) and b.gap.max() > FAR_GAP * mesh.d_max:
                warnings.append(f"surface piece {b.spec.name}: a vertex lies {b.gap.max():.3g} from the skin "
                                f"(more than {FAR_GAP:g}·d_max): it swings with the skin under it; rigid may suit it")
            if isinstance(b, RigidBinding) and b.collide and b.rho < b.radius:
                warnings.append(f"rigid piece {b.spec.name}: the skin cuts it at rest (a skin vertex lies "
                                f"{b.radius - b.rho:.3g} inside its sphere); collisions keep only that depth")
    for ids in loose_components(rig, list(lines.values())):
        warnings.append(f"loose piece {_label(rig, ids)} ({len(ids)} vertices, {ids[0]}..{ids[-1]}): no [[attach]] "
                        "entry names it and no line lies on it, so no motion can move it (rig check --suggest)")
    if pieces is not None:
        labels = components(mesh)
        lv = [v for v in lines.values()]
        skin_labels = set(labels[np.concatenate(lv)].tolist()) if lv else {int(np.argmax(np.bincount(labels)))}
        attached = ~pieces.skin
        for k in sorted(set(labels[attached].tolist()) - skin_labels):
            comp = np.flatnonzero(labels == k)
            n_in = int(attached[comp].sum())
            if n_in < len(comp):
                warnings.append(f"[[attach]] names {n_in} of the {len(comp)} vertices of the separate piece "
                                f"{_label(rig, comp)}; the rest of it never moves")
    return problems, warnings, entries


def _closed(mesh, ids: np.ndarray) -> bool:
    faces = mesh.faces[np.isin(mesh.faces, ids).all(axis=1)].astype(np.int64)
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(e[:, 0] * mesh.n_vertices + e[:, 1], return_counts=True)
    return bool(len(counts)) and bool((counts == 2).all())


def _region(rig, ids: np.ndarray, skin: np.ndarray) -> tuple[float, np.ndarray] | None:
    from scipy.spatial import cKDTree

    v = rig.mesh.vertices.astype(np.float64)
    tree = cKDTree(v[ids])
    skin_ids = np.flatnonzero(skin)
    for radius in RADII:
        d = tree.query(v[skin_ids], distance_upper_bound=radius * rig.mesh.d_max, workers=1)[0]
        region = skin_ids[np.isfinite(d)]
        if len(region) >= 3:
            x = v[region] - v[region].mean(axis=0)
            sv = np.linalg.svd(x, compute_uv=False)
            if sv[1] > 1e-6 * sv[0]:
                return radius, region
    return None


def suggest_attach(rig) -> str:
    """TOML ``[[attach]]`` entries for the rig's loose pieces (comments say why); only comments when
    there is nothing to suggest."""
    lines = _lines(rig)
    loose = loose_components(rig, list(lines.values()))
    if not loose:
        return "# nothing to suggest: every separate piece is attached or carries a line\n"
    mesh = rig.mesh
    skin = np.ones(mesh.n_vertices, bool)
    for ids in loose:
        skin[ids] = False
    try:
        skin &= rig.skin_mask
    except MimesysError:
        pass
    cards, solids = [], []
    for ids in loose:
        (solids if _closed(mesh, ids) else cards).append(ids)
    out = ["# [[attach]] entries proposed by mimesys rig check --suggest: paste them into rig.toml"]
    if cards:
        names = [n for ids in cards for n in _part_names(rig, ids)]
        out += ["", f"# {len(cards)} open piece(s) (cards: lashes, tear lines, brows): each vertex follows the skin "
                "under it", "[[attach]]", f"parts = {_toml_list(names)}", 'mode = "surface"']
    for ids in solids:
        names = _part_names(rig, ids)
        found = _region(rig, ids, skin)
        out += ["", f"# a closed piece of {len(ids)} vertices: it follows the best rigid motion of the skin near it"]
        if found is None:
            out += ["# (no skin near it: name its region with to = \"LINE\")", "[[attach]]",
                    f"parts = {_toml_list(names)}", 'mode = "rigid"', "radius = 1.0"]
            continue
        radius, region = found
        on = sorted(n for n, v in lines.items() if np.isin(v, region).any())
        out.append(f"# region: {len(region)} skin vertices within {radius:g}·d_max"
                   + (f", on line(s) {', '.join(on)}: it moves in their motions; to = \"LINE\" names a steadier "
                      "region (the skull, the jaw)" if on else ""))
        out += ["[[attach]]", f"parts = {_toml_list(names)}", 'mode = "rigid"']
        if radius != RADII[0]:
            out.append(f"radius = {radius!r}")
    return "\n".join(out) + "\n"


def _part_names(rig, ids: np.ndarray) -> list[str]:
    name = _exact_name(rig, ids)
    return [name] if name is not None else _ranges(ids)


def _toml_list(names: list[str]) -> str:
    return "[" + ", ".join(json.dumps(n) for n in names) + "]"

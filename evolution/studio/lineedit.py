"""The line editor: pick anchors on the mesh, edit or delete the rig's lines, hide pieces while picking.

Saving under a name rig.toml already has asks first (Replace / Save as new line / Cancel):
replacing is safe for the session — every individual keeps the line version it was made on
(``evolution.session``) — but it changes what new motions of that name are made on. "Save as
new line" keeps the old line and saves the picked one under a free name.
"""

from __future__ import annotations

import json

import numpy as np

from ..errors import EvolutionError
from ..lines import trace_line
from .state import AppState, do, reg

__all__ = ["gui_line_editor", "retrace", "free_name"]


def free_name(rig, name: str) -> str:
    """`name` if rig.toml has no such line, else ``name_2``, ``name_3``, …"""
    if name not in rig.lines:
        return name
    n = 2
    while f"{name}_{n}" in rig.lines:
        n += 1
    return f"{name}_{n}"


def retrace(st: AppState) -> None:
    ed = st.editor
    ed.line, ed.confirm = None, None
    if len(ed.anchors) >= 2:
        try:
            ed.line = trace_line(st.studio.mesh, ed.name or "line", ed.anchors, ed.closed, st.studio.rig.symmetry)
            st.status = f"line: {ed.line.n} vertices"
        except EvolutionError as exc:
            st.status = str(exc)


def _load(st: AppState, name: str) -> None:
    """Edit the rig's line `name`: its anchors and closure go into the editor."""
    ed, spec = st.editor, st.studio.rig.lines[name]
    ed.name, ed.anchors, ed.closed, ed.editing = name, list(spec.anchors), bool(spec.closed), name
    retrace(st)


def _same_as_rig(st: AppState, name: str) -> bool:
    spec = st.studio.rig.lines.get(name)
    return spec is not None and list(spec.anchors) == st.editor.anchors and bool(spec.closed) == st.editor.closed


def _save(st: AppState, name: str, *, replace: bool) -> None:
    from .rigedit import save_line

    ed, s = st.editor, st.studio
    if ed.line is None:
        st.status = "save: the line needs anchors that trace (at least 2, click on the mesh)"
        return
    exists = name in s.rig.lines
    if exists and not replace and not _same_as_rig(st, name):
        ed.confirm = name  # ask first
        return
    try:
        path = save_line(s.rig, name, ed.anchors, ed.closed)
    except EvolutionError as exc:
        st.status = str(exc)
        return
    s.refresh()
    ed.on, ed.confirm, ed.editing = False, None, None
    st.status = f"{'replaced' if exists else 'saved'} line {name!r} in {path}" + (
        " (individuals made on the old one keep it)" if exists else "")
    st.log(json.dumps({"done": "save line", "line": name, "anchors": list(ed.anchors), "replaced": exists}))
    do(st, f"line {name}", s.set_line, name)


def _delete(st: AppState, name: str) -> None:
    from .rigedit import delete_line

    s = st.studio
    try:
        path = delete_line(s.rig, name)
    except EvolutionError as exc:
        st.status = str(exc)
        return
    s.refresh()
    st.editor.editing = st.editor.confirm = None
    st.status = f"deleted line {name!r} from {path} (individuals made on it keep it)"
    st.log(json.dumps({"done": "delete line", "line": name}))


def gui_line_editor(st: AppState) -> None:
    from imgui_bundle import imgui

    ed, s = st.editor, st.studio
    imgui.text_wrapped("Click on the mesh to add an anchor; a right click (without dragging) takes the last one "
                       "back. Drag to orbit, middle-drag or Shift+drag to pan. The line is the shortest edge path "
                       "through the anchors.")
    imgui.set_next_item_width(200)
    if imgui.begin_combo("edit", ed.editing or "a new line", imgui.ComboFlags_.height_largest):
        if imgui.selectable("a new line", ed.editing is None)[0]:
            ed.editing, ed.anchors, ed.name = None, [], free_name(s.rig, "new_line")
            retrace(st)
        for name in s.rig_lines:
            if imgui.selectable(name, name == ed.editing)[0]:
                _load(st, name)
            reg(st, f"line.edit.{name}")
        imgui.end_combo()
    reg(st, "line.edit")
    imgui.set_next_item_width(200)
    changed, ed.name = imgui.input_text("name", ed.name)
    reg(st, "line.name")
    if changed:
        ed.confirm = None
    changed, ed.closed = imgui.checkbox("closed", ed.closed)
    reg(st, "line.closed")
    if changed:
        retrace(st)
    imgui.text_wrapped(f"anchors: {ed.anchors}")
    if ed.line is not None:
        imgui.text(f"{ed.line.n} vertices, {ed.line.n_main} main points")
    for label, widget, fn in (("Remove last", "line.pop", lambda: ed.anchors.pop() if ed.anchors else None),
                              ("Clear", "line.clear", ed.anchors.clear)):
        if imgui.button(label):
            fn()
            retrace(st)
        reg(st, widget)
        imgui.same_line()
    imgui.new_line()
    if ed.confirm is not None and ed.confirm != "delete":
        imgui.push_style_color(imgui.Col_.text, (1.0, 0.75, 0.2, 1.0))
        imgui.text_wrapped(f"rig.toml has a line {ed.confirm!r}: replace it? Individuals made on it keep their "
                           "version; new motions use the new one.")
        imgui.pop_style_color()
        for label, widget, fn in (("Replace", "line.replace", lambda: _save(st, ed.confirm, replace=True)),
                                  ("Save as new line", "line.saveas", lambda: _save(st, free_name(s.rig, ed.name),
                                                                                    replace=False)),
                                  ("Cancel", "line.cancel", lambda: setattr(ed, "confirm", None))):
            if imgui.button(label):
                fn()
            reg(st, widget)
            imgui.same_line()
        imgui.new_line()
    else:
        if imgui.button("Save into rig.toml"):
            _save(st, ed.name, replace=False)
        reg(st, "line.save")
        imgui.same_line()
        if imgui.button("Save as new line"):
            _save(st, free_name(s.rig, ed.name), replace=False)
        reg(st, "line.saveas")
    if ed.editing is not None and ed.editing in s.rig.lines:
        if ed.confirm == "delete":
            if imgui.button(f"Delete {ed.editing!r} from rig.toml"):
                _delete(st, ed.editing)
            reg(st, "line.delete.yes")
            imgui.same_line()
            if imgui.button("Keep it"):
                ed.confirm = None
            reg(st, "line.delete.no")
        elif imgui.button(f"Delete line {ed.editing!r}"):
            ed.confirm = "delete"
        reg(st, "line.delete")
    _pieces(st)
    imgui.separator()
    imgui.text_wrapped(st.status)


def _pieces(st: AppState) -> None:
    """Pieces to hide while picking: lashes over a lid, teeth behind lips — the rig's [[attach]] parts by
    name where it has them, else the mesh's connected components (`pick.hide_groups`)."""
    from imgui_bundle import imgui

    from .pick import hide_groups

    ed = st.editor
    names, group = hide_groups(st.studio.rig)
    count = np.bincount(group[group >= 0], minlength=len(names))
    if len(names) < (1 if st.studio.rig.attach else 2):
        return
    opened = imgui.collapsing_header(f"Pieces ({len(names)}): hide while picking")
    reg(st, "pieces")
    if not opened:
        return
    if ed.anchors and imgui.button("Only the first anchor's piece"):
        ed.hidden = set(range(len(names))) - {int(group[ed.anchors[0]])}
    reg(st, "pieces.only")
    imgui.same_line()
    if imgui.button("Show all"):
        ed.hidden = set()
    reg(st, "pieces.all")
    for k in range(min(len(names), 64)):
        hidden = k in ed.hidden
        changed, hidden = imgui.checkbox(f"hide {names[k]}: {count[k]} vertices##piece{k}", hidden)
        reg(st, f"piece.{k}")
        if changed:
            (ed.hidden.add if hidden else ed.hidden.discard)(k)


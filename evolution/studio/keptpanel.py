"""The panel below the grid: the kept motions (rename, delete, mirror, preview them together, make an
``[[expression]]`` of them) and the lineage of the focused individual.

A function of the one `AppState` (``state.py``).
"""

from __future__ import annotations

import json

from ..errors import EvolutionError
from .state import AppState, do, reg

__all__ = ["gui_lower"]


def gui_lower(st: AppState) -> None:
    from imgui_bundle import imgui

    if imgui.begin_tab_bar("lower"):
        for label, tab, fn in (("Kept motions", "kept", _kept), ("Lineage", "lineage", _lineage)):
            opened = imgui.begin_tab_item(label)[0]
            reg(st, f"tab.{tab}")
            if opened:
                st.lower_tab = tab
                fn(st)
                imgui.end_tab_item()
        imgui.end_tab_bar()


def _kept(st: AppState) -> None:
    from imgui_bundle import imgui

    s = st.studio
    saved = s.session.saved()
    if not saved:
        imgui.text_disabled("nothing kept yet: focus an individual, name it and press Keep (K)")
        return
    for name in [n for n in st.kept_weights if n not in saved]:
        st.kept_weights.pop(name)
    for name, ident in sorted(saved.items()):
        imgui.push_id(f"kept-{name}")
        imgui.set_next_item_width(130)
        text = st.renaming.get(name, name)
        entered, text = imgui.input_text("##name", text, imgui.InputTextFlags_.enter_returns_true)
        reg(st, f"kept.{name}.name")
        st.renaming[name] = text
        if entered and text.strip() != name:
            st.renaming.pop(name, None)
            if do(st, "rename", s.rename, name, text):
                st.kept_weights[text.strip()] = st.kept_weights.pop(name, 0.0)
                st.status = f"renamed {name} to {text.strip()}"
        elif not imgui.is_item_active() and text == name:
            st.renaming.pop(name, None)
        imgui.same_line()
        imgui.set_next_item_width(120)
        _, st.kept_weights[name] = imgui.slider_float("##w", st.kept_weights.get(name, 0.0), 0.0, 1.0, "%.2f")
        reg(st, f"kept.{name}.weight")
        for label, widget, fn in (("show", "show", lambda n=name, i=ident: _show(st, i)),
                                  ("mirror", "mirror", lambda n=name: _mirror_kept(st, n)),
                                  ("delete", "delete", lambda n=name: _delete(st, n))):
            imgui.same_line()
            if imgui.small_button(label):
                fn()
            reg(st, f"kept.{name}.{widget}")
        imgui.same_line()
        imgui.text_disabled(f"#{ident} {s.individual(ident).operator} on {s.line_of(ident)}")
        imgui.pop_id()
    if any(w > 0 for w in st.kept_weights.values()):
        imgui.text_disabled("the view shows the kept motions at these weights")
        imgui.same_line()
        if imgui.small_button("all to 0"):
            st.kept_weights = {n: 0.0 for n in st.kept_weights}
        reg(st, "kept.zero")
    imgui.set_next_item_width(150)
    _, st.expression_name = imgui.input_text("##expr", st.expression_name)
    reg(st, "expr.name")
    imgui.same_line()
    if imgui.button("Save as [[expression]] in the mapping"):
        _save_expression(st)
    reg(st, "expr.save")


def _delete(st: AppState, name: str) -> None:
    if do(st, "delete", st.studio.delete, name):
        st.status = f"deleted the kept motion {name} (Undo brings it back)"


def _show(st: AppState, ident: int) -> None:
    s = st.studio
    if do(st, f"lines {s.line_of(ident)}", s.set_lines, s.names_of(ident)):
        s.select(ident)


def _mirror_kept(st: AppState, name: str) -> None:
    s = st.studio
    got = do(st, "mirror", s.mirror_kept, name)
    if got:
        twin, ident = got
        r = s.last_mirror
        created = f"; added {', '.join(r['created_lines'])} to rig.toml" if r["created_lines"] else ""
        st.status = (f"kept #{ident} as {twin} on {'+'.join(r['lines'])}: mirror residual {r['residual']['max']:.3g} "
                     f"({100 * r['residual']['max_rel']:.3g} % of the mesh){created}")


def _save_expression(st: AppState) -> None:
    from .mapedit import save_expression

    s = st.studio
    names = list(s.session.saved())
    try:
        lib = s.rig.library.names if s.rig.library_path is not None else []
    except Exception:  # an unreadable library: the kept names still check the expression
        lib = []
    weights = {n: w for n, w in st.kept_weights.items() if n in names}
    try:
        path = save_expression(s.rig, st.expression_name.strip(), weights, names + lib)
    except EvolutionError as exc:
        st.status = str(exc)
        st.log(json.dumps({"refused": "expression", "reason": str(exc)}))
        return
    missing = [n for n in weights if weights[n] and n not in lib]
    st.status = f"wrote [[expression]] {st.expression_name!r} into {path}" + (
        f"; export the library so perform finds {', '.join(missing)}" if missing else "")
    st.log(json.dumps({"done": "expression", "name": st.expression_name.strip(), "path": str(path),
                       "weights": {n: w for n, w in weights.items() if w}}))


def _lineage(st: AppState) -> None:
    from imgui_bundle import imgui

    s = st.studio
    if s.focus is None:
        imgui.text_disabled("no individual focused")
        return
    seen: set[int] = set()
    budget = [40]

    def node(tree, depth):
        if budget[0] <= 0:
            return
        budget[0] -= 1
        ident = tree["id"]
        imgui.push_id(f"{ident}-{depth}-{budget[0]}")
        label = f"#{ident} {tree['operator']}" + ("  (above)" if ident in seen else "")
        imgui.indent(14 * depth) if depth else None
        if imgui.small_button(label) and s.usable(ident):
            if s.names_of(ident) != s.lines:
                s.set_lines(s.names_of(ident))
            s.select(ident)
        reg(st, f"lineage.{ident}")
        imgui.unindent(14 * depth) if depth else None
        imgui.pop_id()
        if ident in seen:
            return
        seen.add(ident)
        for parent in tree["parents"]:
            node(parent, depth + 1)

    imgui.text("Family tree of the focused individual (click to go back to it):")
    node(s.lineage(s.focus, depth=6), 0)

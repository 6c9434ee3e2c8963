"""The studio's left and middle panels: controls, the grid, the line editor; the thumbnails' upkeep.

Each window is a function of the one `AppState` (``state.py``); shortcuts hang on their buttons.
"""

from __future__ import annotations

from ..errors import EvolutionError
from ..operators import SHAPES
from .model import LINKS
from .state import AppState, button, chord, do, reg

__all__ = ["GRID_TILE", "gui_controls", "gui_grid", "sync_thumbnails", "keep_name_follows_lines", "keys"]

GRID_TILE = 184
WHITE, YELLOW, GREY = 0xFFFFFFFF, 0xFF33DDFF, 0xFF909090  # ImGui ABGR


def keep_name_follows_lines(st: AppState) -> None:
    """A new set of lines proposes a new keep name (the field must not keep the last line's)."""
    s = st.studio
    if s.lines != st.keep_for:
        st.keep_for = s.lines
        st.keep_name = s.default_name()


def sync_thumbnails(st: AppState) -> None:
    s, thumbs = st.studio, st.gl.thumbs
    if thumbs is None:
        return
    grid = s.grid()
    if grid != st.shown:
        motions = s.motions(grid)
        thumbs.set_grid([(i, m, s.shapes_of(m), s.work(i).lines) for i, m in zip(grid, motions)])
        thumbs.prime()
        st.shown = grid
    elif not thumbs.complete():
        thumbs.step(0.006, st.time)


def keys(st: AppState) -> None:
    """The keys that belong to no one button: grid cells by digit, compare cycling, clear selection,
    Ctrl+Shift+Z for redo (Ctrl+Y is on the Redo button). Read without claiming the key's route, so a
    popup still closes on Escape."""
    from imgui_bundle import imgui

    io = imgui.get_io()
    if io.want_text_input:
        return
    s = st.studio
    K = imgui.Key

    def pressed(k):
        return imgui.is_key_pressed(k, False)

    if io.key_ctrl and io.key_shift and pressed(K.z):
        do(st, "redo", s.redo)
    if not io.key_ctrl and pressed(K.c):
        st.compare = {"off": "rest", "rest": "individual", "individual": "off"}[st.compare]
    if pressed(K.escape) and not imgui.is_popup_open("", imgui.PopupFlags_.any_popup_id):
        s.selection = []
    grid = s.grid()
    for d in range(1, 10):
        if pressed(getattr(K, f"_{d}")) and d <= len(grid):
            s.select(grid[d - 1], add=io.key_ctrl)


# ---------------------------------------------------------------------------- controls


def gui_controls(st: AppState) -> None:
    from imgui_bundle import imgui

    from .lineedit import gui_line_editor

    s = st.studio
    imgui.text(f"{s.rig.name}: {s.mesh.n_vertices} vertices")
    imgui.text_disabled(str(s.session.directory))
    imgui.separator()
    _lines(st)
    _, st.editor.on = imgui.checkbox("Edit lines", st.editor.on)
    reg(st, "lines.edit")
    if st.editor.on:
        gui_line_editor(st)
        return
    if not s.lines:
        imgui.text_wrapped("This rig has no Active Lines yet: tick 'Edit lines' and click anchors on the mesh.")
        return
    imgui.separator()
    for label, op, fn, key in (("Random (R)", "random", s.random, "r"), ("Mutate (M)", "mutate", s.mutate, "m"),
                               ("Mate (X)", "mate", s.mate, "x")):
        if button(st, label, f"op.{op}", chord(key), (96, 0)):
            do(st, op, fn)
        imgui.same_line()
    imgui.new_line()
    if button(st, "Mirror (N)", "op.mirror", chord("n"), (96, 0)):
        _mirror(st)
    imgui.same_line()
    imgui.text_disabled(f"selected: {', '.join(f'#{i}' for i in s.selection) or 'none'}"
                        f"   focus: {'#%d' % s.focus if s.focus is not None else 'none'}")
    if imgui.collapsing_header("Shape priors (random)", imgui.TreeNodeFlags_.default_open):
        for k, name in enumerate(SHAPES):
            _, s.priors[name] = imgui.checkbox(f"{name} {SHAPES[name]:.0%}", s.priors[name])
            reg(st, f"prior.{name}")
            if k % 3 != 2:
                imgui.same_line(105 * (k % 3 + 1))
    _mutation(st)
    _material(st)
    imgui.text("mate:")
    for mode in ("per_point", "shared"):
        imgui.same_line()
        if imgui.radio_button(f"{mode.replace('_', ' ')} weights" if mode == "shared" else "per point",
                              s.mate_weights == mode):
            s.mate_weights = mode
        reg(st, f"mate.{mode}")
    imgui.separator()
    imgui.begin_disabled(not s.can_undo())
    if button(st, "Undo (Ctrl+Z)", "undo", chord("z", ctrl=True)):
        do(st, "undo", s.undo)
    imgui.end_disabled()
    imgui.same_line()
    imgui.begin_disabled(not s.can_redo())
    if button(st, "Redo (Ctrl+Y)", "redo", chord("y", ctrl=True)):
        do(st, "redo", s.redo)
    imgui.end_disabled()
    imgui.same_line()
    pinned = s.focus is not None and s.focus in s.session.population
    if button(st, "Unpin (P)" if pinned else "Pin (P)", "pin", chord("p")) and s.focus is not None:
        do(st, "pin", s.toggle_pin, s.focus)
    imgui.separator()
    imgui.set_next_item_width(180)
    _, st.keep_name = imgui.input_text("##keepname", st.keep_name)
    reg(st, "keep.name")
    imgui.same_line()
    if button(st, "Keep (K)", "keep", chord("k")) and s.focus is not None:
        if do(st, "keep", s.keep, st.keep_name):
            st.status = f"kept #{s.focus} as {st.keep_name}"
            st.keep_name = s.default_name()
    imgui.set_next_item_width(230)
    _, st.export_path = imgui.input_text("##export", st.export_path)
    reg(st, "export.path")
    imgui.same_line()
    if button(st, "Export (E)", "export", chord("e")):
        _export(st)
    imgui.separator()
    imgui.text_wrapped(st.status)
    t = s.timings
    if t:
        imgui.text_disabled(" · ".join(f"{k} {v:.1f}" for k, v in t.items()))


def _lines(st: AppState) -> None:
    """The motion's lines: click one to evolve on it alone, Ctrl+click to add (or take out) a line."""
    from imgui_bundle import imgui

    s = st.studio
    if imgui.begin_combo("Lines", s.line or "(none)", imgui.ComboFlags_.height_largest):
        for name in s.rig_lines:
            if imgui.selectable(name, name in s.lines, imgui.SelectableFlags_.no_auto_close_popups
                                if imgui.get_io().key_ctrl else 0)[0]:
                if imgui.get_io().key_ctrl:
                    do(st, f"lines {'+'.join(s.lines)}", s.toggle_line, name)
                else:
                    do(st, f"line {name}", s.set_line, name)
            reg(st, f"line.{name}")
        imgui.end_combo()
    reg(st, "line")
    if len(s.lines) > 1:
        imgui.text_disabled(f"one motion, {len(s.lines)} lines · Ctrl+click: add / take out")


def _mutation(st: AppState) -> None:
    from imgui_bundle import imgui

    s = st.studio
    if not imgui.collapsing_header("Mutation: quality and lock per main point", imgui.TreeNodeFlags_.default_open):
        return
    qualities, locks = s.qualities, s.locks
    pair = len(qualities) > 3  # several lines: two points a row, so the panel still fits
    for k in range(len(qualities)):
        imgui.push_id(k)
        if pair and k % 2:
            imgui.same_line(150)
        imgui.set_next_item_width(95 if pair else 170)
        _, qualities[k] = imgui.slider_float("##q", qualities[k], 0.0, 1.0, f"{k}: q %.2f" if pair
                                             else f"point {k}: q %.2f")
        reg(st, f"quality.{k}")
        imgui.same_line()
        _, locks[k] = imgui.checkbox("" if pair else "lock", locks[k])
        reg(st, f"lock.{k}")
        imgui.pop_id()
    key = s.active_key()
    mirrored_ok = key is not None and s.spaces.work(key).space.slot_frame.rig_plane
    for link in LINKS:
        label = link or "independent"
        imgui.begin_disabled(link == "mirrored" and not mirrored_ok)
        if imgui.radio_button(label, s.link == link):
            s.link = link
        imgui.end_disabled()
        reg(st, f"link.{label}")
        imgui.same_line()
    imgui.new_line()
    if s.link == "mirrored" and not mirrored_ok:
        imgui.text_disabled("mirrored needs main points that pair in the rig's plane: steps are independent")


def _material(st: AppState) -> None:
    """The material genes: whether new motions carry them, and the focused motion's as sliders."""
    from imgui_bundle import imgui

    s = st.studio
    if not imgui.collapsing_header("Material (e above / below the lines, µ, inner)", imgui.TreeNodeFlags_.default_open):
        return
    changed, on = imgui.checkbox("material genes: new motions evolve e, µ and inner", s.genes)
    reg(st, "genes.on")
    if changed:
        s.set_genes(on)
    if s.focus is None:
        return
    work = s.work(s.focus)
    g = s.genes_of(s.focus)
    if not work.genes:
        imgui.text_disabled(f"#{s.focus}: the fixed material e {g.elasticity:.3g}, µ {g.mu:.3g}, inner {g.inner:.3g}")
        return
    b = work.space.bounds
    eg, mg = list(b.e_grid()), list(b.mu_grid())
    rows = [("elasticity", "e above", eg), ("elasticity_below", "e below", eg if b.sides else None), ("mu", "µ", mg)]
    for n, (gene, label, grid) in enumerate(rows):
        if grid is None:
            continue
        if n % 2:
            imgui.same_line(150)
        value = getattr(g, gene)
        at = st.sliding.get(gene, min(range(len(grid)), key=lambda i: abs(grid[i] - value)))
        imgui.set_next_item_width(140)
        _, at = imgui.slider_int(f"##{gene}", at, 0, len(grid) - 1, f"{label} {grid[at]:.3g}")
        _slid(st, f"gene.{gene}", gene, at, lambda gene=gene, at=at: s.set_material(s.focus, **{gene: grid[at]}))
    imgui.same_line(150)
    imgui.set_next_item_width(140)
    inner = st.sliding.get("inner", g.inner)
    _, inner = imgui.slider_float("##inner", inner, *b.inner, "inner %.2f")
    _slid(st, "gene.inner", "inner", inner, lambda: s.set_material(s.focus, inner=float(inner)))


def _slid(st: AppState, widget: str, gene: str, value, apply) -> None:
    """A gene slider: its value follows the pointer while held; letting go makes the new individual."""
    from imgui_bundle import imgui

    reg(st, widget)
    if imgui.is_item_deactivated_after_edit():
        st.sliding.pop(gene, None)
        do(st, "genes", apply)
    elif imgui.is_item_active():
        st.sliding[gene] = value
    else:
        st.sliding.pop(gene, None)


def _mirror(st: AppState) -> None:
    s = st.studio
    if do(st, "mirror", s.mirror):
        r = s.last_mirror
        created = f"; added {', '.join(r['created_lines'])} to rig.toml" if r["created_lines"] else ""
        st.status = (f"mirrored onto {'+'.join(r['lines'])} as #{s.focus}: residual "
                     f"{r['residual']['max']:.3g} ({100 * r['residual']['max_rel']:.3g} % of the mesh){created}")


def _export(st: AppState) -> None:
    from .rigedit import set_library

    s = st.studio
    result = do(st, "export", s.export, st.export_path)
    if not result:
        return
    st.status = f"exported {len(s.session.saved())} motion(s) to {result}"
    try:
        if set_library(s.rig, result) is not None:
            st.status += "; rig.toml now names it as the rig's library"
            st.library = None
    except EvolutionError as exc:
        st.status += f" (rig.toml not changed: {exc})"


# ---------------------------------------------------------------------------- the grid


def gui_grid(st: AppState) -> None:
    from imgui_bundle import imgui

    s = st.studio
    grid = s.grid()
    io = imgui.get_io()
    pins = set(s.session.population)
    dl = imgui.get_window_draw_list()
    try:
        current = s.current_key()
    except EvolutionError:
        current = None
    for cell in range(s.cells):
        if cell % 3:
            imgui.same_line()
        imgui.begin_group()
        ident = grid[cell] if cell < len(grid) else None
        tex = None if ident is None else st.gl.thumbs.texture(ident, st.time)
        p = imgui.get_cursor_screen_pos()
        if tex is not None:
            st.gl.pictures.image(tex, (GRID_TILE, GRID_TILE))
        else:
            imgui.dummy((GRID_TILE, GRID_TILE))
            dl.add_rect_filled(p, (p.x + GRID_TILE, p.y + GRID_TILE), 0xFF302820)
        reg(st, f"grid.{cell}")
        if ident is not None:
            if imgui.is_item_clicked(0):
                s.select(ident, add=io.key_ctrl)
            elif imgui.is_item_clicked(1):
                st.compare_with, st.compare = ident, "individual"
            colour = YELLOW if ident in s.selection else (WHITE if ident == s.focus else None)
            if colour is not None:
                dl.add_rect((p.x - 2, p.y - 2), (p.x + GRID_TILE + 2, p.y + GRID_TILE + 2), colour, 0.0,
                            3.0 if ident in s.selection else 1.5)
            ind = s.individual(ident)
            imgui.push_id(cell)
            if imgui.small_button("unpin" if ident in pins else "pin"):
                do(st, "pin", s.toggle_pin, ident)
            reg(st, f"pin.{cell}")
            imgui.pop_id()
            imgui.same_line()
            old = current is not None and s.spaces.key_of(ind) != current
            imgui.text(f"#{ident} {ind.operator}" + ("  [pinned]" if ident in pins else "") + ("  (old)" if old else ""))
            if old and imgui.is_item_hovered():
                imgui.set_tooltip("made on an earlier version of its lines or material: it keeps that version")
        else:
            imgui.text_disabled("empty")
        imgui.end_group()
    cells = [st.next_rects[f"grid.{c}"] for c in range(s.cells) if f"grid.{c}" in st.next_rects]
    if cells:
        st.next_rects["grid"] = (min(r[0] for r in cells), min(r[1] for r in cells),
                                 max(r[2] for r in cells), max(r[3] for r in cells))
    imgui.text_disabled("click: focus · Ctrl+click: select for mating · right-click: compare · 1-9 keys")

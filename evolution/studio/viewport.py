"""The studio's 3D view: the focused individual (or two side by side, or the kept motions together),
its Active Lines and main points, orbit, pan and zoom, dragging a main point, picking anchors.

**What you see is what you grab.** The lines and main points are drawn on the shape at the weight
the view shows (playing or paused), and a click picks the handles where the last frame drew them.
A drag keeps that weight: the point follows the pointer at the shown time, so its end p(1) moves
by the pointer's move divided by the weight (T enters p(t) as t·T); below weight 0.1 the view
first goes to 1, where a move of the end is visible. A drag that starts on a handle never orbits.

Mouse: left or right drag orbits, the wheel zooms, middle drag (or Shift + left drag) pans. In the
line editor a click (press and release without moving) adds an anchor, a right click takes the
last one back; a drag only ever orbits or pans.
"""

from __future__ import annotations

import numpy as np

from .pick import hide_groups, pan_target, pick_vertex, project, ray, screen_delta_to_world
from .state import AppState, Drag, button, chord, do, reg

__all__ = ["gui_view", "shown_weight", "HANDLE_PX"]

WHITE, YELLOW, CYAN, RED = 0xFFFFFFFF, 0xFF33DDFF, 0xFFFFDD55, 0xFF4444FF  # ImGui ABGR
HANDLE_PX = 9.0  # a click this close to a drawn main point grabs it
SMALL_WEIGHT = 0.1  # a grab below this weight moves the view to 1 first


def shown_weight(st: AppState) -> float:
    """The weight the view shows: a drag's; while playing, the time rounded to the thumbnails' frames (a
    play repeats pictures already drawn); else the time slider."""
    if st.drag is not None:
        return st.drag.weight
    if st.play:
        n = st.gl.thumbs.frames - 1
        return round(st.time * n) / n
    return float(st.time)


def _kept_preview(st: AppState):
    """(motions, weights) of the kept motions whose preview slider is above 0, or None."""
    s = st.studio
    saved = s.session.saved()
    on = [(n, w) for n, w in st.kept_weights.items() if w > 0.0 and n in saved]
    if not on:
        return None
    motions = s.motions([saved[n] for n, _ in on])
    return motions, [w for _, w in on]


def _resize(st: AppState, vw: int, vh: int) -> None:
    from .views import MainView

    gl = st.gl
    if (vw, vh) == gl.view.size or vw <= 64 or vh <= 64:
        return
    cam = gl.view.camera
    gl.view.release()
    gl.view = MainView(gl.ctx, st.studio.mesh, (vw, vh))
    if cam is not None:
        gl.view._renderer(gl.view.size)
        c = gl.view.camera
        c.target, c.distance, c.yaw, c.pitch = cam.target, cam.distance, cam.yaw, cam.pitch


def _visible_faces(st: AppState):
    """The faces to draw and pick on: all, or those of the pieces not hidden in the line editor
    (`pick.hide_groups`: the rig's [[attach]] parts, or the mesh's connected components)."""
    ed = st.editor
    if not (ed.on and ed.hidden):
        return None
    mesh = st.studio.mesh
    _, group = hide_groups(st.studio.rig)
    keep = ~np.isin(group[mesh.faces[:, 0]], sorted(ed.hidden))
    return np.flatnonzero(keep)


def gui_view(st: AppState) -> None:
    from imgui_bundle import imgui

    s, view = st.studio, None
    avail = imgui.get_content_region_avail()
    vw = int(avail.x)
    vh = int(min(avail.y - 150, vw * 0.75))
    _resize(st, vw, vh)
    view = st.gl.view
    motion, work = (None, None) if s.focus is None else (s.motions([s.focus])[0], s.work(s.focus))
    kept = None if st.editor.on else _kept_preview(st)
    if st.editor.on or kept is not None:  # anchors are picked on the rest pose; kept ones show on their own
        motion, work = None, None
    who = s.focus if motion is not None else None
    if st.drag is not None and st.drag.motion is not None:
        motion, who = st.drag.motion, ("drag", id(st.drag.motion))
    w = shown_weight(st)
    st.shown_weight = w
    half = st.compare != "off"
    faces = _visible_faces(st)
    cam = view.camera
    camera_key = None if cam is None else (tuple(np.round(cam.target, 9)), cam.distance, cam.yaw, cam.pitch)
    kept_key = None if kept is None else (tuple(id(m) for m in kept[0]), tuple(kept[1]))
    key = ("main", half, camera_key, who, w, st.preview, st.preview_weight if st.preview else None, kept_key,
           st.tinted, st.wireframe, None if faces is None else faces.size)
    tex = view.cached(key) if camera_key is not None else None
    if tex is None:
        shape = None
        if kept is not None:
            shape = view.blended(kept[0], kept[1])
        elif motion is not None:
            lib = _library_motion(st) if st.preview is not None else None
            if lib is not None:
                shape = view.blended([motion, lib], [w, st.preview_weight])
            else:
                shape = s.shapes_of(motion).vertices([motion], [w])[0]
        view.set_tint(motion if st.tinted else None)
        tex = view.draw(shape, key=key, half=half, tinted=st.tinted and motion is not None, wireframe=st.wireframe,
                        faces=faces)
    p = imgui.get_cursor_screen_pos()
    size = tex.size
    st.gl.pictures.image(tex, size)
    rect = (p.x, p.y, size[0], size[1])
    if half:
        _compare(st, camera_key, w)
    _input(st, rect, (p.x, p.y, size[0] * (2 if half else 1), size[1]), motion, work, faces)
    _overlay(st, rect, motion, work, w)
    _controls(st)


def _compare(st: AppState, camera_key, w: float) -> None:
    from imgui_bundle import imgui

    s, view = st.studio, st.gl.view
    other = st.compare_with if st.compare == "individual" else None
    ckey = ("compare", camera_key, other, w, st.wireframe)
    tex2 = view.cached(ckey)
    if tex2 is None:
        shape2 = None
        if other is not None:
            om = s.motions([other])[0]
            shape2 = s.shapes_of(om).vertices([om], [w])[0]
        tex2 = view.draw(shape2, key=ckey, half=True, tinted=False, wireframe=st.wireframe)
    imgui.same_line(0, 0)
    st.gl.pictures.image(tex2, tex2.size)


def _pressed_button() -> int:
    from imgui_bundle import imgui

    return next((b for b in (0, 1, 2) if imgui.is_mouse_clicked(b)), -1)


def _input(st: AppState, rect, full, motion, work, faces) -> None:
    from imgui_bundle import imgui

    io = imgui.get_io()
    x, y, fw, fh = full
    imgui.set_cursor_screen_pos((x, y))
    imgui.invisible_button("view", (fw, fh), imgui.ButtonFlags_.mouse_button_left
                           | imgui.ButtonFlags_.mouse_button_right | imgui.ButtonFlags_.mouse_button_middle)
    reg(st, "view")
    hovered, active = imgui.is_item_hovered(), imgui.is_item_active()
    view = st.gl.view
    cam = view.camera  # what orbit, pan and zoom change
    shown = view.view_camera(st.compare != "off")  # what the left picture was drawn with
    mx, my = io.mouse_pos.x, io.mouse_pos.y
    if imgui.is_item_activated():
        st.press = _pressed_button()
        st.pan = False
    if hovered and io.mouse_wheel:
        cam.zoom(1.1 ** io.mouse_wheel)
    if st.drag is not None:
        _drag_update(st, shown, rect, mx, my)
        return
    if st.editor.on:
        if imgui.is_item_deactivated():
            b = getattr(st, "press", -1)
            still = b >= 0 and io.mouse_drag_max_distance_sqr[b] <= io.mouse_drag_threshold ** 2
            if still and b == 0 and not st.pan:
                _add_anchor(st, shown, rect, mx, my, faces)
            elif still and b == 1 and st.editor.anchors:
                from .lineedit import retrace

                st.editor.anchors.pop()
                retrace(st)
    elif hovered and imgui.is_mouse_clicked(0) and not io.key_shift and motion is not None:
        hit = _handle_at(st, mx, my)
        if hit is not None:
            _grab(st, hit[0], hit[1], motion, work, mx, my)
            return
    if not active:
        return
    d = io.mouse_delta
    if imgui.is_mouse_dragging(2) or (io.key_shift and imgui.is_mouse_dragging(0)):
        cam.target = pan_target(shown, rect, d.x, d.y)
        st.pan = True
    elif imgui.is_mouse_dragging(0) or imgui.is_mouse_dragging(1):
        cam.orbit(-d.x * 0.4, d.y * 0.4)


def _add_anchor(st: AppState, shown, rect, mx, my, faces) -> None:
    from .lineedit import retrace

    mesh = st.studio.mesh
    o, d = ray(shown, rect, mx, my)
    tris = mesh.faces if faces is None else mesh.faces[faces]
    v = pick_vertex(mesh.vertices, tris, o, d, prefer=st.studio.rig.skin_mask)  # the skin before the pieces
    if v is None:
        st.status = "no mesh under the mouse" + (" (hidden pieces are not picked)" if faces is not None else "")
        return
    st.editor.anchors.append(v)
    retrace(st)


def _handle_at(st: AppState, mx, my) -> tuple[int, float] | None:
    """(main point, weight) of the handle drawn nearest the pointer (within HANDLE_PX) in the frame on
    screen, or — a playing handle moves — in one of the two before it (newest first); None if none."""
    for weight, handles in reversed(st.drawn):
        if not handles:
            continue
        k, (hx, hy) = min(handles.items(), key=lambda kv: np.hypot(kv[1][0] - mx, kv[1][1] - my))
        if np.hypot(hx - mx, hy - my) <= HANDLE_PX:
            return k, weight
    return None


def _grab(st: AppState, k: int, w: float, motion, work, mx, my) -> None:
    """Start dragging main point k at the weight it was drawn at (the picture does not jump)."""
    import json

    s = st.studio
    if w < SMALL_WEIGHT:
        w = 1.0  # at rest a move of the end cannot be seen: show the end
    st.play, st.time = False, w
    at = s.shapes_of(motion).points(motion, work.space.slots[[k]], w)[0]
    st.drag = Drag(s.focus, k, (mx, my), at, w, work)
    handle = project(st.gl.view.view_camera(st.compare != "off"), st.view_rect, at[None])[0][0]
    st.log(json.dumps({"grab": k, "individual": s.focus, "weight": w, "handle": [float(x) for x in handle],
                       "pointer": [mx, my]}))


def _drag_update(st: AppState, shown, rect, mx, my) -> None:
    from imgui_bundle import imgui

    s, d = st.studio, st.drag
    dx, dy = mx - d.start[0], my - d.start[1]
    end = screen_delta_to_world(shown, rect, d.at, dx, dy) / d.weight  # the end's move for this move at d.weight
    if imgui.is_mouse_down(0):
        d.motion = s.motion_of(s.dragged(d.ident, d.point, end), d.work)
        d.delta, d.pixels = end, (dx, dy)
        return
    st.drag = None
    if abs(dx) + abs(dy) >= 1.0:
        do(st, "drag", lambda: s.drag(d.ident, d.point, end, (dx, dy), weight=d.weight))


def _overlay(st: AppState, rect, motion, work, w: float) -> None:
    from imgui_bundle import imgui

    dl = imgui.get_window_draw_list()
    s = st.studio
    cam = st.gl.view.view_camera(st.compare != "off")
    x, y, rw, rh = rect
    st.handles, st.handles_weight, st.view_rect = {}, w, rect
    dl.push_clip_rect((x, y), (x + rw, y + rh), True)
    try:
        if st.editor.on:
            ed = st.editor
            if ed.line is not None:
                pts, _ = project(cam, rect, s.mesh.vertices[ed.line.vertices])
                for a, b, colour, thickness in _polyline(pts, ed.line.closed, YELLOW):
                    dl.add_line(a, b, colour, thickness)
            for a in ed.anchors:
                q, _ = project(cam, rect, s.mesh.vertices[[a]])
                dl.add_circle_filled(tuple(q[0]), 5.0, RED)
            return
        if motion is None:
            return
        segments, points = _overlay_of(st, cam, rect, motion, work, w)
        for a, b, colour, thickness in segments:
            dl.add_line(a, b, colour, thickness)
        for k, q, colour in points:
            dl.add_circle_filled(q, 6.0, colour)
            dl.add_circle(q, 7.0, 0xFF000000, 0, 1.5)
            dl.add_text((q[0] + 8, q[1] - 8), WHITE, str(k))
            st.handles[k] = q
            st.next_rects[f"point.{k}"] = (q[0] - 6, q[1] - 6, q[0] + 6, q[1] + 6)
    finally:
        dl.pop_clip_rect()
        st.drawn = (st.drawn + [(w, dict(st.handles))])[-3:]


def _overlay_of(st: AppState, cam, rect, motion, work, w: float):
    """([(a, b, colour, thickness)] line segments, [(k, (x, y), colour)] main points) of the overlay:
    projected once per motion, weight, camera, view rectangle and locks (a play repeats its weights,
    a still view repeats everything), then only drawn."""
    s = st.studio
    locks = tuple(bool(x) for x in s.locks_of(work.key))
    key = (id(motion), id(work), w, tuple(cam.target), cam.distance, cam.yaw, cam.pitch, cam.fov, tuple(rect), locks)
    cache = st.overlays
    got = cache.get(key)
    if got is not None and got[0] is motion and got[1] is work:
        cache.move_to_end(key)
        return got[2], got[3]
    shapes = s.shapes_of(motion)
    normals = s.mesh.normals.astype(np.float64)
    segments = []
    for line in work.lines:
        positions = shapes.points(motion, line.vertices, w)
        pts, _ = project(cam, rect, positions)
        # the part of the line on the far side of the surface is drawn faint (rest normals)
        facing = ((np.asarray(cam.eye) - positions) * normals[line.vertices]).sum(1) > 0
        segments += _polyline(pts, line.closed, YELLOW, facing)
    main, _ = project(cam, rect, shapes.points(motion, work.space.slots, w))
    points = [(k, (float(q[0]), float(q[1])), RED if locks[k] else CYAN) for k, q in enumerate(main)]
    cache[key] = (motion, work, segments, points)
    while len(cache) > OVERLAY_CACHE:
        cache.popitem(last=False)
    return segments, points


OVERLAY_CACHE = 48  # overlays kept (`AppState.overlays`): as many as the view keeps pictures (`MainView.CACHE`)


def _polyline(pts, closed, colour, facing=None) -> list:
    """[(a, b, colour, thickness)] the segments of a polyline through `pts` (N, 2): those between
    two vertices that face the eye full, the others faint and thin."""
    n = len(pts)
    faint = (colour & 0x00FFFFFF) | 0x50000000
    out = []
    for i in range(n - 1 + int(closed)):
        j = (i + 1) % n
        a, b = pts[i], pts[j]
        seen = facing is None or (facing[i] and facing[j])
        out.append(((float(a[0]), float(a[1])), (float(b[0]), float(b[1])), colour if seen else faint,
                    2.0 if seen else 1.0))
    return out


def _frame(st: AppState, line: bool) -> None:
    from runtime.render import Camera

    from .pick import line_camera

    s, view = st.studio, st.gl.view
    cam = view.camera
    if line and s.focus is not None:
        new = line_camera(s.mesh, s.work(s.focus).lines[0])
    else:
        new = Camera.fitting(s.mesh.vertices, aspect=view.size[0] / view.size[1])  # as the view opens
    cam.target, cam.distance, cam.yaw, cam.pitch = new.target, new.distance, new.yaw, new.pitch


def _controls(st: AppState) -> None:
    from imgui_bundle import imgui

    imgui.set_next_item_width(300)
    changed, t = imgui.slider_float("##time", st.time, 0.0, 1.0, "time %.2f")
    reg(st, "time")
    if changed:
        st.time, st.play = t, False
    imgui.same_line()
    if button(st, "Pause" if st.play else "Play", "play", chord("space")):
        st.play = not st.play
        if st.play:
            st.phase = 0.5 * st.time
    imgui.same_line()
    if button(st, "|<", "time.start", chord("home")):
        st.play, st.time = False, 0.0
    imgui.same_line()
    if button(st, ">|", "time.end", chord("end")):
        st.play, st.time = False, 1.0
    if not imgui.get_io().want_text_input:
        imgui.set_next_item_shortcut(chord("w"), imgui.InputFlags_.route_global)
    _, st.wireframe = imgui.checkbox("wireframe (W)", st.wireframe)
    reg(st, "wire")
    imgui.same_line()
    _, st.tinted = imgui.checkbox("tint support", st.tinted)
    reg(st, "tint")
    imgui.same_line()
    if button(st, "Frame line (F)", "frame.line", chord("f")):
        _frame(st, line=True)
    imgui.same_line()
    if button(st, "Frame all", "frame.all"):
        _frame(st, line=False)
    imgui.text("Compare:")
    for mode in ("off", "rest", "individual"):
        imgui.same_line()
        label = mode if mode != "individual" or st.compare_with is None else f"#{st.compare_with}"
        if imgui.radio_button(label + f"##{mode}", st.compare == mode):
            st.compare = mode
        reg(st, f"compare.{mode}")
    names = _library_names(st)
    imgui.set_next_item_width(200)
    if imgui.begin_combo("with", st.preview or "no library motion", imgui.ComboFlags_.height_largest):
        if imgui.selectable("no library motion", st.preview is None)[0]:
            st.preview = None
        for name in names:
            if imgui.selectable(name, name == st.preview)[0]:
                st.preview = name
            reg(st, f"preview.{name}")
        imgui.end_combo()
    reg(st, "preview")
    imgui.same_line()
    imgui.set_next_item_width(140)
    _, st.preview_weight = imgui.slider_float("##pw", st.preview_weight, 0.0, 1.0, "weight %.2f")
    reg(st, "preview.weight")
    imgui.text_disabled("drag: orbit · middle/Shift+drag: pan · wheel: zoom · drag a main point: it follows the "
                        "pointer at the time shown")
    if st.frame_times:
        imgui.text_disabled(_rate_text(st))


def _rate_text(st: AppState) -> str:
    """The frame rate over the last 60 frames, worked out again every 15 (a mean and a median each
    frame cost more than this whole panel's widgets)."""
    n = len(st.frame_times)
    seen = st.rate_text
    if seen is None or n - seen[0] >= 15:
        recent = np.array(st.frame_times[-60:])
        seen = st.rate_text = (n, f"{1.0 / max(recent.mean(), 1e-6):.0f} fps · frame {1e3 * np.median(recent):.1f} ms")
    return seen[1]


def _library_names(st: AppState) -> list[str]:
    if st.library is None:
        try:
            rig = st.studio.rig
            st.library = rig.library if rig.library_path is not None else False
        except Exception as exc:  # a broken library must not take the studio down
            st.status = f"library: {exc}"
            st.library = False
    return st.library.names if st.library else []


def _library_motion(st: AppState):
    lib = st.library
    if not lib or st.preview not in lib:
        return None
    return lib[st.preview]

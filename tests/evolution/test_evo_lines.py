"""Active Lines: the traced edge path, its main points, and errors that name line and anchor."""

from __future__ import annotations

import numpy as np
import pytest

from evolution.errors import EvolutionError
from evolution.lines import edge_graph, line_from_rig, trace_line
from evolution.synthetic import geodesic_sphere, nearest_vertex, two_spheres, write_rig
from runtime.rig import load_rig


def _edges(mesh):
    return {tuple(e) for e in mesh.edges.tolist()}


def test_open_line_is_an_edge_path_through_the_anchors_in_order(head_mesh, mouth, mouth_anchors):
    v = mouth.vertices.tolist()
    edges = _edges(head_mesh)
    assert all(tuple(sorted(p)) in edges for p in zip(v[:-1], v[1:]))
    assert len(set(v)) == len(v) >= 3
    assert [v.index(a) for a in mouth_anchors] == sorted(v.index(a) for a in mouth_anchors)
    assert v[0] == mouth_anchors[0] and v[-1] == mouth_anchors[-1]


def test_each_leg_is_a_shortest_edge_path(head_mesh, mouth, mouth_anchors):
    from scipy.sparse.csgraph import dijkstra

    g = edge_graph(head_mesh)
    pos = head_mesh.vertices.astype(np.float64)
    v = mouth.vertices
    for a, b in zip(mouth_anchors[:-1], mouth_anchors[1:]):
        i, j = list(v).index(a), list(v).index(b)
        leg = np.linalg.norm(np.diff(pos[v[i : j + 1]], axis=0), axis=1).sum()
        assert leg == pytest.approx(dijkstra(g, indices=a)[b], rel=1e-12)


def test_open_main_points_are_the_ends_and_the_arc_middle(mouth):
    assert mouth.main[0] == 0 and mouth.main[-1] == mouth.n - 1
    mid = mouth.arc[mouth.main[1]]
    assert abs(mid - mouth.length / 2) <= np.diff(mouth.arc).max() / 2 + 1e-12


def test_closed_line_returns_to_its_start_with_four_spread_main_points():
    mesh = geodesic_sphere(10)
    anchors = [nearest_vertex(mesh, p) for p in [(1, 0, 0.3), (0, 1, 0.3), (-1, 0, 0.3), (0, -1, 0.3)]]
    line = trace_line(mesh, "loop", anchors, closed=True)
    edges = _edges(mesh)
    v = line.vertices.tolist()
    assert tuple(sorted((v[-1], v[0]))) in edges  # the closing edge
    assert len(set(v)) == len(v)
    assert line.n_main == 4
    spacing = np.diff(np.concatenate([line.arc[line.main], [line.length]]))
    assert np.allclose(spacing, line.length / 4, atol=np.diff(line.arc).max())
    # repeating the first anchor at the end means the same closed line
    again = trace_line(mesh, "loop", anchors + anchors[:1])
    assert again.closed and np.array_equal(again.vertices, line.vertices)


def test_errors_name_the_line_and_the_anchor(head_mesh, mouth_anchors):
    with pytest.raises(EvolutionError, match=r"line 'lip'.*anchor 1 \(vertex 999999\)"):
        trace_line(head_mesh, "lip", [mouth_anchors[0], 999999])
    with pytest.raises(EvolutionError, match=r"line 'lip'.*anchor 1 .*repeats"):
        trace_line(head_mesh, "lip", [mouth_anchors[0], mouth_anchors[0], mouth_anchors[2]])
    a = mouth_anchors[0]
    b = int(head_mesh.edges[head_mesh.edges[:, 0] == a][0, 1])
    with pytest.raises(EvolutionError, match=r"line 'lip'.*at least 3"):
        trace_line(head_mesh, "lip", [a, b])
    # going back over the line: anchor 2 lies on the path already traced
    there = trace_line(head_mesh, "lip", [mouth_anchors[0], mouth_anchors[2]])
    back = int(there.vertices[there.n // 2])
    with pytest.raises(EvolutionError, match=rf"line 'lip'.*visited twice.*anchor 2 \(vertex {back}\)"):
        trace_line(head_mesh, "lip", [mouth_anchors[0], mouth_anchors[2], back])


def test_unreachable_anchor_on_another_component():
    mesh = two_spheres(4)
    left = nearest_vertex(mesh, (-1.25, 0, 1))
    right = nearest_vertex(mesh, (1.25, 0, 1))
    with pytest.raises(EvolutionError, match=r"anchor 1 \(vertex \d+\) cannot be reached.*components"):
        trace_line(mesh, "x", [left, right])


def test_rig_lines_and_unknown_names(tmp_path, head_mesh, mouth_anchors):
    write_rig(tmp_path / "rig", head_mesh, {"mouth": (mouth_anchors, False)})
    rig = load_rig(tmp_path / "rig")
    line = line_from_rig(rig, "mouth")
    assert line.n >= 3 and line_from_rig(rig, "mouth") is line  # cached on the mesh
    with pytest.raises(EvolutionError, match=r"no line named 'brow'.*mouth"):
        line_from_rig(rig, "brow")


def test_a_stored_line_is_the_traced_line_bit_for_bit_and_a_bad_one_is_refused(head_mesh, mouth):
    """Catches a session's stored line version giving another motion than the line it was traced as (arc
    lengths computed another way, main points re-placed, a closed line across the plane not rolled as
    traced), or a stored definition that does not fit the mesh accepted."""
    from evolution.lines import stored_line

    ring = [nearest_vertex(head_mesh, p) for p in [(0.0, 0.25, 0.85), (0.3, 0.0, 0.8), (0.0, -0.15, 0.9),
                                                   (-0.3, 0.0, 0.8)]]
    across = trace_line(head_mesh, "ring", ring[1:] + ring[:1], True, {"axis": "x", "center": 0.0})  # rolled
    for line in (mouth, across):
        got = stored_line(head_mesh, line.to_json())
        assert got.name == line.name and got.closed == line.closed and got.anchors == line.anchors
        for attr in ("vertices", "arc", "main"):
            assert getattr(got, attr).tobytes() == getattr(line, attr).tobytes(), attr
        assert got.length == line.length and got.key == line.key
    # main points as stored, not placed again (a rig's symmetry may have placed them off the plain rule)
    v = mouth.vertices.tolist()
    odd = stored_line(head_mesh, dict(mouth.to_json(), main=[v[0], v[1], v[-1]]))
    assert odd.main.tolist() == [0, 1, len(v) - 1]
    bad = dict(mouth.to_json(), vertices=mouth.vertices.tolist()[::2])  # no longer an edge chain
    with pytest.raises(EvolutionError, match="share no edge"):
        stored_line(head_mesh, bad)
    with pytest.raises(EvolutionError, match="main points"):
        stored_line(head_mesh, dict(mouth.to_json(), main=[0, 1]))
    with pytest.raises(EvolutionError, match="do not fit this mesh"):
        stored_line(head_mesh, dict(mouth.to_json(), vertices=[10 ** 6, 1, 2]))

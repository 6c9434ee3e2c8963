"""The repository's own structure: the architecture is documented in the repo, and blending
and rendering share GL helpers from below instead of importing each other."""

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def _imports(path: Path) -> set[str]:
    """Every module a file imports (relative imports resolved against its package), anywhere
    in the file, function bodies included."""
    package = ".".join(path.relative_to(REPO).with_suffix("").parts[:-1])
    out = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = package.split(".")
            if node.level:
                base = base[: len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.add(mod)
            out |= {f"{mod}.{a.name}" for a in node.names}
    return out


def test_blend_and_render_do_not_import_each_other():
    """Catches the circle blend/gpu.py → render.renderer → blend (SOFTWARE_RENDERERS): shared GL
    helpers belong in runtime/gl.py, below both."""
    for own, other in (("blend", "runtime.render"), ("render", "runtime.blend")):
        for path in sorted((REPO / "runtime" / own).glob("*.py")):
            bad = sorted(m for m in _imports(path) if m == other or m.startswith(other + "."))
            assert not bad, f"{path.relative_to(REPO)} imports {bad}"
    assert not {m for m in _imports(REPO / "runtime" / "gl.py") if m.startswith("runtime")}


def test_the_architecture_is_in_the_repo_and_docstrings_point_there():
    """Catches docstrings citing a DESIGN.md that is not in the repository (a newcomer cannot
    follow the reference)."""
    doc = REPO / "docs" / "architecture.md"
    assert doc.is_file() and "## The motion model" in doc.read_text(encoding="utf-8")
    assert not (REPO / "DESIGN.md").exists()
    offenders = []
    for folder in ("runtime", "tests", "shaders", "bench"):
        for path in sorted((REPO / folder).rglob("*")):
            if path.suffix not in (".py", ".comp", ".vert", ".frag", ".md") or "show" in path.parts:
                continue  # runtime/show/ is the show loop's, reviewed with it
            if path == Path(__file__).resolve():
                continue
            if "DESIGN.md" in path.read_text(encoding="utf-8", errors="replace"):
                offenders.append(str(path.relative_to(REPO)))
    assert not offenders, offenders

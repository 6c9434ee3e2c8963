"""Writing ``[[expression]]`` tables into a rig's mapping from the studio's kept motions.

An expression is a named set of weights (``[[expression]] name = "blink", weights = { blink_l =
1.0, blink_r = 1.0 }``, see ``runtime.show.expressions``). The studio builds one from the kept
motions' preview sliders and writes it with tomlkit — the mapping's comments and layout stay
byte for byte — atomically and with the file's permissions (``rigedit.write_atomic``). An
expression of the same name is updated in place (its weights; its trigger, envelope and the
rest stay). The new text is parsed back with the show's own mapping and expression readers
before it replaces the file, so a bad edit never reaches the disk. A rig without a mapping
gets ``mapping.toml`` beside its rig.toml, named there.
"""

from __future__ import annotations

from pathlib import Path

from ..errors import EvolutionError

__all__ = ["save_expression", "mapping_path"]

HEADER = "# The performance mapping of this rig; [[expression]]s written by the Mimesys studio.\n"


def mapping_path(rig) -> Path:
    """The rig's mapping file (named in rig.toml), or where the studio makes one."""
    return Path(rig.mapping_path) if rig.mapping_path is not None else Path(rig.directory) / "mapping.toml"


def _check(text: str, path: Path, names: list[str]) -> None:
    from runtime.errors import MimesysError
    from runtime.show.expressions import parse_expressions
    from runtime.show.mapping import parse_mapping

    try:
        parse_expressions(parse_mapping(text, names, source=str(path)))
    except MimesysError as exc:
        raise EvolutionError(f"{path}: the edited mapping would not load: {exc}") from None


def save_expression(rig, name: str, weights: dict[str, float], motion_names) -> Path:
    """Add (or update) ``[[expression]] name`` with `weights` (motion → weight, the zero ones left out)
    in the rig's mapping; `motion_names` are the motions it may name (the library's and the kept ones)."""
    import tomlkit

    from .rigedit import LINE_NAME_RE, set_mapping, write_atomic

    if not name or not LINE_NAME_RE.match(name):
        raise EvolutionError(f"expression name {name!r}: use letters, digits, '_' or '-'")
    weights = {m: round(float(w), 6) for m, w in weights.items() if float(w) != 0.0}
    if not weights:
        raise EvolutionError(f"expression {name!r}: set some kept motion's weight above 0 first")
    path = mapping_path(rig)
    new_file = not path.is_file()
    doc = tomlkit.parse(HEADER if new_file else path.read_text(encoding="utf-8"))
    table = tomlkit.inline_table()
    table.update(weights)
    entries = doc.get("expression")
    if entries is None:
        entries = tomlkit.aot()
        doc.append("expression", entries)
    for entry in entries:
        if entry.get("name") == name:
            entry["weights"] = table
            break
    else:
        entry = tomlkit.table()
        entry.add("name", name)
        entry.add("weights", table)
        entries.append(entry)
    text = tomlkit.dumps(doc)
    _check(text, path, sorted(set(motion_names)))
    write_atomic(path, text)
    if new_file:
        set_mapping(rig, path)
    return path

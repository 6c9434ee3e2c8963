"""Mimesys evolution: Basic Motions found by interactive evolution on Active Lines (paper §4–§7).

Modules, in the order data flows through them:

- ``lines``      Active Lines: shortest edge paths through a rig's anchors, main points (§5, §6.1)
- ``distances``  surface (heat / exact / Dijkstra) and space distances from line vertices, cached
- ``genome``     main-point paths (translation | rigid), interpolated along the line (§6.1)
- ``material``   the material function, eqs (4)–(8): genome → ``BasicMotion`` (§6.3)
- ``operators``  random (shape priors), mutate (qualities), mate (§6.2)
- ``session``    the SQLite (WAL) session store: individuals, population, undo, saved motions
- ``user``       the simulated user driving the operators towards a target
- ``bench``      ``mimesys bench material``
- ``cli``        ``mimesys evolve`` and ``mimesys bench material``

``evolution`` builds on the runtime core (mesh, motion, library, rig) and never imports ``devices``.
"""

from .errors import EvolutionError, EvolutionWarning

__all__ = ["EvolutionError", "EvolutionWarning"]

"""Mimesys runtime: mesh, Basic Motion model, library I/O, blending, rendering, outputs, CLI."""

__version__ = "0.1.0"

"""The show: device channels -> mapping -> weights -> blend -> render -> outputs (composes `devices` and the runtime)."""

from .mapping import Mapping, MappingError, MappingState, load_mapping, parse_mapping

__all__ = ["Mapping", "MappingError", "MappingState", "load_mapping", "parse_mapping"]

"""The runtime's exception hierarchy. Messages name the file, the value and what was expected."""


class MimesysError(Exception):
    """Base of every error Mimesys raises on purpose (the CLI turns these into exit status 2)."""


class RigError(MimesysError):
    """A mesh or rig directory is unusable: missing file, bad topology, anchors off the mesh."""


class LibraryError(MimesysError):
    """A Basic Motion library file is corrupt, truncated or does not match its mesh."""


class RenderError(MimesysError):
    """No usable GL context, or a GL object could not be made."""


class MissingDependency(MimesysError, ImportError):
    """An optional package is needed for this feature."""

    def __init__(self, package: str, extra: str, feature: str):
        super().__init__(f"{feature} needs the package '{package}': pip install 'mimesys[{extra}]'")
        self.package = package
        self.extra = extra


def require(module: str, extra: str, feature: str):
    """Import an optional module or raise MissingDependency with the install hint."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise MissingDependency(module, extra, feature) from exc

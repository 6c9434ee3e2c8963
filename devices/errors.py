"""The devices package's exception hierarchy.

`DeviceError` is the base of everything raised here on purpose; `ProtocolError`
is a malformed frame (decoders count these instead of raising them out of
`feed`); `DeviceLost` marks a connection that went away (the supervisor retries);
`DeviceFailed` one that can never be made (the device ends ``failed``, no retry);
`MissingDependency` names the extra to install.
"""

from __future__ import annotations


class DeviceError(Exception):
    """A device could not be opened, configured or read."""


class ProtocolError(DeviceError):
    """Bytes that do not form a valid frame of the named protocol."""


class DeviceLost(DeviceError):
    """The connection to a device went away (pty closed, USB pulled, socket error)."""


class DeviceFailed(DeviceError):
    """The device can never open as given: a path that does not exist, a file that is not of
    its format, an address already in use or a port missing when the device starts. Retrying
    cannot help; the message is one line a performer can act on."""


class EndOfStream(DeviceError):
    """A finite source (a take, a MIDI file, a sim with a duration) has no more samples."""


class MissingDependency(DeviceError, ImportError):
    """An optional package is needed for this feature."""

    def __init__(self, package: str, extra: str, feature: str):
        super().__init__(f"{feature} needs the package '{package}': pip install 'mimesys[{extra}]'")
        self.package = package
        self.extra = extra


def require(module: str, package: str, extra: str, feature: str):
    """Import an optional module, or raise MissingDependency with the install hint."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingDependency(package, extra, feature) from exc

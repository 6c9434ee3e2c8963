"""What is attached: HID devices (known profiles marked), serial ports, MIDI ports.

Each section is a list of dicts, or an "unavailable" line naming the missing
extra, so `mimesys devices` reads well on a machine with nothing attached.
"""

from __future__ import annotations

from .decoders.spacemouse import KNOWN
from .errors import MissingDependency, require
from .schemes import hid as hid_scheme


def hid_devices() -> list[dict]:
    hid = hid_scheme.hid_module()
    seen, out = set(), []
    for d in hid.enumerate(0, 0):
        vid, pid = d.get("vendor_id", 0), d.get("product_id", 0)
        if (vid, pid) in seen:
            continue  # one line per device, not per interface
        seen.add((vid, pid))
        profile = hid_scheme.profile_for(vid, pid)
        out.append({"url": f"hid://{vid:04x}:{pid:04x}" + (f"?profile={profile}" if profile else ""),
                    "name": KNOWN.get((vid, pid)) or d.get("product_string") or "",
                    "manufacturer": d.get("manufacturer_string") or "", "profile": profile})
    return out


def serial_ports() -> list[dict]:
    require("serial", "pyserial", "serial", "serial port listing")
    from serial.tools import list_ports

    return [{"url": f"serial://{p.device}?protocol=...", "name": p.description or "",
             "hwid": p.hwid or ""} for p in list_ports.comports()]


def midi_ports() -> list[dict]:
    mido = require("mido", "mido", "midi", "MIDI port listing")
    return [{"url": f"midi://{name}", "name": name} for name in mido.get_input_names()]


def discover() -> dict:
    """``{section: {"devices": [...]} | {"unavailable": reason}}`` for hid, serial, midi."""
    out = {}
    for name, fn in (("hid", hid_devices), ("serial", serial_ports), ("midi", midi_ports)):
        try:
            out[name] = {"devices": fn()}
        except MissingDependency as exc:
            out[name] = {"unavailable": str(exc)}
        except Exception as exc:  # a backend failing (no ALSA, no JACK server): say so, list the others
            hint = (" (no MIDI system here: start JACK and set MIDO_BACKEND=mido.backends.rtmidi/UNIX_JACK)"
                    if name == "midi" else "")
            out[name] = {"unavailable": f"{type(exc).__name__}: {exc}{hint}"}
    return out

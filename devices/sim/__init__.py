"""Simulators at the wire level (pty serial devices, OSC/VMC senders, a JACK MIDI
port, a stand-in for `hid.device`) and synthetic performers for ``sim://``."""

"""One module per URL scheme (pyserial-style handlers); see devices.registry."""

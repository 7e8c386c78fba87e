"""Real devices on serial lines, and emulators of them (``docs/haptoct_protocol.md``)."""

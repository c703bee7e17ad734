"""The peaks of the currents and the lowest bus, searched between samples."""

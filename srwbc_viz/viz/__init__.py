"""The browser GUI (viser): reads the simulation's telemetry, sends it commands."""

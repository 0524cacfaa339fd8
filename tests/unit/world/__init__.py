"""Unit tests of `swarm/world/`."""

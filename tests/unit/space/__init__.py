"""Unit tests of `swarm/space/`."""

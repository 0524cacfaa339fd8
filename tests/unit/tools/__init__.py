"""Unit tests of `swarm/tools/`."""

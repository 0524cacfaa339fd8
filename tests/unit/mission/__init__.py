"""Unit tests of `swarm/mission/`."""

"""Unit tests of `swarm/evidence/`."""

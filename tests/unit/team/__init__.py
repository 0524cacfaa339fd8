"""Unit tests of `swarm/team/`."""

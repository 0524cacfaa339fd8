"""Unit tests of `swarm/planners/`."""

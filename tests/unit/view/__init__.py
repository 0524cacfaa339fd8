"""Unit tests of `swarm/view/`."""

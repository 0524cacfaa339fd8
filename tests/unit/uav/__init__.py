"""Unit tests of `swarm/uav/`."""

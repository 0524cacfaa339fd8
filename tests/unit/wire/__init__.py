"""Unit tests of `swarm/wire/`."""

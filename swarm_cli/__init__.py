"""The `swarm` command line: the top layer, above the core, the agents and the offline tools."""

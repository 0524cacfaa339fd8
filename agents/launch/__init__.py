"""`swarm launch`: the wiring, the topology plan, the supervisor, the fault injector, what
the launcher hears, its main loop, progress and the summary."""

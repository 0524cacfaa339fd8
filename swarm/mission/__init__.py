"""The mission: the scenario file and the one mission-outcome reducer."""

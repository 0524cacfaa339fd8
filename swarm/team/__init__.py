"""The team: the sans-IO UAV peer, membership, its cadences and what it watches."""

"""Evidence: a history as an observer heard it, the typed notices, convergence, and the
promises `swarm verify` judges."""

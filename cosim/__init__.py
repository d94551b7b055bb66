"""Co-simulation of the controller against the plant: scenarios, sweeps, results, CLI."""

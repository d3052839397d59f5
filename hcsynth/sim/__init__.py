"""Simulation: one closed loop, a batch of them, the metrics, several specs compared."""

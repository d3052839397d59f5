"""Physics: the contact laws, their equilibrium and linearization, the robot axis."""

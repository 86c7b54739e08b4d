"""Built-in motion planners: OMPL planners by name, and ARA* over a task-space lattice."""

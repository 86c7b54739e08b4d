"""The conveyor pick-and-place system (Cowley et al.): perception, tracking, manipulation."""

"""Built-in post-grasp tasks (manip.tasks entry points): place, drop, insert."""

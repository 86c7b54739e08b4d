"""The tactile grasping system (paper: tactile-grasping-under-pose-uncertainty).

World-relative trajectories, observation tables, the belief state and its update, and
(part 2) the decision procedures.
"""

"""The tactile grasping system (paper: tactile-grasping-under-pose-uncertainty): WRTs, observation tables, belief state, decisions."""

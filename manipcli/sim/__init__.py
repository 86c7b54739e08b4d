"""The simulation layer: the only package that imports pybullet.

``world.World`` (one private pybullet client per world), ``hand_motion`` (driving any
``Hand``), ``verify`` (the grasp-verification trial). Importing this package imports
nothing heavy; pybullet is imported, silently, when the first ``World`` is made.
"""

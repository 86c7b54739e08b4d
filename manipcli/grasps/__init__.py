"""Grasps: the grasp database (``database``), candidates (``sampling``) and the core of
``manip record-grasp`` (``record``). No pybullet here; verification runs in ``manipcli.sim``.
"""

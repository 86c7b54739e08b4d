"""manip: robot manipulation under uncertainty, reproduced in simulation.

The package is layered (see docs/architecture.md):

- ``manipcli.cli``: the thin typer front end, one module per subcommand.
- ``manipcli.config``: the one pydantic config tree and its sources.
- ``manipcli.extension_points``: every plugin kind and its interface.
- ``manipcli.objects``, ``manipcli.grasps``: object models and grasp databases.
- ``manipcli.sim``: the only layer that talks to pybullet.
- ``manipcli.runs``: MCAP run files, their schemas, and recovery of files cut short.
- ``manipcli.executors``: deterministic trial loops over executor plugins.
"""

__version__ = "0.1.0"

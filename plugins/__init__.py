"""manip's built-in plugins (installed as ``manip_plugins``).

They register through entry points in manip's pyproject.toml exactly as third-party
plugins do; nothing in the core imports them directly.
"""

"""manip's built-in object library (data; installed as ``manip_objects``). See README.md."""

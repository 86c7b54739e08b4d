"""An example third-party hand plugin for manip."""

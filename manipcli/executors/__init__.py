"""Deterministic trial loops over executor plugins (see ``trials``)."""

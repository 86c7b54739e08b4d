"""Assertions shared by the CLI tests (pytest puts this folder on the import path)."""

from __future__ import annotations


def assert_bad_input(r, *words: str) -> None:
    """Exit status 2 and one stderr line (no traceback) that contains every word."""
    assert r.returncode == 2, r
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    for w in words:
        assert w in lines[0], lines[0]

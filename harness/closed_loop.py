"""Moved to :mod:`harness.engine.drive` in hillbench 0.2."""

from harness._moved import moved

__getattr__ = moved(__name__, "harness.engine.drive")

"""Moved to :mod:`harness.recording.drive` in hillbench 0.2."""

from harness._moved import moved

__getattr__ = moved(__name__, "harness.recording.drive")

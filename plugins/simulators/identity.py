"""The identity simulator: the rollout is the control itself (the paper's section 3)."""

from __future__ import annotations

from harness import Rollout, hookimpl


class Identity:
    """Identity: no motion model; the heuristic scores the control values directly."""

    def __init__(self, space, world=None) -> None:
        self.space = space

    def rollout(self, controls):
        return Rollout(controls=controls)


@hookimpl
def register_simulators(register):
    register("identity", Identity)

"""Planning and running suites: :mod:`~harness.suite.run` (the one way a suite runs), on an
executor (:mod:`~harness.suite.executors`: the process pool of :mod:`~harness.suite.pool`,
serial, or Dask), with estimates (:mod:`~harness.suite.estimate`) and progress
(:mod:`~harness.suite.progress`)."""

from harness.specs import Suite
from harness.suite.run import SuitePlan, SuiteRun, plan_suites, run_suite, run_suites

__all__ = ["Suite", "SuitePlan", "SuiteRun", "plan_suites", "run_suite", "run_suites"]


def __getattr__(name: str):
    # harness.suite was one module until hillbench 0.2: its other names are run's
    from harness.suite import run

    return getattr(run, name)

"""What makes a number: one trial (:mod:`~harness.engine.trial`) runs one search
(:mod:`~harness.engine.loop`) or one closed-loop drive (:mod:`~harness.engine.drive`); costs come
from :mod:`~harness.engine.evaluation` and the exact tables (:mod:`~harness.engine.tables`),
distinct configurations are counted by :mod:`~harness.engine.distinct`, computed run lengths
come from :mod:`~harness.engine.run_length`, and :mod:`~harness.engine.alarm` bounds a plugin call.
"""

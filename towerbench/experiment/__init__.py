"""Producing trial records: the Hydra app, run configs, the one trial loop, problem sources, results and logs.

Everything that plans goes through :func:`towerbench.experiment.trial.run_trials` (OMPL's
``Benchmark::benchmark``): it owns seeding, the deadline, isolation, timing and the dense re-check, and
:class:`towerbench.experiment.runner.TrialRunner` adds identity, resume and the run directory's files.
"""

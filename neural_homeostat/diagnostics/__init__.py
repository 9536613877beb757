"""Tools that measure and test the package, not parts of a training run.

- :mod:`.bench`: throughput of each stage (``python -m neural_homeostat.diagnostics.bench``);
- :mod:`.timing`: one PPO iteration exactly as ``train.py`` runs it, for the bench;
- :mod:`.profile_step`: where one environment step's time goes;
- :mod:`.crashtest`: ``kill -9`` a run at random moments, resume it, and check that it
  ends as an uninterrupted run does.
"""

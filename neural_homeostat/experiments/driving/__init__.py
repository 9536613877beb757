"""Driving a trained agent: the part of an experiment that steps the environment.

- :mod:`.agent` reads a run (its checkpoint and config) into an
  :class:`~.agent.Agent` that builds batched environments of its task and acts in them;
- :mod:`.transforms` holds the interventions, as TorchRL transforms of that
  environment: a clamp of what the policy senses, a heat kick to the body;
- :mod:`.runner` steps a policy through the environment and records what happens;
- :mod:`.thermal` records a thermal agent condition by condition, the runs that the
  thermal clamping and the heat perturbation both make.

Nothing here writes a file or draws: the commands one folder up decide what to run
and what to keep.
"""

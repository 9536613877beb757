"""Experiments on trained agents (SPEC 6), each a ``key=value`` command with a figure.

=====================================================  ==================================
``python -m neural_homeostat.experiments.<command>``   what it does
=====================================================  ==================================
``evaluate run=RUN``                                   test episodes: length, return,
                                                       ||x||, meals (table, JSON, PNG)
``sweep_report sweep=MULTIRUN``                        Fig. 3 / 5 top: length and
                                                       cumulative deaths per iteration
``trace run=RUN``                                      Fig. 3 bottom / 5 a: trajectory
                                                       and interoception, 40,000 steps
``clamping run=RUN[,RUN...]``                          Fig. 4 (TRP grid) or Fig. 5 b, c
                                                       (thermal), by the agents' task
``perturbation run=THERMAL_RUN``                       Supp. H: heat kicks mid-episode
``random_policy [out=FILE]``                           survival of a random policy
``figures results=RESULTS``                            the results: Fig. 3 / 5 top per
                                                       task and the results table, from
                                                       the committed runs
``choice run=RUN``                                     Fig. 4 / 5 b, c in one number:
                                                       P(lacking colour first | meal);
                                                       thermal: motor RMS hot / cold
``search study=DIR runs=DIR``                          the CPU recipe's Optuna search
                                                       (trials are train.py runs)
=====================================================  ==================================

Every command takes ``out=FOLDER`` and ``progress=false``, and ``-h`` lists its
options.

The folder shows three kinds of module:

- **the commands**, one module each, here at the top so that their names stay
  ``python -m neural_homeostat.experiments.<command>`` (the name each records in its
  ``command.json``); :mod:`.common` is what they share (output folder,
  ``command.json``, progress bar);
- :mod:`.driving`: what steps a trained agent, for the commands that run one —
  :mod:`.driving.agent` reads a run (checkpoint and config), :mod:`.driving.transforms`
  clamps or perturbs the batched environment, :mod:`.driving.runner` steps and
  records, :mod:`.driving.thermal` records a thermal agent condition by condition;
- :mod:`.analysis`: what reads the written files back and draws them —
  :mod:`.analysis.results` reads a command's CSV/NPZ/JSON, :mod:`.analysis.plots`
  draws every figure, :mod:`.analysis.table` builds the results table. The notebooks
  in ``notebooks/`` use this package only.

Training run directories (config, metrics, summary) are read for ``sweep_report``,
``figures`` and the results table by :mod:`neural_homeostat.runs.read`, in the package
that owns a run's files.

A command never imports another's internals: what two commands share lives in
:mod:`.driving` or :mod:`.analysis`. (``choice`` runs the ``clamping`` command itself,
through its config and entry function, and reduces its result to one number.)
"""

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
options. Data flow: :mod:`.agent` reads a run (checkpoint and config),
:mod:`.transforms` clamps or perturbs the batched environment, :mod:`.runner` steps
and records, the command writes CSV/NPZ/JSON, :mod:`.results` reads them back and
:mod:`.plots` draws them; the notebooks in ``notebooks/`` do the last two only.
"""

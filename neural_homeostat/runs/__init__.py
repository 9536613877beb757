"""Run directories: the one place that knows what a training run leaves on disk.

Everything else asks this package for a run's files; nothing else writes a file name
of a run.

- :mod:`.layout`: every name in a run directory (``config.yaml``, ``metrics.csv``,
  ``summary.json``, ``checkpoints/last.pt``, ``.lock``, ...) and the paths built on them;
- :mod:`.files`: atomic writes, the temporaries a killed writer leaves, and file-system
  refusals as one sentence (:class:`~.files.RunDirError`);
- :mod:`.lock`: one writer at a time (``flock`` on ``.lock``; stale locks, Slurm requeues);
- :mod:`.directory`: whose directory it is: a new run writes only where no other run's
  files are; unique default directories; a start killed before its first checkpoint;
- :mod:`.checkpoint`: the checkpoint format (checksummed, loaded ``weights_only``);
- :mod:`.metrics`: ``metrics.csv``, kept whole across kills and repaired on resume from
  TorchRL's CSV log;
- :mod:`.policy_file`: the part of a checkpoint that acting needs;
- :mod:`.read`: reading runs back for reports and figures (no simulator needed);
- :mod:`.snapshot`: the files of a run to commit and carry on in a later session.

What a run *does* with these (when it checkpoints, what it resumes from) is
:mod:`neural_homeostat.training`'s; what the command line names is
:mod:`neural_homeostat.hydra_cli`'s.
"""

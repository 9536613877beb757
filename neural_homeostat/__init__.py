"""neural_homeostat: homeostatic RL with low-level continuous motor control.

``neural_homeostat.load("trp")`` returns the paper's two-resource problem as a
``dm_control.composer.Environment``; ``load("thermal")`` the body-temperature task.
"""

from neural_homeostat.registry import load, make_config, make_task, task_names

__version__ = "0.1.0"

__all__ = ["load", "make_config", "make_task", "task_names", "__version__"]

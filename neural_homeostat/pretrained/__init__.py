"""Trained agents that ship with the package: the actor of a run and its provenance.

    python -m neural_homeostat.rollout task=trp policy=pretrained video=trp.mp4

Each file is a policy file
(:func:`neural_homeostat.experiments.driving.agent.save_policy`) made from one of the
runs committed under ``results/``; :func:`load` returns it as an
:class:`~neural_homeostat.experiments.driving.agent.Agent` whose ``provenance`` names
the run, its frames and its final test episode length.
"""

from __future__ import annotations

from pathlib import Path

FILES = {"trp": "trp_shaped.pt", "thermal": "thermal_shaped.pt"}
"""The pretrained agent of each task: the best run's actor."""


def path(task: str) -> Path:
    """The policy file of ``task``'s pretrained agent; one clear error if none ships."""
    from neural_homeostat.experiments.driving.agent import AgentError

    if task not in FILES:
        raise AgentError(f"no pretrained agent for task {task!r}; there are: "
                         f"{', '.join(sorted(FILES))}")
    file = Path(__file__).with_name(FILES[task])
    if not file.is_file():
        raise AgentError(f"no pretrained {task} agent ships with this version yet; train "
                         f"one (python train.py env={task} experiment=cpu) and use "
                         "policy=checkpoint checkpoint=RUN")
    return file


def load(task: str):
    """The pretrained agent of ``task``."""
    from neural_homeostat.experiments.driving.agent import load_agent

    return load_agent(path(task), task=task)


__all__ = ["FILES", "load", "path"]

"""Does the agent choose by need? One number from the Fig. 4 protocol.

    python -m neural_homeostat.experiments.choice run=RUN            # TRP
    python -m neural_homeostat.experiments.choice run=THERMAL_RUN    # thermal

TRP: the clamping trials (:mod:`~neural_homeostat.experiments.clamping`) as a
two-choice test: one blue and one red ball ``radius`` = 3 m from the walker, the
nutrients the policy sees clamped on the ``grid`` x ``grid`` lattice, ``trials``
trials per cell. The answer is P(the lacking colour is eaten first | a meal) in the
cells where one clamped nutrient is at least 1.0 below the other (chance: 0.5), with
its count and 95 % Wilson interval, and P(a meal) in those cells
(:func:`~neural_homeostat.experiments.analysis.results.choice_by_need`).

Thermal: the Fig. 5 b, c clamp; the answer is the late motor RMS clamped hot over
clamped cold (the paper's agent: below 1, it moves less when it feels hot;
:func:`~neural_homeostat.experiments.analysis.results.thermal_response`).

Writes the clamping files and ``choice.json`` into ``out``. Any option of the
clamping command may be given (``trials=100`` is the paper's count).
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path
from typing import Any, Sequence

from neural_homeostat.cli import parse_args, run_main
from neural_homeostat.experiments import common
from neural_homeostat.experiments.analysis import results
from neural_homeostat.experiments.clamping import ClampingConfig, clamping

CHOICE_FILE = "choice.json"


@dataclasses.dataclass
class ChoiceConfig(ClampingConfig):
    """Choice by need (TRP) or the thermal response in one number."""

    trials: int = 20
    """TRP: trials per grid cell and agent."""
    radius: float = 3.0
    """TRP: distance of the two balls from the walker, in metres."""
    n_blue: int = 1
    """TRP: blue balls in a trial (one: a choice between two balls)."""
    n_red: int = 1
    """TRP: red balls in a trial."""
    out: str = "results/choice"
    """Output folder."""


def answer(data: dict[str, Any]) -> dict[str, Any]:
    """The one number (and its context) of a clamping result."""
    if data["protocol"] == "trp":
        out = results.choice_by_need(data["trials"], tuple(data["kinds"]))
        out["question"] = "P(lacking colour eaten first | meal), clamp gap >= 1.0"
    else:
        out = results.thermal_response(results.thermal_summary(data))
        out["question"] = "late motor RMS, clamped hot / clamped cold"
    out["protocol"] = data["protocol"]
    out["agents"] = [str(a) for a in data["agents"]]
    return out


def describe(out: dict[str, Any]) -> str:
    if out["protocol"] == "trp":
        return (f"P(lacking colour first | meal) = {out['p_lacking']:.3f} "
                f"[{out['low']:.3f}, {out['high']:.3f}] over {out['meals']} meals; "
                f"P(meal) = {out['p_meal']:.3f} over {out['trials']} trials "
                "(cells with a clamp gap >= 1.0; chance 0.5)")
    return (f"motor RMS clamped hot / cold = {out['hot_over_cold']:.3f} "
            f"({out['motor_rms_hot']:.4f} at {out['clamp_hot']:+.2f}, "
            f"{out['motor_rms_cold']:.4f} at {out['clamp_cold']:+.2f})")


def main(argv: Sequence[str]) -> dict[str, Any]:
    cfg = common.check_options(parse_args(ChoiceConfig, argv))
    common.single_thread()
    out = answer(clamping(cfg, command="choice"))
    Path(cfg.out, CHOICE_FILE).write_text(json.dumps(out, indent=2) + "\n")
    print(describe(out))
    print(f"results: {cfg.out}")
    return out


if __name__ == "__main__":
    sys.exit(run_main(main))

"""The recipe's integrators: test runs on the paper's RK4 whatever the training
integrator, the carry-over options (a switch to RK4 at a fraction of the run, a share
of the batch on RK4 throughout), and a resumed run repeats an unbroken one across the
switch."""

from __future__ import annotations

import mujoco
import pandas as pd
import pytest
import torch

from neural_homeostat.training import ConfigError, train
from neural_homeostat.training import integrators, loop
from neural_homeostat.training.config import validate
from neural_homeostat.training.evaluate import make_eval_env

from neural_homeostat.runs import checkpoint as ckpt

EULER = ("env.physics.integrator=euler",)


def learned(run_dir) -> pd.DataFrame:
    """metrics.csv without the wall-clock columns."""
    return pd.read_csv(run_dir / "metrics.csv").drop(
        columns=["train/fps", "train/time_collect_s", "train/time_update_s"])


def parameters(run_dir) -> dict[str, torch.Tensor]:
    state = ckpt.load(run_dir / "checkpoints" / ckpt.LAST)
    return {f"{net}.{k}": v for net in ("actor", "critic") for k, v in state[net].items()}


def test_the_switch_puts_every_slot_on_rk4_from_the_chosen_fraction_of_the_run():
    names = [integrators.slot_integrators(k, 10, 4, "euler", rk4_from=0.7)
             for k in range(10)]
    assert names[:7] == [["euler"] * 4] * 7 and names[7:] == [["rk4"] * 4] * 3
    assert integrators.switch_iteration(366, 0.7) == 257  # >= 70 % cheap
    assert integrators.switch_iteration(10, None) is None
    assert integrators.switch_iteration(10, 0.0) == 0
    assert integrators.switch_iteration(10, 1.0) == 10


def test_a_share_of_the_slots_steps_rk4_throughout_and_all_after_the_switch():
    assert integrators.slot_integrators(0, 10, 8, "Euler", rk4_share=0.25) == (
        ["rk4"] * 2 + ["euler"] * 6)
    assert integrators.slot_integrators(9, 10, 8, "euler", rk4_from=0.5,
                                        rk4_share=0.25) == ["rk4"] * 8
    assert integrators.slot_integrators(3, 10, 8, "euler") == ["euler"] * 8


def _model_integrators(env) -> list[int]:
    base = getattr(env, "base_env", env)
    return [int(m.opt.integrator) for m in base._slot_models]


def test_test_runs_step_rk4_whatever_the_training_integrator(compose_config):
    rk4 = int(mujoco.mjtIntegrator.mjINT_RK4)
    euler = int(mujoco.mjtIntegrator.mjINT_EULER)
    env = make_eval_env(compose_config(*EULER), env_root=0)
    assert _model_integrators(env) == [rk4, rk4]
    env = make_eval_env(compose_config(*EULER, "eval.integrator=null"), env_root=0)
    assert _model_integrators(env) == [euler, euler]
    env = make_eval_env(compose_config("eval.integrator=implicitfast"), env_root=0)
    assert _model_integrators(env) == [int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST)] * 2


def test_the_loop_gives_each_slot_its_integrator_of_the_iteration(compose_config,
                                                                  tmp_path, monkeypatch):
    seen = []
    real = integrators.set_for_iteration

    def spy(collector, k, cfg):
        real(collector, k, cfg)
        seen.append((k, collector.env.base_env.slot_integrators))
    monkeypatch.setattr(loop.integrators, "set_for_iteration", spy)
    cfg = compose_config(*EULER, "iterations=3", "collector.num_envs=4",
                         "collector.rk4_from=0.5", "collector.rk4_share=0.5")
    train(cfg, tmp_path / "run")
    assert seen == [(0, ["rk4", "rk4", "euler", "euler"]),
                    (1, ["rk4", "rk4", "euler", "euler"]),
                    (2, ["rk4"] * 4)]


def test_a_resumed_run_repeats_an_unbroken_one_across_the_switch(
        compose_config, tmp_path, straight_and_resumed):
    # Stopped at the switch iteration: ceil(0.5 x 3) = 2.
    straight_dir, resumed_dir = straight_and_resumed(
        *EULER, "iterations=3", "collector.rk4_from=0.5", "collector.rk4_share=0.5",
        "env.nutrient_decay=0.03", at=2)
    a, b = parameters(straight_dir), parameters(resumed_dir)
    assert all(torch.equal(a[k], b[k]) for k in a)
    straight = learned(straight_dir)
    pd.testing.assert_frame_equal(straight, learned(resumed_dir))
    # And the options change the run: all-euler training differs from iteration 1 on.
    train(compose_config(*EULER, "iterations=3", "env.nutrient_decay=0.03"),
          tmp_path / "euler")
    euler = learned(tmp_path / "euler")
    assert straight["train/reward_mean"].iloc[0] != euler["train/reward_mean"].iloc[0]


@pytest.mark.parametrize("overrides, message", [
    (("collector.rk4_from=1.5",), "collector.rk4_from must lie in [0, 1]"),
    (("collector.rk4_share=-0.1",), "collector.rk4_share must lie in [0, 1]"),
    (("collector.rk4_share=0.5", "collector.backend=torchrl"), "collector.backend=fast"),
    (("collector.rk4_from=0.5", "env.backend=composer", "collector.backend=torchrl"),
     "env.backend=batched"),
])
def test_carry_over_options_the_run_cannot_use_are_refused(compose_config, overrides,
                                                           message):
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace(".", r"\.")):
        validate(compose_config(*overrides))

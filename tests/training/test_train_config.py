"""The Hydra config tree: its values match the code's, and bad values fail by name."""

from __future__ import annotations

import dataclasses

import pytest
import torch
import yaml
from hydra.core.config_store import ConfigStore
from hydra.errors import HydraException
from omegaconf import OmegaConf, open_dict

from neural_homeostat.composer.tasks.config import (ForagingConfig, ThermalConfig,
                                                    TRP3Config, TRPConfig)
from neural_homeostat.homeostasis.nutrients import NutrientModel
from neural_homeostat import task_names
from neural_homeostat.homeostasis.rewards import PAPER_REWARDS, RewardConfig
from neural_homeostat.training.config import (ConfigError, register_configs,
                                              reward_config, reward_schema, task_config,
                                              validate)
from neural_homeostat.training.factories import env_maker


@pytest.mark.parametrize("task, config_cls", [("trp", TRPConfig),
                                              ("trp3", TRP3Config),
                                              ("thermal", ThermalConfig)])
def test_the_env_option_is_the_task_config_with_its_defaults(compose_config, task,
                                                             config_cls):
    cfg = compose_config(f"env={task}")
    config = task_config(cfg.env)
    assert type(config) is config_cls
    assert dataclasses.asdict(config) == dataclasses.asdict(config_cls())


def _options(group: str) -> set[str]:
    return {name.removesuffix(".yaml") for name in ConfigStore.instance().list(group)}


def test_every_registered_task_is_an_env_option_and_no_yaml_restates_one(conf_dir):
    register_configs()
    assert _options("env") == set(task_names())
    assert not (conf_dir / "env").exists()


@pytest.mark.parametrize("name", sorted(PAPER_REWARDS))
def test_the_reward_option_is_the_paper_reward(compose_config, name):
    cfg = compose_config(f"reward={name}")
    assert reward_config(cfg.reward) == PAPER_REWARDS[name]


def test_the_reward_schema_declares_exactly_the_reward_configs_fields():
    from neural_homeostat.training.config import RewardName, RewardSchema
    schema = {f.name: f.type for f in dataclasses.fields(RewardSchema)}
    assert list(schema) == [f.name for f in dataclasses.fields(RewardConfig)]
    assert schema["name"] is RewardName and schema["beta1"] is float
    assert {str(n) for n in RewardName} == set(PAPER_REWARDS)
    for preset in PAPER_REWARDS.values():  # a schema node and back, every field
        node = OmegaConf.structured(reward_schema(preset))
        assert reward_config(node) == preset


def test_the_env_backend_choices_are_the_factorys_backends():
    from neural_homeostat.envs.factory import BACKENDS
    from neural_homeostat.training.config import EnvBackend
    assert tuple(str(b) for b in EnvBackend) == BACKENDS


def test_unknown_keys_walks_sections_but_not_missing_null_or_interpolated_ones():
    from neural_homeostat.training.config import CheckpointConfig, unknown_keys
    section = OmegaConf.structured(CheckpointConfig)
    with open_dict(section):
        section.extra = 1
    # An untyped root declares nothing; its typed section is walked once: not again
    # through the interpolation, and the missing and null sections are not read.
    cfg = OmegaConf.create({"s": section, "m": "???", "n": None, "i": "${s}"})
    assert unknown_keys(cfg) == ["s.extra"]


def test_every_paper_reward_is_a_reward_option_and_no_other(conf_dir):
    register_configs()
    assert _options("reward") == set(PAPER_REWARDS)
    assert not (conf_dir / "reward").exists()


def test_conf_only_picks_options_and_states_the_experiments(conf_dir):
    top = yaml.safe_load((conf_dir / "config.yaml").read_text())
    assert set(top) == {"defaults", "hydra"}
    assert {p.name for p in conf_dir.iterdir()} == {"config.yaml", "experiment",
                                                   "hydra", "per_reward"}


def test_each_per_reward_file_names_an_experiment_and_a_reward(conf_dir):
    experiments = {p.stem for p in (conf_dir / "experiment").glob("*.yaml")}
    files = sorted((conf_dir / "per_reward").iterdir())
    assert files
    for path in files:
        experiment, _, reward = path.stem.rpartition("_")
        assert path.suffix == ".yaml" and experiment in experiments, path.name
        assert reward in PAPER_REWARDS, path.name


@pytest.mark.parametrize("reward, gamma", [("shaped", 0.99), ("homeo", 0.999),
                                           ("biased", 0.999), ("cartpole", 0.999)])
def test_the_fast_recipe_takes_its_horizon_from_the_reward(compose_config, reward,
                                                           gamma):
    a = compose_config(f"reward={reward}", experiment="fast").agent
    assert a.gamma == gamma
    assert (a.epochs, a.minibatch_size, a.lr_schedule, a.desired_kl) == (
        10, 512, "adaptive", 0.01)


def test_a_command_line_value_wins_over_the_per_reward_one(compose_config):
    assert compose_config("reward=shaped", "agent.gamma=0.995",
                          experiment="fast").agent.gamma == 0.995


def test_the_first_fast_recipe_is_kept_as_it_was(compose_config):
    a = compose_config("reward=shaped", experiment="fast_v1").agent
    assert (a.epochs, a.minibatch_size, a.gamma, a.lr_schedule, a.lr_final) == (
        4, 2048, 0.995, "linear", 3e-5)


def test_each_goal_parameter_has_one_default_the_config_reads(compose_config):
    cfg = compose_config("env=thermal")
    assert cfg.env.nutrient_decay == NutrientModel.decay == 0.00015
    assert compose_config().env.eat_radius == ForagingConfig.eat_radius == 1.0
    assert cfg.reward.beta1 == RewardConfig.beta1 == PAPER_REWARDS["shaped"].beta1


def test_death_semantics_follow_the_spec(compose_config):
    terminal = {name for name in PAPER_REWARDS
                if compose_config(f"reward={name}").reward.death_is_terminal}
    assert terminal == {"cartpole", "food"}


def test_the_paper_experiment_is_the_spec_protocol(compose_config):
    cfg = compose_config(experiment="paper")
    assert cfg.iterations == 500
    assert cfg.collector.frames_per_batch == 300_000
    assert cfg.collector.num_envs == 10
    assert cfg.agent.minibatch_size == 50_000
    assert cfg.agent.epochs == 30
    assert (cfg.eval.interval, cfg.eval.episodes, cfg.eval.max_steps) == (10, 10, 60_000)
    validate(cfg)


def test_the_default_experiment_is_the_paper(compose_config):
    default = compose_config(experiment=None)
    assert OmegaConf.to_container(default) == OmegaConf.to_container(
        compose_config(experiment="paper"))


def test_the_agent_option_states_spec_5(compose_config):
    a = compose_config().agent
    assert list(a.hidden) == [256, 64] and a.activation == "tanh"
    assert (a.gamma, a.lmbda, a.clip_epsilon) == (0.99, 0.95, 0.3)
    assert (a.critic_coeff, a.clip_value, a.entropy_coeff, a.kl_coeff) == (
        0.5, 10.0, 0.001, 0.001)
    assert (a.lr, a.lr_final, a.adam_eps, a.max_grad_norm) == (3e-4, 1e-5, 1e-5, 0.5)


@pytest.mark.parametrize("experiment", ["paper", "cpu", "fast", "fast_v1", "gpu", "quick",
                                        "tiny"])
def test_every_experiment_passes_validation(compose_config, experiment):
    validate(compose_config(experiment=experiment))


@pytest.mark.parametrize("override, named", [
    ("env.n_blu=3", "env.n_blu"),               # misspelt key
    ("env.n_blue=many", "env.n_blue"),          # wrong type
    ("agent.epochs=1.5", "agent.epochs"),
    ("collector.workerz=2", "collector.workerz"),
    ("reward.name=hunger", "reward.name"),      # not a reward term
    ("device=gpu", "device"),
    ("env.backend=gym", "env.backend"),
    ("reward=hunger", "reward/hunger"),         # not a file of the reward group
    ("agent.activation=sigmoid", "agent.activation"),  # not an activation we offer
    ("agent.loss_critic_type=l3", "agent.loss_critic_type"),
])
def test_a_bad_value_fails_at_compose_time_naming_it(compose_config, override, named):
    with pytest.raises(HydraException) as err:
        compose_config(override)
    text = str(err.value) + str(err.value.__cause__ or "")
    assert named in text


@pytest.mark.parametrize("overrides, named", [
    (["agent.minibatch_size=100"], "agent.minibatch_size"),
    (["agent.grad_chunk=-1"], "agent.grad_chunk"),
    (["collector.frames_per_batch=255"], "collector.frames_per_batch"),
    (["collector.workers=3", "collector.backend=torchrl"], "collector.workers"),
    (["collector.workers=2"], "collector.backend=torchrl"),
    (["env.backend=composer"], "collector.backend=torchrl"),
    (["iterations=0"], "iterations"),
    (["agent.gamma=1.5"], "agent.gamma"),
    (["env.n_blue=-1"], "n_blue"),
    (["+foo=1"], "foo"),                        # appended keys nothing would read
    (["+agent.bar=2", "+env.baz=3"], "agent.bar, env.baz"),
])
def test_a_value_the_run_cannot_use_fails_validation_naming_it(compose_config, overrides,
                                                               named):
    with pytest.raises(ConfigError, match=named.replace(".", r"\.")):
        validate(compose_config(*overrides))


def test_env_fields_from_the_command_line_reach_the_env_as_a_typed_config(
        compose_config):
    cfg = compose_config("env.n_blue=14", "env.sensor_bins=10", "env.physics.substeps=4",
                         "env.seed=3")
    env = env_maker(cfg)(1, 0, None)
    config = env.base_env.task.config
    assert isinstance(config, TRPConfig)
    assert (config.n_blue, config.sensor_bins, config.physics.substeps) == (14, 10, 4)
    assert env.observation_spec["observation"].shape[-1] == 27 + 2 * 10 + 2
    env.close()


def test_the_composed_config_survives_cloudpickle_as_slurm_jobs_receive_it(tmp_path):
    # submitit sends the config to each job with cloudpickle; the env schemas must be
    # found by reference, or the job's copy of the class is not the one the run knows.
    # (In one process cloudpickle hands back the original class, so load elsewhere.)
    import subprocess
    import sys

    import cloudpickle

    from neural_homeostat.diagnostics.timing import compose_config
    blob = tmp_path / "cfg.pkl"
    blob.write_bytes(cloudpickle.dumps(compose_config("experiment=tiny", "env=thermal")))
    code = ("import pickle, sys; from neural_homeostat.training import task_config; "
            "cfg = pickle.loads(open(sys.argv[1], 'rb').read()); "
            "print(task_config(cfg.env).name)")
    done = subprocess.run([sys.executable, "-c", code, str(blob)], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-1500:]
    assert done.stdout.strip() == "thermal"


def test_every_declared_activation_and_critic_loss_builds_its_agent(compose_config):
    from neural_homeostat.training.factories import make_loss, make_models
    for activation, critic_loss in [("relu", "l1"), ("silu", "smooth_l1"),
                                    ("elu", "l2")]:
        agent = compose_config(f"agent.activation={activation}",
                               f"agent.loss_critic_type={critic_loss}").agent
        actor, critic = make_models(agent, 10, 8, torch.device("cpu"))
        assert any(type(m).__name__.lower() == activation for m in actor.modules())
        assert make_loss(agent, actor, critic).loss_critic_type == critic_loss


def test_the_loss_refuses_an_unknown_critic_loss_when_built_not_at_its_first_update():
    from neural_homeostat.agents import ClipKLPPOLoss, make_actor, make_critic
    with pytest.raises(ValueError, match="l3"):
        ClipKLPPOLoss(make_actor(10, 8), make_critic(10), loss_critic_type="l3")

import pytest
from hydra import compose, initialize_config_module

from sea_torchrl.config import EnvConfig, RunConfig, to_config
from sea_torchrl.config_errors import ConfigError


def _compose(*overrides, name="config"):
    with initialize_config_module("sea_torchrl.recipes", version_base="1.3"):
        return compose(config_name=name, overrides=list(overrides))


def test_default_recipe_composes_to_checked_objects():
    cfg = to_config(_compose())
    assert isinstance(cfg, RunConfig) and isinstance(cfg.env, EnvConfig)
    assert cfg.env.camera.hfov_deg == 79.0 and cfg.env.max_steps == 500


@pytest.mark.parametrize(
    ("override", "line"),
    [
        ("env.num_envs=0", "env.num_envs: got 0; allowed: an int >= 1"),
        ("env.split=holdout", "env.split: got 'holdout'; allowed: one of ('train', 'val', 'test')"),
        ("device=tpu", "device: got 'tpu'; allowed: 'cpu' or 'cuda[:K]'"),
        ("env.camera.hfov_deg=200", "env.camera.hfov_deg: got 200.0; allowed: in (0, 180) degrees"),
        ("env.turn_angle_deg=0", "env.turn_angle_deg: got 0.0; allowed: in (0, 180)"),
        ("backend=numba", "backend: got 'numba'; allowed: one of ('auto', 'torch', 'kernel')"),
        (
            "completion.checkpoint=nets.ckpt",
            "completion.checkpoint: got 'nets.ckpt'; allowed: '' (the shipped default) or a path ending in "
            ".pt",
        ),
    ],
)
def test_bad_values_name_the_key_and_the_value(override, line):
    with pytest.raises(ConfigError) as err:
        to_config(_compose(override))
    assert str(err.value) == line and err.value.key == override.split("=")[0]


def test_the_cpu_kernels_are_refused_on_cuda_before_work():
    with pytest.raises(ValueError, match="backend 'kernel' runs on a CPU only; got device 'cuda'"):
        to_config(_compose("device=cuda", "backend=kernel"))
    assert to_config(_compose("device=cuda")).backend == "auto"  # auto runs the torch ops there


def test_completion_is_off_by_default_and_takes_a_checkpoint():
    cfg = to_config(_compose())
    assert cfg.completion.enabled is False and cfg.completion.checkpoint == ""
    cfg = to_config(_compose("completion.enabled=true", "completion.checkpoint=runs/c.pt"))
    assert cfg.completion.enabled is True and cfg.completion.checkpoint == "runs/c.pt"


def test_wrong_type_is_refused_by_the_schema():
    from hydra.errors import ConfigCompositionException

    with pytest.raises(ConfigCompositionException):
        _compose("env.num_envs=many")


@pytest.mark.parametrize("name", ["viz", "bench"])
def test_every_entry_point_recipe_composes(name):
    import importlib

    importlib.import_module(f"sea_torchrl.{name}")  # registers the entry point's schema
    cfg = to_config(_compose(name=name))
    assert isinstance(cfg, RunConfig)

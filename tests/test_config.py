import pytest
from hydra import compose, initialize_config_module

from sea_torchrl.config import EnvConfig, RunConfig, to_config


def _compose(*overrides, name="config"):
    with initialize_config_module("sea_torchrl.recipes", version_base="1.3"):
        return compose(config_name=name, overrides=list(overrides))


def test_default_recipe_composes_to_checked_objects():
    cfg = to_config(_compose())
    assert isinstance(cfg, RunConfig) and isinstance(cfg.env, EnvConfig)
    assert cfg.env.camera.hfov_deg == 79.0 and cfg.env.max_steps == 500


@pytest.mark.parametrize(
    ("override", "where", "what"),
    [
        ("env.num_envs=0", "'env'", "num_envs"),
        ("env.split=holdout", "'env'", "split"),
        ("device=tpu", "'root'", "device"),
        ("env.camera.hfov_deg=200", "'env.camera'", "hfov_deg"),
        ("env.turn_angle_deg=0", "'env'", "turn_angle_deg"),
        ("backend=numba", "'root'", "backend"),
        ("completion.checkpoint=nets.ckpt", "'completion'", "checkpoint"),
    ],
)
def test_bad_values_name_the_key_and_the_value(override, where, what):
    with pytest.raises(ValueError) as err:
        to_config(_compose(override))
    message = str(err.value)
    assert where in message and what in message and override.split("=")[1] in message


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

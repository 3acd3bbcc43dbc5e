"""``--set KEY=VALUE`` and config files: values coerced to each key's type, or refused by
name with the type in words."""

import pytest

from rovernav.agents.common.config import ConfigError, config_from_dict
from rovernav.agents.dqn import DQNConfig


@pytest.mark.parametrize(
    ("values", "expected"),
    [
        ({"total_steps": "1e3"}, {"total_steps": 1000}),
        ({"total_steps": "2.5e5", "batch_size": "64"}, {"total_steps": 250_000, "batch_size": 64}),
        ({"total_steps": "200_000"}, {"total_steps": 200_000}),
        ({"total_steps": 3000.0}, {"total_steps": 3000}),  # a JSON number written 3000.0
        ({"hidden": "64,1e2"}, {"hidden": (64, 100)}),
        ({"lr": "3e-4", "double_dqn": "yes"}, {"lr": 3e-4, "double_dqn": True}),
        ({"compute_dtype": "bfloat16"}, {"compute_dtype": "bfloat16"}),
    ],
)
def test_values_are_coerced_to_the_keys_types(values, expected):
    cfg = config_from_dict(DQNConfig, values)
    for k, v in expected.items():
        got = getattr(cfg, k)
        assert got == v and type(got) is type(v), (k, got)


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"total_steps": "1234.5"}, "config key 'total_steps': cannot use '1234.5' as int"),
        ({"total_steps": 2.5}, "cannot use 2.5 as int"),
        ({"total_steps": "inf"}, "cannot use 'inf' as int"),
        ({"total_steps": "lots"}, "cannot use 'lots' as int"),
        ({"lr": "fast"}, "cannot use 'fast' as float"),
        ({"hidden": "64,wide"}, "cannot use '64,wide' as tuple of int"),
        ({"double_dqn": "maybe"}, "cannot use 'maybe' as bool"),
        ({"variant": "ppo"}, "cannot use 'ppo' as one of 'dqn', 'shape', 'her'"),
    ],
)
def test_a_value_of_the_wrong_kind_is_refused_by_name(values, message):
    with pytest.raises(ConfigError) as e:
        config_from_dict(DQNConfig, values)
    assert str(e.value).endswith(message), str(e.value)
    assert "<class" not in str(e.value) and "typing." not in str(e.value)

"""``import rovernav``, ``rovernav --help``, ``rovernav list``, usage errors and unknown
names need no JAX, and the CPU devices are still asked for before JAX starts
(``rovernav._devices``)."""

import os
import subprocess
import sys
import textwrap

import pytest

from rovernav import _devices


def _python(code: str, **env) -> subprocess.CompletedProcess:
    base = {k: v for k, v in os.environ.items() if k != _devices.JAX_VARIABLE}
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)],
        capture_output=True,
        text=True,
        env={**base, **env},
        timeout=120,
    )


def test_import_help_list_and_usage_errors_load_no_jax_and_devices_follow():
    r = _python(
        """
        import contextlib, io, sys
        import gymnasium as gym
        import rovernav
        from rovernav.cli import main

        assert "rovernav/Mars-10x10-v0" in gym.registry
        out = io.StringIO()
        try:
            with contextlib.redirect_stdout(out):
                main(["train", "--help"])
        except SystemExit as e:
            assert e.code in (0, None), e.code
        assert "--resume" in out.getvalue()
        with contextlib.redirect_stderr(io.StringIO()) as err:
            assert main(["train"]) == 2  # no ENV, no AGENT
        assert err.getvalue().startswith("rovernav: error:"), err.getvalue()
        # Unknown names and a study's bad counts are refused before JAX, each in one line.
        for argv, said in [
            (["train", "rovernav/Nope-v0", "dqn"], "unknown env id 'rovernav/Nope-v0' (known: "),
            (["train", "rovernav/Mars-10x10-v0", "dqnn"], "unknown agent 'dqnn' (known: dqn, "),
            (["eval", "--env", "rovernav/Mars-10x10-v0", "--controller", "a*"],
             "unknown controller 'a*' (known: random, astar, "),
            (["compare", "runs/none", "--controller", "pid"], "unknown controller 'pid'"),
            (["reproduce", "gdh"], "unknown study 'gdh' (known: gdh-dqn, position-control)"),
            (["reproduce", "gdh-dqn", "--seeds", "0"], "--seeds must be >= 1, got 0"),
            (["reproduce", "gdh-dqn", "--jobs", "0"], "--jobs must be >= 1, got 0"),
        ]:
            with contextlib.redirect_stderr(io.StringIO()) as err:
                assert main(argv) == 2, argv
            lines = err.getvalue().splitlines()
            assert len(lines) == 1 and lines[0].startswith("rovernav: error: " + said), lines
        with contextlib.redirect_stdout(io.StringIO()) as listed:
            assert main(["list", "--json"]) == 0
        print(sorted(m for m in sys.modules if m.split(".")[0] in ("jax", "jaxlib")))
        # What `list` named without JAX is what the registries hold once built.
        import json
        from rovernav.agents import AGENTS
        from rovernav.controllers import CONTROLLERS, make_controller
        listed = json.loads(listed.getvalue())
        assert listed["agents"] == list(AGENTS), listed["agents"]
        assert listed["controllers"] == list(CONTROLLERS)
        assert listed["envs"] == [k for k in gym.registry if k.startswith("rovernav/")]
        # JAX, imported now, makes the devices asked for; an id still makes its env.
        import jax
        print(jax.device_count())
        env = gym.make("rovernav/Mars-10x10-v0")
        obs, _ = env.reset(seed=3)
        print(sorted(obs))
        from rovernav.controllers import astar_policy
        made = make_controller("astar", env.unwrapped.env, env.unwrapped.params)
        assert type(made) is type(astar_policy(env.unwrapped.env, env.unwrapped.params))
        """,
        ROVERNAV_CPU_DEVICES="3",
        JAX_PLATFORMS="cpu",
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines() == ["[]", "3", "['achieved_goal', 'desired_goal', 'observation']"]


@pytest.mark.parametrize(
    ("ours", "jaxs", "expected"),
    [
        ("3", None, "3"),  # ours, before JAX is imported: JAX's variable
        (None, "5", "5"),  # a count the user (or the parent process) gave JAX stays
        ("1", "5", "1"),  # ROVERNAV_CPU_DEVICES, where given, decides
        (None, None, str(_devices.usable_cpus())),
    ],
)
def test_devices_go_to_jaxs_variable_before_jax_is_imported(monkeypatch, ours, jaxs, expected):
    # As in a process that has not imported JAX (it returns before any import of it).
    monkeypatch.delitem(sys.modules, "jax", raising=False)
    for name, value in (("ROVERNAV_CPU_DEVICES", ours), (_devices.JAX_VARIABLE, jaxs)):
        if value is None:
            monkeypatch.delenv(name, raising=False)
        else:
            monkeypatch.setenv(name, value)
    _devices.configure_cpu_devices()
    assert os.environ[_devices.JAX_VARIABLE] == expected
    assert "jax" not in sys.modules


def test_every_lazy_controller_name_is_its_object_after_every_module_is_imported():
    import importlib
    import pkgutil

    import rovernav.controllers as controllers

    for m in pkgutil.iter_modules(controllers.__path__):
        importlib.import_module(f"rovernav.controllers.{m.name}")
    for name in controllers.__all__:
        value = getattr(controllers, name)
        assert callable(value) or isinstance(value, dict), (name, value)
        assert not isinstance(value, type(controllers)), (name, value)  # not a module

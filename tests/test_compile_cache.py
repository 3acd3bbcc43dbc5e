"""The command line's persistent compilation cache (``rovernav._compile.use_compilation_cache``):
where it goes, how it is turned off, that a second command loads what the first compiled."""

import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import pytest
from jax.experimental.compilation_cache import compilation_cache

from rovernav._compile import CACHE_ENV, CACHE_MAX_BYTES, use_compilation_cache

JAX_KEYS = ("jax_compilation_cache_dir", "jax_compilation_cache_max_size")
ENV_KEYS = ("JAX_COMPILATION_CACHE_DIR", "JAX_COMPILATION_CACHE_MAX_SIZE", CACHE_ENV)


@pytest.fixture
def no_cache(monkeypatch):
    """No cache set for JAX, as for a user who has not chosen one; the suite's own cache
    (conftest) and its environment variables are back afterwards."""
    before = {k: getattr(jax.config, k) for k in JAX_KEYS}
    for k in ENV_KEYS:
        monkeypatch.delenv(k, raising=False)
    jax.config.update("jax_compilation_cache_dir", None)
    jax.config.update("jax_compilation_cache_max_size", -1)
    try:
        yield monkeypatch
    finally:
        for k, v in before.items():
            jax.config.update(k, v)
        compilation_cache.reset_cache()


def test_default_folder_is_under_the_users_cache_and_capped(no_cache, tmp_path):
    no_cache.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    folder = tmp_path / "xdg" / "rovernav" / "xla"
    assert use_compilation_cache() == str(folder) and folder.is_dir()
    assert jax.config.jax_compilation_cache_dir == str(folder)
    assert jax.config.jax_compilation_cache_max_size == CACHE_MAX_BYTES == 2 * 2**30
    # Worker processes (--jobs, Ray) inherit it.
    assert os.environ["JAX_COMPILATION_CACHE_DIR"] == str(folder)
    assert os.environ["JAX_COMPILATION_CACHE_MAX_SIZE"] == str(2 * 2**30)
    assert not [p for p in folder.iterdir() if p.name.startswith(".probe-")]


@pytest.mark.parametrize("value", ["off", "OFF", "0", "", "no"])
def test_turned_off(no_cache, tmp_path, value):
    no_cache.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    no_cache.setenv(CACHE_ENV, value)
    assert use_compilation_cache() is None
    assert jax.config.jax_compilation_cache_dir is None
    assert "JAX_COMPILATION_CACHE_DIR" not in os.environ and not (tmp_path / "xdg").exists()


def test_a_folder_of_ones_own_and_one_that_cannot_be_made(no_cache, tmp_path):
    no_cache.chdir(tmp_path)
    no_cache.setenv(CACHE_ENV, "mine")  # relative: made absolute, as JAX needs it later
    assert use_compilation_cache() == str(tmp_path / "mine")
    jax.config.update("jax_compilation_cache_dir", None)
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    no_cache.setenv(CACHE_ENV, str(blocker / "xla"))
    assert use_compilation_cache() is None  # silently off: a speed-up, not a need
    assert jax.config.jax_compilation_cache_dir is None


def test_jaxs_own_setting_is_kept(no_cache, tmp_path):
    jax.config.update("jax_compilation_cache_dir", str(tmp_path / "theirs"))
    no_cache.setenv(CACHE_ENV, str(tmp_path / "ours"))
    assert use_compilation_cache() == str(tmp_path / "theirs")
    assert jax.config.jax_compilation_cache_max_size == -1 and not (tmp_path / "ours").exists()


def test_a_second_command_loads_the_first_ones_programs(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ENV_KEYS}
    env.update(JAX_PLATFORMS="cpu", **{CACHE_ENV: str(tmp_path / "cache")})
    # Every program is kept, however fast it compiled (conftest's setting, made explicit:
    # JAX's default 1 s would make the test depend on this machine's speed).
    env["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"
    args = ["eval", "--env", "rovernav/Mars-10x10-v0", "--controller", "random"]
    cmd = [sys.executable, "-m", "rovernav.cli", *args, "--episodes", "8", "--json"]

    def entries():
        return sorted(p.name for p in Path(tmp_path / "cache").glob("*-cache"))

    first = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert first.returncode == 0, first.stderr
    written = entries()
    assert any(name.startswith("jit__rollout-") for name in written), written
    second = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert second.returncode == 0, second.stderr
    assert entries() == written  # all loaded, nothing compiled anew
    assert json.loads(second.stdout) == json.loads(first.stdout)

"""Custom reward functions (``rovernav train --reward FILE.py:FUNCTION``): the wrapper's
values worked out by hand, what it leaves alone, that an agent learns from it, and the
CLI's checks of a spec, a function and a resume."""

import json
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rovernav.envs.mars import MarsEnv
from rovernav.envs.wrappers import CustomReward
from tests.agents.test_dqn_learning import _greedy, _train, small_mars_task
from tests.conftest import run_main
from tests.envs.test_mars import DOWN, RIGHT, hand_map
from tests.test_cli import ENV, TINY

CLOSER = """
import jax.numpy as jnp


def closer(s):
    before = jnp.abs(s.state.pos - s.state.goal).sum()
    after = jnp.abs(s.next_state.pos - s.next_state.goal).sum()
    return s.reward - 0.1 * (after - before)


def same(s):
    return s.reward


def vector(s):
    return jnp.stack([s.reward, s.reward, s.reward])


def boom(s):
    return s.no_such_field


NOT_A_FUNCTION = 3
"""


_USER = {}
exec(CLOSER, _USER)  # the functions of the user's file, for the wrapper-level tests
closer = _USER["closer"]


def test_reward_of_hand_made_steps():
    env = MarsEnv(5, 5)
    wrapped = CustomReward(env, closer)
    p = env.default_params
    s = env.state_from_map(hand_map(), (0, 1), (2, 1))
    # One step down: the env's -1, one cell closer (2 -> 1): -1 + 0.1 = -0.9.
    _, s1, r1, t1, _, i1 = wrapped.step(None, s, DOWN, p)
    assert float(r1) == pytest.approx(-0.9) and not bool(t1)
    assert float(i1["reward_terms"]["env"]) == -1.0
    assert float(i1["reward_terms"]["custom"]) == pytest.approx(-0.9)
    # Onto the goal: the env's 0, one cell closer: 0.1, terminated with success.
    _, _, r2, t2, _, i2 = wrapped.step(None, s1, DOWN, p)
    assert float(r2) == pytest.approx(0.1) and bool(t2) and bool(i2["is_success"])
    # Into the obstacle at (0, 2): the env's -50, no move: -50.
    _, _, r3, t3, _, i3 = wrapped.step(None, s, RIGHT, p)
    assert float(r3) == -50.0 and bool(t3) and bool(i3["is_collision"])
    assert r1.dtype == jnp.float32


def test_only_the_reward_changes():
    """256 random scenes, three random steps each (a step after an episode's end still
    computes): observations, states, terminations and info equal the bare env's; the
    reward is the function of the bare env's step, recomputed in numpy."""
    env = MarsEnv(6, 6)
    p = env.make_params(density=0.2, min_goal_dist=3)
    custom = CustomReward(env, closer)
    n = 256
    _, s = jax.jit(jax.vmap(env.reset, (0, None)))(jax.random.split(jax.random.PRNGKey(1), n), p)
    step = jax.jit(jax.vmap(lambda e, s, a: e.step(None, s, a, p), (None, 0, 0)), static_argnums=0)
    ended = np.zeros(n, bool)
    for k in range(3):
        a = jax.random.randint(jax.random.PRNGKey(10 + k), (n,), 0, 4)
        b, c = step(env, s, a), step(custom, s, a)
        assert set(c[5]["reward_terms"]) == {"sparse", "custom", "env"}
        np.testing.assert_array_equal(c[5]["reward_terms"]["env"], b[2])
        np.testing.assert_array_equal(c[5]["reward_terms"]["custom"], c[2])
        for x, y in zip(
            jax.tree.leaves((b[:2], b[3:5], {**b[5], "reward_terms": None})),
            jax.tree.leaves((c[:2], c[3:5], {**c[5], "reward_terms": None})),
            strict=True,
        ):
            np.testing.assert_array_equal(x, y)
        before = np.abs(np.asarray(s.pos) - np.asarray(s.goal)).sum(-1)
        after = np.abs(np.asarray(b[1].pos) - np.asarray(s.goal)).sum(-1)
        assert set(np.unique(after - before)) <= {-1, 0, 1}
        np.testing.assert_allclose(c[2], np.asarray(b[2]) - 0.1 * (after - before), rtol=1e-6)
        ended |= np.asarray(b[3])
        s = b[1]
    assert ended.any() and not ended.all()  # collisions and goals among the steps


@pytest.mark.parametrize(
    "fn, needle",
    [
        (
            lambda s: jnp.stack([s.reward, s.reward]),
            "one number per step, got an array of shape (2,)",
        ),
        (lambda s: s.no_such_field, "failed on a step (AttributeError"),
        (lambda s: (s.reward, s.reward), "must return one number"),
        (lambda s: jnp.zeros((), jnp.complex64), "must return a number, got complex64"),
    ],
)
def test_check_names_what_is_wrong(fn, needle):
    env = MarsEnv(5, 5)
    with pytest.raises(ValueError) as e:
        CustomReward(env, fn, "mine").check(env.default_params)
    assert needle in str(e.value) and str(e.value).startswith("mine: ")
    assert "\n" not in str(e.value)


def test_dqn_learns_a_cluttered_field_with_a_shaping_reward():
    """Plain DQN on a cluttered 6x6 field with a user's potential-based shaping (the
    distance to the goal) finds the goal in most episodes; with the env's sparse reward
    it does in a minority (measured on one seed, 40k steps: 95.7 % against 28.3 %; the
    sparse run is left out here to keep the suite short)."""
    env, params, cfg = small_mars_task("dqn", 0.15)

    def shaped(s):
        d0 = jnp.abs(s.state.pos - s.state.goal).sum()
        d1 = jnp.abs(s.next_state.pos - s.next_state.goal).sum()
        return s.reward + 0.98 * (-d1) - (-d0)

    agent, ts = _train(cfg, CustomReward(env, shaped), params, seeds=1)
    result = _greedy(agent, env, params, ts)
    assert result["success_rate"] > 0.75, result


# --- the CLI -------------------------------------------------------------------------


def one_line(capsys, *args):
    code, _, err = run_main(capsys, *args)
    return code, err.strip().splitlines()


@pytest.fixture
def reward_file(tmp_path):
    path = tmp_path / "my_reward.py"
    path.write_text(CLOSER)
    return path


def train_args(out, spec, agent="dqn", env=ENV):
    return [
        "train",
        env,
        agent,
        "--out",
        out,
        "--reward",
        spec,
        "--quiet",
        "--episodes",
        "8",
    ] + TINY


@pytest.mark.parametrize(
    "spec, needle",
    [
        ("{f}:vector", "one number per step, got an array of shape (3,)"),
        ("{f}:boom", "failed on a step (AttributeError"),
        ("{f}:NOT_A_FUNCTION", "NOT_A_FUNCTION is not callable (int)"),
        ("{f}:missing", "has no missing"),
        ("{d}/nowhere.py:closer", "no such file"),
        ("{f}", "expected FILE.py:FUNCTION or module:FUNCTION"),
        ("no_such_module_here:fn", "cannot import no_such_module_here (ModuleNotFoundError"),
        ("{d}/broken.py:closer", "does not load (SyntaxError"),
    ],
)
def test_bad_reward_specs_are_one_line_and_write_nothing(
    capsys, tmp_path, reward_file, spec, needle
):
    (tmp_path / "broken.py").write_text("def closer(s)\n    return 0\n")
    out = tmp_path / "run"
    code, err = one_line(capsys, *train_args(out, spec.format(f=reward_file, d=tmp_path)))
    assert code == 2 and len(err) == 1, err
    assert needle in err[0], err
    assert not out.exists()


@pytest.mark.parametrize(
    "agent, env, needle",
    [
        ("dqn-her", ENV, "dqn-her recomputes the env's own goal reward"),
        ("gdh-dqn", "rovernav/Mars-10x10-MultiGoal-v0", "gdh-dqn recomputes the env's own rewards"),
    ],
)
def test_relabelling_agents_refuse_a_custom_reward(
    capsys, tmp_path, reward_file, agent, env, needle
):
    out = tmp_path / "run"
    code, err = one_line(capsys, *train_args(out, f"{reward_file}:same", agent, env))
    assert code == 2 and len(err) == 1 and needle in err[0], err
    assert not out.exists()


def _arrays(path):
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


@pytest.fixture(scope="module")
def custom_run(tmp_path_factory):
    """A finished dqn run with the identity reward function (the env's reward, through
    the wrapper), its file given by a relative path."""
    base = tmp_path_factory.mktemp("custom")
    (base / "my_reward.py").write_text(CLOSER)
    here = os.getcwd()
    os.chdir(base)
    try:
        from rovernav.cli import main

        code = main([str(a) for a in train_args("run", "my_reward.py:same")])
    finally:
        os.chdir(here)
    assert code == 0
    return base


def test_identity_reward_trains_the_same_params_as_none(capsys, custom_run, tmp_path):
    plain = tmp_path / "plain"
    args = ["--quiet", "--episodes", "8", *TINY]
    assert run_main(capsys, "train", ENV, "dqn", "--out", plain, *args)[0] == 0
    a, b = _arrays(plain / "checkpoint.npz"), _arrays(custom_run / "run" / "checkpoint.npz")
    assert a.keys() == b.keys() and len(a) > 5
    for k in a.keys() - {"__meta__"}:  # the metadata holds the wall-clock time
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_run_keeps_the_reward_function(custom_run):
    saved = json.loads((custom_run / "run" / "config.json").read_text())
    assert saved["reward"] == f"{(custom_run / 'my_reward.py').resolve()}:same"
    import hashlib

    assert (
        saved["reward_sha256"]
        == hashlib.sha256((custom_run / "my_reward.py").read_bytes()).hexdigest()
    )
    assert (custom_run / "run" / "reward.py").read_text() == CLOSER


def snapshot(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_resume_from_elsewhere_with_the_same_file(capsys, custom_run):
    # The run is finished: resuming it (from another directory) trains nothing more.
    code, err = one_line(
        capsys, "train", ENV, "dqn", "--out", custom_run / "run", "--resume", "--quiet"
    )
    assert code == 0, err


def test_resume_refuses_a_changed_or_missing_reward_file(capsys, custom_run, tmp_path):
    import shutil

    run, src = tmp_path / "run", tmp_path / "src.py"
    shutil.copytree(custom_run / "run", run)
    cfg = json.loads((run / "config.json").read_text())
    src.write_text(CLOSER)
    cfg["reward"] = f"{src}:same"
    (run / "config.json").write_text(json.dumps(cfg))
    resume = ["train", ENV, "dqn", "--out", run, "--resume", "--quiet"]
    src.write_text(CLOSER + "\n# edited\n")
    before = snapshot(run)
    code, err = one_line(capsys, *resume)
    assert code == 2 and len(err) == 1 and "has changed since the run started" in err[0], err
    src.unlink()
    code, err = one_line(capsys, *resume)
    assert code == 2 and len(err) == 1 and "is missing" in err[0], err
    code, err = one_line(capsys, *resume, "--reward", f"{tmp_path}/other.py:closer")
    assert code == 2 and len(err) == 1 and "has reward" in err[0], err
    assert snapshot(run) == before
    # Evaluating the run needs only the env, not the reward function's file.
    code, out, err = run_main(capsys, "eval", "--run", run, "--episodes", "8")
    assert code == 0, err

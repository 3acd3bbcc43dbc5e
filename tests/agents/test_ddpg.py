"""DDPG: the actor's action mapping, soft targets, config checks, learning, exact resume."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rovernav._compile import jit_once
from rovernav.agents import AGENTS
from rovernav.agents.common import replay
from rovernav.agents.common.config import ConfigError, config_from_dict
from rovernav.agents.common.driver import RunConfig, json_safe, load_run, train
from rovernav.agents.ddpg import Critic, DDPGConfig, Value, make_train
from rovernav.controllers import random_policy
from rovernav.envs.position import PositionEnv
from rovernav.evaluation.rollout import rollout, summarize

ENV = PositionEnv(continuous=True)
TINY = dict(
    total_steps=64,
    chunk_steps=32,
    num_envs=4,
    actor_hidden=(8,),
    critic_hidden=(8,),
    learning_starts=8,
    buffer_size=64,
    batch_size=8,
    gradient_steps=2,
)


def test_actor_outputs_sigmoid_v_and_tanh_w_in_the_action_box():
    p = ENV.default_params
    agent = make_train(DDPGConfig(**TINY), ENV, p)
    assert agent.squash == ("sigmoid", "tanh")  # read off the box [0, v_max] x [-w_max, w_max]
    ts = jit_once(agent.init)(jax.random.PRNGKey(0))
    obs = jax.random.uniform(jax.random.PRNGKey(1), (256, 12), minval=-5.0, maxval=5.0)
    a = np.asarray(agent.greedy_action(ts.params, obs))
    assert a.shape == (256, 2)
    assert np.all(a[:, 0] >= 0.0) and np.all(a[:, 0] <= p.v_max)
    assert np.all(np.abs(a[:, 1]) <= p.w_max + 1e-7)
    # Exactly v = v_max sigmoid(z0), w = w_max tanh(z1) of the final layer's output z.
    pre = dict(ts.params["params"])
    last = sorted(pre, key=lambda k: int(k.split("_")[-1]))[-1]
    hidden = agent.net_input(obs)
    for name in sorted(pre, key=lambda k: int(k.split("_")[-1]))[:-1]:
        hidden = jax.nn.relu(hidden @ pre[name]["kernel"] + pre[name]["bias"])
    z = np.asarray(hidden @ pre[last]["kernel"] + pre[last]["bias"])
    np.testing.assert_allclose(a[:, 0], p.v_max / (1 + np.exp(-z[:, 0])), rtol=1e-5, atol=1e-8)
    np.testing.assert_allclose(a[:, 1], p.w_max * np.tanh(z[:, 1]), rtol=1e-5, atol=1e-7)


def test_action_margin_clips_forward_and_passes_the_gradient_back():
    from rovernav.agents.ddpg import Actor

    m = 0.25
    actor = Actor(hidden=(), squash=("sigmoid", "tanh"), final_init=3e-3, margin=m)
    x = jnp.ones((1, 3))
    params = actor.init(jax.random.PRNGKey(0), x)

    def with_bias(b):  # zero kernel: z = b
        k = jnp.zeros_like(params["params"]["Dense_0"]["kernel"])
        return {"params": {"Dense_0": {"kernel": k, "bias": b}}}

    # z = (0.5, -0.2): inside the box, u = 1.25 (2 sigmoid(0.5) - 1), 1.25 tanh(-0.2).
    u = np.asarray(actor.apply(with_bias(jnp.array([0.5, -0.2])), x))[0]
    inside = [1.25 * (2 / (1 + math.exp(-0.5)) - 1), 1.25 * math.tanh(-0.2)]
    np.testing.assert_allclose(u, inside, rtol=1e-6)
    # z = (3, -3): 1.25 (2 sigmoid(3) - 1) = 1.132 and 1.25 tanh(-3) = -1.244 clip to +-1;
    # the bound is reached at sigmoid = 0.9 (z = ln 9), not only as z -> inf.
    b = jnp.array([3.0, -3.0])
    u = np.asarray(actor.apply(with_bias(b), x))[0]
    np.testing.assert_array_equal(u, [1.0, -1.0])
    u_edge = np.asarray(actor.apply(with_bias(jnp.array([math.log(9.0), 0.0])), x))[0]
    np.testing.assert_allclose(u_edge[0], 1.0, atol=1e-6)
    # The gradient goes through the clip as if it were not there (straight-through).
    g = jax.grad(lambda b: actor.apply(with_bias(b), x).sum())(b)
    sig3 = 1 / (1 + math.exp(-3.0))
    expected = [(1 + m) * 2 * sig3 * (1 - sig3), (1 + m) * (1 - math.tanh(3.0) ** 2)]
    np.testing.assert_allclose(g, expected, rtol=1e-4)
    # Margin 0 is the paper's actor: no clip, the bound only as z -> inf.
    plain = Actor(hidden=(), squash=("sigmoid", "tanh"), final_init=3e-3)
    u0 = np.asarray(plain.apply(with_bias(b), x))[0]
    np.testing.assert_allclose(u0, [2 * sig3 - 1, math.tanh(-3.0)], rtol=1e-6)
    with pytest.raises(ConfigError, match="action_margin"):
        DDPGConfig(**TINY, action_margin=-0.1).validate()


def test_inward_clip_passes_back_only_the_gradient_into_the_box():
    from rovernav.agents.ddpg import Actor

    m = 0.25
    actor = Actor(hidden=(), squash=("sigmoid", "tanh"), final_init=3e-3, margin=m, inward=True)
    x = jnp.ones((1, 3))
    params = actor.init(jax.random.PRNGKey(0), x)
    k = jnp.zeros_like(params["params"]["Dense_0"]["kernel"])

    def u_of(b):  # zero kernel: z = b
        return actor.apply({"params": {"Dense_0": {"kernel": k, "bias": b}}}, x)[0]

    sig3 = 1 / (1 + math.exp(-3.0))
    dv, dw = (1 + m) * 2 * sig3 * (1 - sig3), (1 + m) * (1 - math.tanh(3.0) ** 2)
    b = jnp.array([3.0, -3.0])  # u = (1.132, -1.244) before the clip: (1, -1) after
    np.testing.assert_array_equal(np.asarray(u_of(b)), [1.0, -1.0])
    # Loss sum(u): descent lowers both; v comes back into the box, w would leave it further.
    np.testing.assert_allclose(jax.grad(lambda b: u_of(b).sum())(b), [dv, 0.0], rtol=1e-4)
    # Loss -sum(u): the other way round.
    np.testing.assert_allclose(jax.grad(lambda b: -u_of(b).sum())(b), [0.0, -dw], rtol=1e-4)
    with pytest.raises(ConfigError, match="inward_clip needs action_margin"):
        DDPGConfig(**TINY, inward_clip=True).validate()
    # Inside the box every gradient passes, as straight through.
    inside = jnp.array([0.5, -0.2])
    s5 = 1 / (1 + math.exp(-0.5))
    want = [(1 + m) * 2 * s5 * (1 - s5), (1 + m) * (1 - math.tanh(-0.2) ** 2)]
    np.testing.assert_allclose(jax.grad(lambda b: u_of(b).sum())(inside), want, rtol=1e-5)
    down = jax.grad(lambda b: -u_of(b).sum())(inside)
    np.testing.assert_allclose(down, [-w for w in want], rtol=1e-5)


def test_one_update_moves_the_targets_by_tau():
    cfg = DDPGConfig(**{**TINY, "tau": 0.25})
    agent = make_train(cfg, ENV, ENV.default_params)
    ts = jit_once(agent.init)(jax.random.PRNGKey(0))
    buf = ts.buffer
    for i in range(3):  # a few random transitions (stepping the env eagerly is slow)
        k1, k2, k3 = jax.random.split(jax.random.PRNGKey(10 + i), 3)
        buf = replay.add(
            buf,
            {
                "obs": jax.random.uniform(k1, (4, 12)),
                "u": jax.random.uniform(k2, (4, 2), minval=-1.0, maxval=1.0),
                "reward": -jax.random.uniform(k3, (4,)),
                "terminated": jnp.array([False, False, True, False]),
                "next_obs": jax.random.uniform(k3, (4, 12)),
            },
        )
    learner = agent.learner(ts)
    new, (c_loss, _) = jax.jit(agent._update)(learner, buf, jax.random.PRNGKey(2))
    assert np.isfinite(float(c_loss))
    for online, old_t, new_t in [(new[0], learner[2], new[2]), (new[1], learner[3], new[3])]:
        for o, t0, t1 in zip(*(jax.tree.leaves(x) for x in (online, old_t, new_t)), strict=True):
            np.testing.assert_allclose(t1, 0.25 * o + 0.75 * t0, rtol=1e-5, atol=1e-7)
    assert int(new[6]) == 1


def test_ddpg_critic_target_uses_the_n_step_sum():
    # replay.n_step by hand: tests/agents/test_replay_nstep.py.
    small = {"num_envs": 2, "buffer_size": 16, "gradient_steps": 1, "gamma": 0.5, "n_step": 3}
    cfg = DDPGConfig(**{**TINY, **small})
    agent = make_train(cfg, ENV, ENV.default_params)
    ts = jit_once(agent.init)(jax.random.PRNGKey(0))
    assert "done" in ts.buffer.data
    buf = ts.buffer
    rng = np.random.default_rng(0)
    rewards = rng.uniform(-1, 0, (6, 2)).astype(np.float32)
    term = np.zeros((6, 2), bool)
    term[2, 0] = True  # column 0: an episode ends at step 2
    for t in range(6):
        buf = replay.add(
            buf,
            {
                "obs": jnp.asarray(rng.uniform(-1, 1, (2, 12)), jnp.float32),
                "u": jnp.asarray(rng.uniform(-1, 1, (2, 2)), jnp.float32),
                "reward": jnp.asarray(rewards[t]),
                "terminated": jnp.asarray(term[t]),
                "next_obs": jnp.asarray(rng.uniform(-1, 1, (2, 12)), jnp.float32),
                "done": jnp.asarray(term[t]),
            },
        )
    key = jax.random.PRNGKey(3)
    _, (c_loss, _) = agent._update(agent.learner(ts), buf, key)
    # The same samples, their targets summed by hand.
    rows, cols = (np.asarray(x) for x in replay.sample_indices(buf, key, cfg.batch_size))
    data = jax.tree.map(np.asarray, buf.data)
    y = []
    for r, c in zip(rows, cols, strict=True):
        ret, k = 0.0, r
        for j in range(3):
            k = r + j
            ret += 0.5**j * rewards[k, c]
            if term[k, c] or k == 5:
                break
        disc = 0.0 if term[k, c] else 0.5 ** (k - r + 1)
        nobs = data["next_obs"][k, c][None]
        q_next = agent.q_value(ts.target_critic_params, nobs, agent.actor_u(ts.target_params, nobs))
        y.append(ret + disc * float(q_next[0]))
    q = agent.q_value(ts.critic_params, data["obs"][rows, cols], data["u"][rows, cols])
    np.testing.assert_allclose(c_loss, np.mean((np.asarray(q) - np.array(y)) ** 2), rtol=1e-5)


def test_n_step_buffer_marks_time_limits_as_episode_ends():
    # Three-step episodes that nothing ends sooner (targets 0.8 m out): step 3 is a time
    # limit, an episode end for the n-step sums but no termination.
    params = ENV.make_params(max_steps=3)
    agent = make_train(DDPGConfig(**{**TINY, "n_step": 2}), ENV, params)
    ts = agent.init(jax.random.PRNGKey(0))
    step = jax.jit(agent._env_step)
    for _ in range(4):
        ts, _ = step(ts)
    done = np.asarray(ts.buffer.data["done"][:4])
    term = np.asarray(ts.buffer.data["terminated"][:4])
    want = np.zeros((4, TINY["num_envs"]), bool)
    want[2] = True
    np.testing.assert_array_equal(done, want)
    assert not term.any()


def test_ou_noise_reverts_and_restarts():
    cfg = DDPGConfig(**{**TINY, "ou_theta": 0.5, "ou_dt": 0.1, "noise_sigma": 0.0})
    agent = make_train(cfg, ENV, ENV.default_params)
    x = jnp.ones((4, 2))
    # No diffusion: x' = x - theta x dt.
    block = jnp.int32(0)
    np.testing.assert_allclose(
        agent._next_noise(x, jax.random.PRNGKey(0), block), 0.95 * x, rtol=1e-6
    )
    g = make_train(
        DDPGConfig(**{**TINY, "noise": "gaussian", "noise_sigma": 0.2}), ENV, ENV.default_params
    )
    n = np.asarray(g._next_noise(jnp.zeros((20_000, 2)), jax.random.PRNGKey(1), block))
    assert abs(n.std() - 0.2) < 0.01 and abs(n.mean()) < 0.01


def test_noise_scale_decays_linearly_to_noise_final():
    # TINY: 64 steps in chunks of 32, 4 envs a block: 2 chunks of 8 blocks, 16 in all;
    # noise_fraction 0.5: sigma falls from 0.3 to 0.1 over blocks 0-8, 0.025 a block.
    cfg = DDPGConfig(**TINY, noise="gaussian", noise_final=0.1, noise_fraction=0.5)
    agent = make_train(cfg, ENV, ENV.default_params)
    want = {0: 0.3, 1: 0.275, 4: 0.2, 7: 0.125, 8: 0.1, 15: 0.1, 100: 0.1}
    for block, sigma in want.items():
        np.testing.assert_allclose(agent.noise_scale(jnp.int32(block)), sigma, rtol=1e-6)
    # The draw is scaled by it: Gaussian noise at block 4 has std 0.2.
    n = np.asarray(agent._next_noise(jnp.zeros((20_000, 2)), jax.random.PRNGKey(1), 4))
    assert abs(n.std() - 0.2) < 0.01
    # Without noise_final the scale is noise_sigma all run (the authors' constant noise).
    plain = make_train(DDPGConfig(**TINY), ENV, ENV.default_params)
    assert float(plain.noise_scale(jnp.int32(15))) == pytest.approx(0.3)
    # The metrics' exploration column is the chunk's last block's scale (block 7).
    _, out = jit_once(lambda k: agent.train_chunk(agent.init(k)))(jax.random.PRNGKey(0))
    assert float(out["epsilon"]) == pytest.approx(0.125)
    # And training acts with it: with no gradient steps the actor stays as initialised, so
    # each stored action minus the actor's own is that block's noise (64 envs, 8 blocks).
    still = make_train(
        dataclasses.replace(
            cfg, num_envs=64, chunk_steps=512, total_steps=1024, buffer_size=1024, gradient_steps=0
        ),
        ENV,
        ENV.default_params,
    )
    ts, _ = jit_once(lambda k: still.train_chunk(still.init(k)))(jax.random.PRNGKey(0))
    data = jax.tree.map(np.asarray, ts.buffer.data)
    noise = data["u"][:8] - np.asarray(still.actor_u(ts.params, data["obs"][:8]))
    std = noise.reshape(8, -1).std(axis=1)  # blocks 0-7 of 16: 0.3 down to 0.125
    np.testing.assert_allclose(std[[0, 7]], [0.3, 0.125], rtol=0.15)


def test_random_warmup_acts_uniformly_until_learning_starts():
    # No noise: after the warm-up every action is the actor's own; 64 envs, 128 warm-up
    # steps: two blocks of uniform actions over the whole box. No gradient steps (the
    # actor stays as initialised), so the program to compile is small.
    base = {**TINY, "num_envs": 64, "learning_starts": 128, "buffer_size": 256}
    base |= {"noise": "gaussian", "noise_sigma": 0.0, "gradient_steps": 0}
    for warmup in (True, False):
        agent = make_train(DDPGConfig(**base, random_warmup=warmup), ENV, ENV.default_params)

        def three_steps(ts, agent=agent):  # the two warm-up blocks, then one step after
            ts, _ = agent._block(ts, None)
            ts, _ = agent._block(ts, None)
            return agent._env_step(ts)[0]

        ts = jit_once(lambda k, agent=agent: three_steps(agent.init(k)))(jax.random.PRNGKey(0))
        data = jax.tree.map(np.asarray, ts.buffer.data)
        own = np.asarray(agent.actor_u(ts.params, data["obs"][:3]))
        np.testing.assert_allclose(data["u"][2], own[2], rtol=1e-6, atol=1e-7)
        if warmup:
            u = data["u"][:2].reshape(-1, 2)
            assert np.all(np.abs(u) <= 1.0)
            # Uniform on [-1, 1]: mean 0, std 1/sqrt(3) = 0.577 (128 samples per action).
            assert np.all(np.abs(u.mean(axis=0)) < 0.2), u.mean(axis=0)
            assert np.all(np.abs(u.std(axis=0) - 0.577) < 0.1), u.std(axis=0)
        else:
            np.testing.assert_allclose(data["u"][:2], own[:2], rtol=1e-6, atol=1e-7)


def test_config_is_checked_by_name():
    spec = AGENTS["ddpg"]
    with pytest.raises(ConfigError, match="unknown config key 'lr'"):
        config_from_dict(spec.config_cls, {"lr": 1e-3}, spec.base_config)
    with pytest.raises(ConfigError, match="tau"):
        config_from_dict(spec.config_cls, {"tau": 0.0}, spec.base_config)
    with pytest.raises(ConfigError, match="noise"):
        config_from_dict(spec.config_cls, {"noise": "pink"}, spec.base_config)
    with pytest.raises(ConfigError, match="noise_final"):
        config_from_dict(spec.config_cls, {"noise_final": "-0.1"}, spec.base_config)
    with pytest.raises(ConfigError, match="noise_fraction"):
        config_from_dict(spec.config_cls, {"noise_fraction": "0"}, spec.base_config)
    # "none" (or null in a JSON config) is the constant noise.
    cfg = config_from_dict(spec.config_cls, {"noise_final": "none"}, spec.base_config)
    assert cfg.noise_final is None
    assert config_from_dict(spec.config_cls, {"noise_final": "0.05"}).noise_final == 0.05
    with pytest.raises(ConfigError, match="critic_action_layer"):
        config_from_dict(spec.config_cls, {"critic_action_layer": 7}, spec.base_config)
    with pytest.raises(ConfigError, match="continuous"):
        make_train(DDPGConfig(**TINY), PositionEnv(continuous=False), ENV.default_params)
    with pytest.raises(ConfigError, match="squash"):
        make_train(DDPGConfig(**TINY, squash=("tanh",)), ENV, ENV.default_params)
    # The paper's (authors') defaults.
    d = DDPGConfig()
    assert d.actor_hidden == (512, 512, 512) and d.critic_hidden == (512, 512, 512)
    assert d.actor_lr == d.critic_lr == 5e-5 and d.gamma == 0.99 and d.tau == 1e-3
    assert AGENTS["dqn-khepera"].base_config.hidden == (512, 512, 256)
    for bad in (0, 2.5):
        with pytest.raises(ConfigError, match="n_step"):
            DDPGConfig(**TINY, n_step=bad).validate()


#: The learning test's task and budget (``benchmarks/ddpg_test_task_seeds.py`` runs it for
#: many seeds, to size the budget): targets 0.3 m away (6 s at full speed), 15 s limit and
#: the Markov timeout (no -100 at the limit), small networks, faster learning rates.
#: Floating-point results differ between CPUs, and this budget has to hold on any: on an
#: Intel Xeon, 48,000 steps left 13 of 24 seeds short of the targets (circling in at 6-7 cm)
#: and 3 of 24 with action_margin 0.25; 96,000 steps left 1 of 16 and 0 of 16.
#: Actor lr 3e-4: with 1e-3, 3 of 6 seeds ended with a saturated actor on an AMD EPYC.
LEARNING_TASK_ENV = dict(train_radius=0.3, max_steps=300, reward_timeout=0.0)
LEARNING_TASK = dict(
    total_steps=96_000,
    chunk_steps=32_000,
    num_envs=16,
    gradient_steps=8,
    batch_size=128,
    actor_hidden=(64, 64),
    critic_hidden=(64, 64),
    actor_lr=3e-4,
    critic_lr=1e-3,
    tau=0.005,
    learning_starts=2_000,
    buffer_size=96_000,
    noise="gaussian",
    noise_sigma=0.2,
    action_margin=0.25,
)


#: Plain DDPG on two seeds, and on one seed each the mirror and the 4-step targets, which the
#: position-control study trains with (each also has its exact unit tests; these check that
#: it still learns).
#: ``benchmarks/ddpg_test_task_seeds.py`` with ``--mirror`` or ``--n-step 4`` sizes an
#: option's budget as the plain one's. Not the mirror and 4-step targets together: on this
#: short task 4 of 8 seeds fell short that way (AMD EPYC, 96,000 steps), against 0 of 8 for
#: each option alone. The advantage critic (``critic_form="advantage"``), tried for the
#: study and dropped (``docs/results.md``), keeps only its by-hand test below: its learning
#: run here was the suite's longest test (55-82 s of a worker).
#: The budget cannot be halved, and it holds for most seeds, not all: 16 seeds, AMD EPYC,
#: 2026-12-20, at 48,000 steps 2 fell short with the mirror and 3 with 4-step targets; at
#: 96,000 steps 2 with 4-step targets (seeds that never meet a target: ``agents/ddpg.py``,
#: "Seeds that never learn"). The test's own seeds learn on the Intel Xeon and the AMD
#: EPYC that this suite has run on.
@pytest.mark.parametrize(
    ("mirror", "n_step", "seeds"), [(False, 1, 2), (True, 1, 1), (False, 4, 1)]
)
def test_ddpg_learns_to_reach_targets_without_obstacles(mirror, n_step, seeds):
    params = ENV.make_params(**LEARNING_TASK_ENV)
    cfg = DDPGConfig(**LEARNING_TASK, mirror=mirror, n_step=n_step)
    agent = make_train(cfg, ENV, params)
    ts = jit_once(jax.vmap(agent.init))(jax.random.split(jax.random.PRNGKey(0), seeds))
    chunk = jax.jit(jax.vmap(agent.train_chunk))
    for _ in range(cfg.num_chunks):
        ts, _ = chunk(ts)
    key = jax.random.PRNGKey(11)
    pol = agent.policy()
    greedy = jit_once(jax.vmap(lambda p: rollout(ENV, params, pol, p, key, 200)))(ts.params)
    rnd = summarize(rollout(ENV, params, random_policy(ENV, params), None, key, 200))
    # Uniform random (v, w) drifts into a 5 cm circle 0.3 m away now and then (about 5 %).
    assert rnd["success_rate"] < 0.15, rnd
    for s in range(seeds):
        learned = summarize(jax.tree.map(lambda x, s=s: x[s], greedy))
        assert learned["success_rate"] > 0.8, (s, learned)
        assert learned["collision_rate"] < 0.05, (s, learned)
        # Straight-line time is 5 s (100 steps) plus turning on the spot (up to 4 s).
        assert learned["mean_steps"] < 0.8 * params.max_steps, (s, learned)


# The mirror and the n-step buffer (its ``done`` column) in one run.
@pytest.mark.parametrize(("mirror", "n_step"), [(False, 1), (True, 3)])
def test_resume_is_exact(tmp_path, mirror, n_step):
    rc = dict(
        env_id="rovernav/KheperaPositionContinuous-v0",
        agent="ddpg",
        seeds=2,
        agent_config={
            "total_steps": 1_536,
            "chunk_steps": 512,
            "num_envs": 4,
            "learning_starts": 256,
            "actor_hidden": [16],
            "critic_hidden": [16],
            "buffer_size": 2_000,
            "batch_size": 32,
            "gradient_steps": 2,
            "mirror": mirror,
            "n_step": n_step,
        },
        eval_episodes=4,
    )
    full = train(RunConfig(**rc), tmp_path / "full", progress=False)
    part = train(RunConfig(**rc), tmp_path / "part", progress=False, max_chunks=1)
    assert part["stopped_at_chunk"] == 0
    resumed = train(RunConfig(**rc), tmp_path / "part", resume=True, progress=False)
    # Every array of the final train state (actor, critic, targets, optimisers, replay,
    # env state, noise, key) is bit-identical.
    with (
        np.load(tmp_path / "full" / "checkpoint.npz") as a,
        np.load(tmp_path / "part" / "checkpoint.npz") as b,
    ):
        leaves = [k for k in a.files if k != "__meta__"]
        assert sorted(leaves) == sorted(k for k in b.files if k != "__meta__")
        for k in leaves:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    _, state, _ = load_run(tmp_path / "part")  # and the run restores through the driver
    assert jax.tree.leaves(state.params)[0].shape[0] == 2
    assert json_safe(full["per_seed"]) == json_safe(resumed["per_seed"])
    rows = (tmp_path / "part" / "metrics.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + 3 * 2  # header + 3 chunks x 2 seeds, no duplicates
    assert math.isfinite(float(rows[-1].split(",")[8]))  # the critic loss is logged


def test_advantage_critic_by_hand():
    cfg = DDPGConfig(**{**TINY, "critic_form": "advantage", "advantage_scale": 0.1, "gamma": 0.5})
    agent = make_train(cfg, ENV, ENV.default_params)
    ts = jit_once(agent.init)(jax.random.PRNGKey(0))
    cp = ts.critic_params["params"]
    assert set(cp) == {"v", "a"}  # a value net and an advantage net
    rng = np.random.default_rng(1)
    obs = jnp.asarray(rng.uniform(0, 1, (5, 12)), jnp.float32)
    u = jnp.asarray(rng.uniform(-1, 1, (5, 2)), jnp.float32)
    ref = jnp.asarray(rng.uniform(-1, 1, (5, 2)), jnp.float32)
    x = agent.net_input(obs)
    vnet, anet = Value((8,), cfg.final_init), Critic((8,), 1, cfg.final_init)
    v = vnet.apply({"params": cp["v"]}, x)
    a = lambda w: anet.apply({"params": cp["a"]}, x, w)  # noqa: E731
    q = agent.q_value(ts.critic_params, obs, u, ref)
    np.testing.assert_allclose(q, v + 0.1 * (a(u) - a(ref)), rtol=1e-5, atol=1e-6)
    # At the reference action Q is V exactly.
    np.testing.assert_allclose(agent.q_value(ts.critic_params, obs, ref, ref), v, rtol=1e-6)
    np.testing.assert_allclose(agent.state_value(ts.critic_params, obs), v, rtol=1e-6)
    # The critic's loss: target r + gamma (1 - term) V'(s'), prediction with the actor's
    # own action (before the step) as the advantage's zero.
    nobs = jnp.asarray(rng.uniform(0, 1, (5, 12)), jnp.float32)
    batch = {
        "obs": obs,
        "u": u,
        "reward": jnp.asarray([-1.0, -0.5, 0.0, -2.0, -0.25]),
        "terminated": jnp.asarray([False, True, False, False, True]),
        "next_obs": nobs,
        "u_ref": ref,
    }
    tcp = ts.target_critic_params["params"]
    v_next = np.asarray(vnet.apply({"params": tcp["v"]}, agent.net_input(nobs)))
    y = np.asarray(batch["reward"]) + 0.5 * (1 - np.asarray(batch["terminated"])) * v_next
    loss = agent.critic_loss(ts.critic_params, ts.target_params, ts.target_critic_params, batch)
    np.testing.assert_allclose(loss, np.mean((np.asarray(q) - y) ** 2), rtol=1e-5)
    # The actor's gradient is c dA/du at mu(s): zero through V.
    g = jax.grad(agent.actor_loss)(ts.params, ts.critic_params, batch)
    g0 = jax.grad(agent.actor_loss)(
        ts.params, {"params": {**cp, "v": jax.tree.map(jnp.zeros_like, cp["v"])}}, batch
    )
    for l1, l0 in zip(jax.tree.leaves(g), jax.tree.leaves(g0), strict=True):
        np.testing.assert_allclose(l1, l0, rtol=1e-6, atol=1e-9)
    with pytest.raises(ConfigError, match="critic_form"):
        DDPGConfig(**TINY, critic_form="dueling").validate()
    with pytest.raises(ConfigError, match="advantage_scale"):
        DDPGConfig(**TINY, advantage_scale=0.0).validate()


def test_actor_delay_holds_the_actor_while_the_critic_learns():
    cfg = DDPGConfig(**{**TINY, "actor_delay": 2})
    agent = make_train(cfg, ENV, ENV.default_params)
    ts = jit_once(agent.init)(jax.random.PRNGKey(0))
    buf = ts.buffer
    k1, k2, k3 = jax.random.split(jax.random.PRNGKey(10), 3)
    buf = replay.add(
        buf,
        {
            "obs": jax.random.uniform(k1, (4, 12)),
            "u": jax.random.uniform(k2, (4, 2), minval=-1.0, maxval=1.0),
            "reward": -jax.random.uniform(k3, (4,)),
            "terminated": jnp.zeros(4, bool),
            "next_obs": jax.random.uniform(k3, (4, 12)),
        },
    )
    update = jax.jit(agent._update)
    learner = agent.learner(ts)

    def same(a, b):
        pairs = zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True)
        return all(np.array_equal(x, y) for x, y in pairs)

    moved = []
    for i in range(3):
        new, _ = update(learner, buf, jax.random.PRNGKey(i))
        assert not same(new[1], learner[1])  # the critic learns every step
        moved.append(not same(new[0], learner[0]))
        learner = new
    assert moved == [False, False, True]  # updates 0 and 1 leave the actor as it was
    with pytest.raises(ConfigError, match="actor_delay"):
        DDPGConfig(**TINY, actor_delay=-1).validate()

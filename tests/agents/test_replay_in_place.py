"""The replay buffer is read and written in place inside the jitted training loop.

XLA copies a loop-carried buffer when it cannot update it in place; a 100,000-transition
buffer copied every step made one DDPG seed 3.4x slower (`docs/speed.md`). This checks the
compiled training chunk: no copy of a buffer-sized array inside any loop body (copies in
the entry computation happen once per chunk and are allowed).
"""

import re

import jax
import pytest

from rovernav.agents.ddpg import DDPGConfig
from rovernav.agents.ddpg import make_train as make_ddpg
from rovernav.agents.dqn import DQNConfig
from rovernav.agents.dqn import make_train as make_dqn
from rovernav.envs.mars import MarsEnv
from rovernav.envs.position import PositionEnv

CAP = 20_000  # buffer rows (one env copy): a size no other array in the program has


def loop_copies(fn, arg, rows: int) -> list[str]:
    """HLO lines outside the entry computation that copy an array of ``rows`` rows."""
    text = jax.jit(fn).lower(arg).compile().as_text()
    found, in_entry = [], False
    for line in text.splitlines():
        if line.startswith("ENTRY"):
            in_entry = True
        elif line.startswith("}"):
            in_entry = False
        elif not in_entry and re.search(rf"= \w+\[{rows},[^=]*\bcopy\(", line):
            found.append(line.strip()[:120])
    return found


def test_the_check_sees_a_copy():
    # A loop that must keep the old buffer while writing a new one: XLA copies it.
    def body(c, _):
        buf, acc = c
        new = buf.at[0].set(acc)
        return (new, acc + buf[1].sum() + new[2].sum()), buf[3]

    def fn(buf):
        return jax.lax.scan(body, (buf, 0.0), None, 4)

    assert loop_copies(fn, jax.numpy.zeros((CAP, 3)), CAP)


@pytest.mark.parametrize("variant", ["dqn", "her"])
def test_dqn_replay_in_place(variant):
    env = MarsEnv(10, 10)
    cfg = DQNConfig(
        variant=variant,
        num_envs=1,
        train_freq=1,
        gradient_steps=1,
        batch_size=128,
        buffer_size=CAP,
        chunk_steps=10,
        total_steps=100,
        hidden=(8,),
    )
    agent = make_dqn(cfg, env, env.default_params)
    assert loop_copies(agent.train_chunk, agent.init(jax.random.PRNGKey(0)), CAP) == []


def test_ddpg_replay_in_place():
    env = PositionEnv(continuous=True)
    cfg = DDPGConfig(
        num_envs=1,
        train_freq=1,
        gradient_steps=1,
        batch_size=64,
        actor_hidden=(8,),
        critic_hidden=(8,),
        critic_action_layer=0,
        buffer_size=CAP,
        chunk_steps=10,
        total_steps=40_000,
    )
    agent = make_ddpg(cfg, env, env.default_params)
    assert loop_copies(agent.train_chunk, agent.init(jax.random.PRNGKey(0)), CAP) == []

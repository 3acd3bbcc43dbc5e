"""``reproduce position-control`` end to end (tiny budget), its indices against a direct
computation, and the CLI's refusal of an obstacle layout on the start or a target."""

import csv
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from rovernav.agents.common.driver import UserError
from rovernav.controllers import make_controller
from rovernav.envs.position import SEQUENCE_BEARINGS_DEG, PositionEnv
from rovernav.evaluation.indices import INDEX_KEYS, episode_indices
from rovernav.experiments import position_control as pc
from rovernav.experiments.report import RESULT_FIELDS

TINY = {
    "total_steps": 512,
    "chunk_steps": 256,
    "num_envs": 4,
    "gradient_steps": 1,
    "buffer_size": 512,
    "learning_starts": 128,
}


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("pc") / "study"
    mp = pytest.MonkeyPatch()
    # The same code path with networks and budgets small enough for a test.
    mp.setitem(pc.QUICK, "dqn", {**TINY, "hidden": (8,)})
    mp.setitem(pc.QUICK, "ddpg", {**TINY, "actor_hidden": (8,), "critic_hidden": (8,)})
    mp.setitem(pc.TRAIN_EVAL, True, 1)
    try:
        result = pc.reproduce(out, 1, True, None, progress=False)
    finally:
        mp.undo()
    with open(out / "results.csv", newline="") as f:
        reader = csv.DictReader(f)
        header = reader.fieldnames
        rows = list(reader)
    return out, result, header, rows


def _value(rows, table, env, agent, metric, seed="0"):
    hits = [
        r
        for r in rows
        if (r["table"], r["env"], r["agent"], r["metric"], r["seed"])
        == (table, env, agent, metric, seed)
    ]
    assert len(hits) == 1, (table, env, agent, metric, seed, len(hits))
    return float(hits[0]["value"]) if hits[0]["value"] else math.nan


def _row(*values):
    """A results row from (table, env, agent, metric, seed, value)."""
    return dict(zip(RESULT_FIELDS, values, strict=True))


def test_study_writes_every_table_and_figure(study):
    out, result, header, rows = study
    assert header == RESULT_FIELDS == ["table", "env", "agent", "metric", "seed", "value"]
    for name in ("results.csv", "report.md", "trajectories.png", "distance.png", "study.json"):
        assert (out / name).exists(), name
    for arena in pc.ARENAS:
        for method in pc.METHODS[arena]:
            for task in pc.TASKS:
                for metric in ("time", *INDEX_KEYS[1:], "reached"):
                    _value(rows, task, arena, method, metric)
    # Learned cells went through the runner; their training rows are there too.
    for c in pc.cells(1, True):
        summary = json.loads((out / "cells" / c.name / "summary.json").read_text())
        assert "by_path_length" not in summary  # the Khepera worlds have no shortest path
    assert {r["agent"] for r in rows if r["table"] == "training"} == set(pc.LEARNED)
    text = (out / "report.md").read_text()
    for title in pc.build_tables(result["rows"]):
        assert f"## {title}" in text
    assert text.count("(33.95)") == 1 and "(27.4)" in text  # the paper's figures beside ours
    assert "Every test target reached without collision?" in text
    assert "Wall-clock per cell" in text
    # The classical controllers reach every test target; the untrained agents' misses are
    # listed by name.
    for arena in pc.ARENAS:
        for method in pc.CLASSICAL[arena]:
            assert _value(rows, "one-target", arena, method, "reached") == 1.0
            assert _value(rows, "three-targets", arena, method, "success") == 1.0
            assert f"- {pc.LABEL[method]}, {arena}: yes" in text
            # Without walls too (they never needed them), and the report says so.
            assert _value(rows, pc.NO_WALLS, arena, method, "success") == 1.0
            assert f"- {pc.LABEL[method]}, {arena}: 1/1 tours done without walls (1/1" in text
    assert all(x["method"] in pc.LEARNED for x in result["misses"])


def test_console_tables_cut_nothing(study, capsys):
    # Printed into a log (80 columns, not a terminal) the method names were cut to
    # "Villela-B…": names stay whole, figures wrap at their spaces.
    _, result, _, _ = study
    capsys.readouterr()
    pc.print_tables(result["rows"], result["misses"])
    out = capsys.readouterr().out
    assert "…" not in out
    for name in ("Villela-Braitenberg", "IPC-Braitenberg", "DDPG", "ITAE"):
        assert f"│ {name} " in out, name


def test_fastest_discrete_run_against_the_dubins_closed_form(study):
    from rovernav.envs.position import TEST_BEARINGS_DEG

    out, _, _, rows = study
    t = {
        b: _value(rows, pc.BOUND, "free", "turn-then-straight", f"time@{b:g}")
        for b in TEST_BEARINGS_DEG
    }
    # Closed form of a fixed-speed car (v = 0.05 m/s, w = pi/4 rad/s: radius r = v / w)
    # from the origin, heading 0, to a target D = 0.95 m out at bearing b (left turn):
    # turning circle centred at (0, r); leave it along the tangent through the target P,
    # heading psi with sin(angle(c - P) - psi) = r / |c - P|; arc r psi, then the tangent
    # |TP| = sqrt(|c - P|^2 - r^2) less the 0.05 m tolerance.
    v, w, D = 0.05, math.pi / 4, 0.95
    r = v / w
    for b in (0.0, 45.0, 90.0, 135.0, 178.0):
        px, py = D * math.cos(math.radians(b)), D * math.sin(math.radians(b))
        cx, cy = -px, r - py
        dist = math.hypot(cx, cy)
        psi = (math.atan2(cy, cx) - math.pi + math.asin(r / dist)) % (2 * math.pi)
        if psi > 2 * math.pi - 1e-9:
            psi = 0.0
        hand = (r * psi + math.sqrt(dist**2 - r**2) - 0.05) / v
        # The env turns in 50 ms steps (2.25 degrees each) and checks d every step: up to a
        # step of heading and a step of time apart.
        assert abs(t[b] - hand) <= 0.15, (b, t[b], hand)
    assert t[0.0] in (18.0, 18.05)  # 0.9 m at 0.0025 m a step: 360 steps, d < 0.05 on 360-361
    for left, right in ((45, 315), (90, 270), (135, 225)):
        assert t[left] == t[right]  # mirror images
    assert t[0.0] < t[45.0] < t[90.0] < t[135.0] < t[178.0]
    mean = _value(rows, pc.BOUND, "free", "turn-then-straight", "time")
    assert mean == pytest.approx(np.mean(list(t.values())))
    text = (out / "report.md").read_text()
    assert f"takes {mean:.2f} s on average over the eight test targets" in text


def test_study_refuses_other_settings_in_the_same_folder(study):
    out = study[0]
    with pytest.raises(UserError, match="other settings"):
        pc.reproduce(out, 2, True, None, progress=False)


def _direct_run(env, params, name):
    """A plain Python loop over env.step with the controller: the d(t) pieces."""
    policy = make_controller(name, env, params)
    act = jax.jit(policy.act)
    step = jax.jit(env.step)
    key = jax.random.PRNGKey(0)
    obs, state = env.reset(key, params)
    carry = policy.init(key, None)
    start = float(obs[0])
    dist, idx, nxt = [], [], []
    for _ in range(params.max_steps):
        action, carry = act(carry, obs, state, key)
        obs, state, _, term, trunc, info = step(key, state, action, params)
        dist.append(float(info["distance"]))
        idx.append(int(info["target_index"]))
        nxt.append(float(obs[0]))
        if bool(term) or bool(trunc):
            break
    assert bool(info["is_success"]) and not bool(info["is_collision"])
    return episode_indices(start, dist, idx, nxt, dt=float(params.dt))


def test_classical_indices_equal_a_direct_computation(study):
    rows = study[3]
    # Villela, no obstacles, the single test target at 178 degrees (index 0).
    env = PositionEnv(continuous=True)
    params = env.test_params(test_target=0, **pc.STUDY_ENV)  # the study's IR beams
    direct = _direct_run(env, params, "villela")["per_target"][0]
    for k in INDEX_KEYS:
        ours = _value(rows, "one-target", "free", "villela", f"{k}@178")
        assert ours == pytest.approx(direct[k], rel=1e-5), k
    # IPC-Braitenberg among the obstacles, TP1-TP3 in sequence.
    env = PositionEnv(continuous=True, obstacles=True, n_targets=3)
    ind = _direct_run(env, env.test_params(**pc.STUDY_ENV), "ipc-braitenberg")
    per = ind["per_target"]
    for i in range(3):
        ours = _value(rows, "three-targets", "obstacles", "ipc-braitenberg", f"time_tp{i + 1}")
        assert ours == pytest.approx(per[i]["time"], rel=1e-9)
    # Indices to float32 rounding: the same env and controller compiled into another program
    # (vmapped over runs) drift apart by ~1e-5 over 1,500 steps of switching avoidance.
    tol = 1e-4
    for k in INDEX_KEYS[1:]:
        mean = np.mean([p[k] for p in per])
        assert _value(rows, "three-targets", "obstacles", "ipc-braitenberg", k) == pytest.approx(
            mean, rel=tol
        )
        total = _value(rows, "three-targets", "obstacles", "ipc-braitenberg", f"total_{k}")
        assert total == pytest.approx(ind["total"][k], rel=tol)
    assert len(SEQUENCE_BEARINGS_DEG) == 3


@pytest.mark.parametrize(
    "env_id, controller, arena",
    [
        ("rovernav/KheperaPositionContinuous-v0", "ipc", "free"),
        ("rovernav/KheperaPositionContinuous-Obstacles-v0", "villela-braitenberg", "obstacles"),
    ],
)
def test_eval_gives_the_studys_test_protocol(study, cli_main, env_id, controller, arena):
    # `rovernav eval` on a Khepera id runs the study's single-target test protocol: the
    # same reached fraction, time and indices as the study's table row for that method,
    # through a program of its own (one policy, one arena), with the study's IR beams.
    rows = study[3]
    beam = f"ir_half_angle={pc.STUDY_ENV['ir_half_angle']}"
    code, out, err = cli_main(
        "eval", "--env", env_id, "--controller", controller, "--env-set", beam, "--json"
    )
    assert code == 0, err
    res = json.loads(out)["test_targets"]
    assert len(res["targets_deg"]) == 8 and len(res["per_seed"]) == 1
    assert res["mean"]["reached"] == _value(rows, "one-target", arena, controller, "reached")
    for k in INDEX_KEYS:
        study_value = _value(rows, "one-target", arena, controller, k)
        assert res["mean"][k] == pytest.approx(study_value, rel=1e-4), k
    # TP1-TP3 in one run: the study's three-target row.
    tour = res["per_seed"][0]["tour"]
    assert tour["done"] is bool(_value(rows, "three-targets", arena, controller, "success"))
    assert tour["done"]  # the classical controllers finish every tour
    for k in ("time_tp1", "time_tp2", "time_tp3", *INDEX_KEYS, "total_itae"):
        study_value = _value(rows, "three-targets", arena, controller, k)
        assert tour[k] == pytest.approx(study_value, rel=1e-4), k
    assert res["tour_deg"] == [178.0, 135.0, 45.0]


@pytest.mark.parametrize("arena, method", [("free", "dqn"), ("obstacles", "ddpg")])
def test_eval_of_a_run_gives_its_seeds_test_protocol(study, cli_main, arena, method):
    # A trained cell through `rovernav eval --run`: DQN's held choices and DDPG's actor
    # drive the same protocol; per seed the study's row.
    out, _, _, rows = study
    cell = pc.cell_of(pc.cells(1, True), method, arena)
    code, text, err = cli_main("eval", "--run", out / "cells" / cell.name, "--json")
    assert code == 0, err
    res = json.loads(text)["test_targets"]
    assert [p["seed"] for p in res["per_seed"]] == [0]
    got = res["per_seed"][0]

    def same(ours, study_value):
        return (ours is None and math.isnan(study_value)) or ours == pytest.approx(
            study_value, rel=1e-4
        )

    assert got["reached"] == _value(rows, "one-target", arena, method, "reached")
    for k in INDEX_KEYS:
        assert same(got[k], _value(rows, "one-target", arena, method, k)), k
    # Target by target (this tiny budget reaches few: how each run ended is compared too).
    assert [t["bearing_deg"] for t in got["targets"]] == res["targets_deg"]
    for t in got["targets"]:
        b = f"{t['bearing_deg']:g}"
        assert t["collision"] == bool(_value(rows, "one-target", arena, method, f"collision@{b}"))
        assert t["reached"] == (t["time"] is not None)
        for k in INDEX_KEYS:
            assert same(t[k], _value(rows, "one-target", arena, method, f"{k}@{b}")), (b, k)


def test_test_protocol_keeps_each_seed_apart():
    # Two "seeds" that are two controllers (a policy picked by its params): each seed's
    # figures must be that controller's own, target by target.
    env = PositionEnv(continuous=True, obstacles=True)
    names = ["villela-braitenberg", "ipc-braitenberg"]
    ctrls = [make_controller(n, env, env.default_params) for n in names]
    both = pc.run_test_protocol(env, pc.switch_policy(ctrls), jnp.arange(2, dtype=jnp.int32), 2)
    assert [p["seed"] for p in both["per_seed"]] == [0, 1]
    for i, c in enumerate(ctrls):
        alone = pc.run_test_protocol(env, c, None, 1)["per_seed"][0]
        got = both["per_seed"][i]
        assert got["reached"] == alone["reached"] == 1.0
        for t, u in zip(got["targets"], alone["targets"], strict=True):
            for k in INDEX_KEYS:
                assert t[k] == pytest.approx(u[k], rel=1e-4), (names[i], t["bearing_deg"], k)
    a, b = (p["time"] for p in both["per_seed"])
    assert a != pytest.approx(b, rel=1e-3)  # the two really differ (25.06 vs 24.11 s)
    assert both["mean"]["time"] == pytest.approx((a + b) / 2)


def test_recorded_test_run_is_the_run_the_protocol_timed():
    # `rovernav render --target / --tour` draws one of the protocol's runs from every state
    # of it (`recorded_test_run`): policy `which` of the batch, to test target j, ending as
    # the run the protocol timed did, step for step. Two "seeds" that are two controllers.
    from rovernav.envs.position import TEST_BEARINGS_DEG

    env = PositionEnv(continuous=True, obstacles=True)
    names = ["villela-braitenberg", "ipc-braitenberg"]
    policy = pc.switch_policy([make_controller(n, env, env.default_params) for n in names])
    pp = jnp.arange(2, dtype=jnp.int32)
    res = pc.run_test_protocol(env, policy, pp, 2)
    for which, j in ((0, 2), (1, 1)):  # 45 and 135 degrees
        times = [p["targets"][j]["time"] for p in res["per_seed"]]
        assert times[0] != pytest.approx(times[1])  # so `which` decides the run
        test_env, params, rec = pc.recorded_test_run(env, policy, pp, 2, which, j)
        assert isinstance(test_env, PositionEnv) and int(params.test_target) == j
        assert bool(rec["success"]) and not bool(rec["collision"])
        steps = int(rec["steps"])
        assert steps * float(params.dt) == pytest.approx(times[which])
        start = np.asarray(rec["first_state"].pose[:2])
        b = np.radians(TEST_BEARINGS_DEG[j])
        goal = start + 0.95 * np.array([np.cos(b), np.sin(b)])
        assert np.asarray(rec["first_state"].targets[0]) == pytest.approx(goal, abs=1e-5)
        end = np.asarray(rec["states"].pose[steps - 1, :2])
        assert np.linalg.norm(end - goal) < 0.05  # the success radius
    _, params, rec = pc.recorded_test_run(env, policy, pp, 2, 1, None)  # the TP1-TP3 tour
    tour = res["per_seed"][1]["tour"]
    assert tour["done"] and bool(rec["success"]) and not bool(rec["collision"])
    assert int(rec["steps"]) * float(params.dt) == pytest.approx(tour["total_time"])
    # With the study's IR beams both take the beam: IPC-Braitenberg at 135 degrees.
    beam = pc.run_test_protocol(env, policy, pp, 2, ir_half_angle=20.0)
    _, params, rec = pc.recorded_test_run(env, policy, pp, 2, 1, 1, ir_half_angle=20.0)
    assert float(params.ir_half_angle) == 20.0
    t = beam["per_seed"][1]["targets"][1]["time"]
    assert int(rec["steps"]) * float(params.dt) == pytest.approx(t)
    assert t != pytest.approx(res["per_seed"][1]["targets"][1]["time"])  # the beam tells


def test_separate_runs_are_the_authors_three_target_form(study):
    from rovernav.envs.position import TEST_BEARINGS_DEG

    out, _, _, rows = study
    # IPC, no obstacles: TP1-TP3 as three runs from the start, as the authors' notebooks
    # ran them; times per target, indices the mean of the three runs.
    env = PositionEnv(continuous=True)
    per = [
        _direct_run(env, env.test_params(test_target=TEST_BEARINGS_DEG.index(b)), "ipc")[
            "per_target"
        ][0]
        for b in SEQUENCE_BEARINGS_DEG
    ]
    for i in range(3):
        ours = _value(rows, pc.SEPARATE, "free", "ipc", f"time_tp{i + 1}")
        assert ours == pytest.approx(per[i]["time"], rel=1e-9)
    for k in INDEX_KEYS:
        ours = _value(rows, pc.SEPARATE, "free", "ipc", k)
        assert ours == pytest.approx(np.mean([x[k] for x in per]), rel=1e-5), k
    assert _value(rows, pc.SEPARATE, "free", "ipc", "success") == 1.0
    text = (out / "report.md").read_text()
    assert "- three-separate, free arena: DDPG / DQN / best classical" in text


@pytest.mark.parametrize(
    "overrides, what",
    [
        # The start moved onto the circle obstacle at (-0.448, 0.039).
        (["start_x=-0.448", "start_y=0.039"], "overlaps the start"),
        # Test targets pulled in to 0.45 m: the one at 45 degrees lands on a box.
        (["test_radius=0.45"], "overlaps test target"),
    ],
)
def test_cli_refuses_obstacles_on_the_start_or_a_target(cli_main, overrides, what):
    # In this process (the CLI tests run such cases as a real command too).
    code, _, err = cli_main(
        "eval",
        "--env",
        "rovernav/KheperaPositionContinuous-Obstacles-v0",
        "--controller",
        "villela-braitenberg",
        "--episodes",
        "1",
        "--env-set",
        *overrides,
    )
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rovernav: error: obstacle "), err
    assert what in lines[0]


def test_cli_reproduce_refuses_bad_seeds(cli_main, tmp_path):
    args = ("reproduce", "position-control", "--quick", "--seeds", "0", "--out", tmp_path)
    code, _, err = cli_main(*args)
    assert code == 2
    assert err.strip().splitlines() == ["rovernav: error: --seeds must be >= 1, got 0"]
    assert not any(tmp_path.iterdir())


def test_ordering_lines_check_the_papers_ordering_per_metric():
    rows = []

    def add(agent, value, seed=0, task="one-target", arena="free", metrics=None):
        for k in metrics or ("time", "ise", "iae", "itse", "itae"):
            rows.append(_row(task, arena, agent, k, seed, value))

    # One target, free arena: DDPG 1 <= DQN mean(2, 4) = 3 < min(IPC 5, Villela 6) holds on
    # every metric, except ISE where Villela (2.5) beats DQN.
    add("ddpg", 1.0)
    add("dqn", 2.0, seed=0)
    add("dqn", 4.0, seed=1)
    add("dqn", float("nan"), seed=2)  # a seed that reached nothing: left out of the mean
    add("ipc", 5.0)
    add("villela", 6.0, metrics=("time", "iae", "itse", "itae"))
    add("villela", 2.5, metrics=("ise",))
    for m, v in (("ddpg", 1.0), ("dqn", 0.5)):
        rows.append(_row("one-target", "free", m, "reached", 0, v))
    lines = pc.ordering_lines(rows)
    first = next(x for x in lines if x.startswith("- one-target, free arena"))
    assert "time 1.00 / 3.00 / 5.00 (IPC) holds;" in first
    # The failing comparison with its 95 % CI over the seeds: DQN's seeds (2, 4) resampled
    # give means 2, 3, 4 (chances 1/4, 1/2, 1/4), Villela's one run is held: 3 - 2.5 = +0.5,
    # CI [-0.5, +1.5], which includes 0.
    ise = "ISE 1.00 / 3.00 / 2.50 (Villela) does not hold, DQN - Villela +0.50 [-0.50, +1.50];"
    assert ise in first
    assert "Holds on 4 of 5" in first and "DQN 50 % of targets" in first
    # Tables with no learned rows (say, an untrained arena): never "holds".
    other = next(x for x in lines if x.startswith("- three-targets, obstacle arena"))
    assert "Holds on 0 of 5" in other
    # The 4 lines that hold all clear the spread: DDPG - DQN is -2 [-3, -1] and DQN - IPC
    # -2 [-3, -1]. Of the 1 + 5 x 5 = 26 that do not, the ISE line fails within it; the 25
    # of the tables without learned rows have no difference to resample.
    assert lines[-1].startswith(
        "- Beyond the seeds' spread? Of the 4 lines that hold, 4 hold with the 95 % bootstrap"
    ), lines[-1]
    assert "of the 26 that do not, 1 fail within the spread" in lines[-1]


def test_a_tour_that_collides_keeps_the_legs_it_finished():
    # Hand-made tour, dt = 0.05 s: TP1 reached on step 1 (d 0.1 -> 0.075 -> 0.04), then a
    # collision on the way to TP2 (d 0.55 -> 0.5 -> 0.45 -> 0.4).
    tr = {
        "start_distance": np.float32(0.1),
        "distance": np.array([0.075, 0.04, 0.5, 0.45, 0.4]),
        "target_index": np.array([0, 0, 1, 1, 1]),
        "next_distance": np.array([0.075, 0.55, 0.5, 0.45, 0.4]),
        "alive": np.ones(5, bool),
        "success": np.bool_(False),
        "collision": np.bool_(True),
        "steps": np.int32(5),
    }
    per = pc.run_indices(tr, 0.05)
    assert len(per) == 1
    assert per[0]["time"] == pytest.approx(0.1)
    assert per[0]["iae"] == pytest.approx(0.05 * ((0.1 + 0.075) / 2 + (0.075 + 0.04) / 2))
    rows, misses = pc.three_target_rows("free", "dqn", 0, tr, 0.05)
    got = {r["metric"]: r["value"] for r in rows}
    assert got["time_tp1"] == pytest.approx(0.1) and np.isnan(got["time_tp2"])
    assert got["reached"] == pytest.approx(1 / 3) and got["success"] == 0.0
    assert got["collision"] == 1.0 and np.isnan(got["total_iae"])
    # The tour's means over its targets: not those of the one leg it finished.
    assert np.isnan(got["time"]) and np.isnan(got["iae"]) and np.isnan(got["itse"])
    assert [m["what"] for m in misses] == ["TP1-TP3 (stopped on the way to TP2)"]
    # The same run without the collision but out of time: the same leg counts.
    assert len(pc.run_indices({**tr, "collision": np.bool_(False)}, 0.05)) == 1
    # A one-target run that collides reaches nothing.
    one = {**tr, "target_index": np.zeros(5, int)}
    assert pc.run_indices(one, 0.05) == []


def test_paired_time_compares_on_the_targets_each_seed_reached():
    from rovernav.envs.position import TEST_BEARINGS_DEG

    rows = []
    # DQN seed 0 reaches only the first two test targets (10 s, 20 s), seed 1 every one
    # (30 s); IPC takes 12 s, 18 s and 40 s on the rest; Villela 50 s everywhere.
    for j, b in enumerate(TEST_BEARINGS_DEG):
        for agent, seed, v in (
            ("dqn", 0, (10.0, 20.0)[j] if j < 2 else float("nan")),
            ("dqn", 1, 30.0),
            ("ipc", 0, (12.0, 18.0)[j] if j < 2 else 40.0),
            ("villela", 0, 50.0),
        ):
            rows.append(_row("one-target", "free", agent, f"time@{b:g}", seed, v))
    text = pc._paired_time(pc.report.group(rows), "free")
    # DQN: mean(15, 30) = 22.5; IPC on the same targets: mean(15, (12 + 18 + 6 * 40) / 8).
    ipc = np.mean([15.0, (12 + 18 + 6 * 40) / 8])
    assert f"DQN 22.50 s vs Villela 50.00 s, IPC {ipc:.2f} s" in text


def _constant(action):
    from rovernav.evaluation.policy import Policy

    a = jax.numpy.asarray(action, jax.numpy.float32)
    return Policy(name="constant", init=lambda key, p: p, act=lambda c, o, s, k: (a * c, c))


def test_each_arena_is_driven_by_its_own_policy():
    # Straight ahead in the free arena, a left turn in place with obstacles: per entry of
    # the arena axis (and again for the two extra entries of the tour without walls).
    env, params, scenes = pc.eval_env(True, 1)
    pp = jax.numpy.ones((2, 1), jax.numpy.float32)  # (arena, P)
    straight, turn = _constant([0.05, 0.0]), _constant([0.0, 0.5])
    both = pc.run_by_arena(env, params, scenes, [straight, turn], pp, 2)
    alone = [pc.run_tests(env, params, scenes, p, pp, 2) for p in (straight, turn)]
    for key in ("steps", "success", "collision", "xy"):
        np.testing.assert_array_equal(both[key][0], alone[0][key][0], err_msg=key)
        np.testing.assert_array_equal(both[key][1], alone[1][key][1], err_msg=key)
    assert not np.array_equal(alone[0]["xy"][1], alone[1]["xy"][1])  # the policies differ
    four = jax.tree.map(lambda a: jax.numpy.concatenate([a, a]), scenes)
    res = pc.run_by_arena(env, params, four, [straight, turn], jax.numpy.ones((4, 1)), 2)
    np.testing.assert_array_equal(res["xy"][2], alone[0]["xy"][0])
    np.testing.assert_array_equal(res["xy"][3], alone[1]["xy"][1])
    # The study gives DDPG mirror-symmetric networks in the free arena, and in the obstacle
    # arena ones gated on the IR ring; DQN plain networks.
    cells = pc.cells(2, False)
    cfg = {(c.agent, c.table): c.agent_config.get("mirror", False) for c in cells}
    gate = {(c.agent, c.table): c.agent_config.get("mirror_gate", False) for c in cells}
    assert cfg[("ddpg", "free")] and not gate[("ddpg", "free")]
    assert cfg[("ddpg", "obstacles")] and gate[("ddpg", "obstacles")]
    assert not cfg[("dqn-khepera", "free")] and not cfg[("dqn-khepera", "obstacles")]
    line = pc.budget_line(False)
    assert "DDPG in the free arena, DDPG in the obstacle arena (where the IR ring" in line
    # ... and DDPG's 4-step critic targets in the obstacle arena only, DQN's 3-step in both.
    n = {(c.agent, c.table): c.agent_config.get("n_step", 1) for c in pc.cells(2, False)}
    assert n[("ddpg", "obstacles")] == 4 and n[("ddpg", "free")] == 1
    assert n[("dqn-khepera", "free")] == 3 and n[("dqn-khepera", "obstacles")] == 3
    assert "n-step targets: DQN 3 in the free arena, DQN 3 in the obstacle arena, DDPG 4" in line
    # ... and every cell's world has the study's IR beams, which the line names too.
    assert all(c.env_params == {"ir_half_angle": 20.0} for c in pc.cells(2, True))
    assert "IR beams of +-20 degrees, 5 rays a sensor" in line
    # ... and DDPG's noise that decays in both arenas, which the report's line names.
    decay = {(c.agent, c.table): c.agent_config.get("noise_final") for c in pc.cells(2, False)}
    assert decay == {
        ("dqn-khepera", "free"): None,
        ("dqn-khepera", "obstacles"): None,
        ("ddpg", "free"): 0.05,
        ("ddpg", "obstacles"): 0.05,
    }
    assert "noise: DDPG in the free arena from 0.3 to 0.05 over the first 75% of" in line
    assert "DDPG in the obstacle arena from 0.3 to 0.05 over the first 75% of" in line


def test_learned_per_target_compares_ddpg_and_dqn_target_by_target():
    from rovernav.envs.position import TEST_BEARINGS_DEG

    rows = []
    # DQN: 20 s on every target but the last two (missed by both seeds); DDPG seed 0 19 s
    # on every target but the last (30 s there), seed 1 25 s on target 0 only.
    n = len(TEST_BEARINGS_DEG)
    for j, b in enumerate(TEST_BEARINGS_DEG):
        q = 20.0 if j < n - 2 else float("nan")
        d0 = 19.0 if j < n - 1 else 30.0
        d1 = 25.0 if j == 0 else float("nan")
        rows += [
            _row("one-target", "obstacles", "dqn", f"time@{b:g}", 0, q),
            _row("one-target", "obstacles", "dqn", f"time@{b:g}", 1, q),
            _row("one-target", "obstacles", "ddpg", f"time@{b:g}", 0, d0),
            _row("one-target", "obstacles", "ddpg", f"time@{b:g}", 1, d1),
        ]
    text = pc._learned_per_target(pc.report.group(rows), "obstacles")
    # Both reached targets 0..n-3: DDPG 22 s on target 0 (19 and 25), 19 s on the others.
    d = (22.0 + 19.0 * (n - 3)) / (n - 2)
    assert f"on the {n - 2} targets both reached: DDPG {d:.2f} s vs DQN 20.00 s" in text
    assert f"DDPG faster on {n - 3} of {n - 2}" in text

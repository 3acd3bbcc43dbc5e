"""The command line as a new user meets it: listings, a tiny run, and bad input."""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from rovernav.cli import main

ENV = "rovernav/Mars-10x10-v0"
TINY = [
    "--set",
    "total_steps=2000",
    "chunk_steps=1000",
    "scene_bank=64",
    "hidden=16",
    "learning_starts=200",
    "buffer_size=2000",
]


def rovernav(*args, cwd=None):
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    return subprocess.run(
        [sys.executable, "-m", "rovernav.cli", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=600,
    )


def snapshot(folder: Path):
    if not folder.exists():
        return None
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "run"
    r = rovernav(
        # TINY split over two --set flags: a repeated flag adds to the first.
        "train",
        ENV,
        "dqn-her",
        "--seeds",
        2,
        "--out",
        out,
        "--episodes",
        50,
        *TINY[:3],
        "--set",
        *TINY[3:],
    )
    assert r.returncode == 0, r.stderr
    assert "greedy evaluation" in r.stdout
    # Not a terminal: one whole line per chunk on stderr instead of a bar cut to 80 columns.
    lines = [x for x in r.stderr.splitlines() if x.startswith(f"dqn-her on {ENV}: chunk ")]
    n = len(lines)  # 2,000 steps in chunks of 1,000
    assert n >= 2 and [x.split("chunk ")[1].split(",")[0] for x in lines] == [
        f"{i}/{n}" for i in range(1, n + 1)
    ], r.stderr
    assert "train success" in lines[-1] and "…" not in r.stderr
    return out


def test_repeated_list_flags_are_merged():
    from rovernav.cli import _merge_repeated

    argv = ["train", "E", "A", "--set", "a=1", "--env-set", "x=1", "--seeds", "2"]
    argv += ["--set", "b=2", "c=3", "--env-set=y=2"]
    assert _merge_repeated(argv) == [
        "train",
        "E",
        "A",
        "--set",
        "a=1",
        "b=2",
        "c=3",
        "--env-set",
        "x=1",
        "y=2",
        "--seeds",
        "2",
    ]
    assert _merge_repeated(["--set=a=1", "--set", "b=2"]) == ["--set", "a=1", "b=2"]


def test_list_json():
    r = rovernav("list", "--json")
    assert r.returncode == 0
    d = json.loads(r.stdout)
    assert set(d) == {"envs", "agents", "controllers", "studies"}
    assert ENV in d["envs"] and "dqn-her" in d["agents"] and "astar" in d["controllers"]
    assert "gdh-dqn" in d["agents"] and "gdh-dqn" in d["studies"]


def test_list_table_prints_every_name_whole(cli_main):
    # Not a terminal: rich lays the tables out 80 columns wide, where a plain column of the
    # longest env id was cut to "rovernav/KheperaPositionConti…". Names are what a user
    # copies into a command; only the descriptions may wrap.
    from rovernav.agents import AGENTS
    from rovernav.cli import STUDIES
    from rovernav.controllers import CONTROLLERS
    from rovernav.envs.gym import ENV_SPECS

    code, out, _ = cli_main("list")
    assert code == 0 and "…" not in out
    cells = {c.strip() for line in out.splitlines() for c in line.split("│")}
    for name in [*ENV_SPECS, *AGENTS, *CONTROLLERS, *STUDIES]:
        assert name in cells, name


def test_help_on_every_command(capsys):
    # In this process (an interpreter start per command costs more than the help itself);
    # `rovernav list --json` above and the run fixture go through a real process start.
    # The usage line names the positional arguments as the README does, not "STR STR".
    usage = {
        "list": "",
        "train": "ENV AGENT",
        "eval": "",
        "compare": "RUN_A [RUN_B]",
        "render": "",
        "plot": "RUN [RUN ...]",
        "reproduce": "STUDY",
    }
    for cmd, names in usage.items():
        capsys.readouterr()
        with pytest.raises(SystemExit) as e:
            main([cmd, "--help"])
        assert e.value.code in (0, None), cmd
        first = capsys.readouterr().out.splitlines()[0]
        assert first.startswith(f"usage: rovernav {cmd} ") and names in first, first
        assert "STR" not in first, first


def test_train_writes_the_run(run_dir):
    names = {p.name for p in run_dir.iterdir()}
    assert {"config.json", "metrics.csv", "checkpoint.npz", "summary.json"} <= names
    s = json.loads((run_dir / "summary.json").read_text())
    assert [p["seed"] for p in s["per_seed"]] == [0, 1]
    keys = {"success_rate", "collision_rate", "timeout_rate", "mean_steps", "spl", "episodes"}
    assert keys <= set(s["mean"]) and keys <= set(s["per_seed"][0])
    assert s["wall_clock_s"] > 0
    # The final evaluation by trip length (10-step bins), both seeds' episodes pooled.
    bins = s["by_path_length"]
    n = s["mean"]["episodes"]
    assert sum(b["episodes"] for b in bins) == n
    assert all(b["path_length"][0] % 10 == 0 for b in bins)
    pooled = sum(b["success_rate"] * b["episodes"] for b in bins) / n
    assert pooled == pytest.approx(s["mean"]["success_rate"])
    # ... and episode by episode, each seed on the same scenes (the same shortest paths).
    from rovernav.agents.common.driver import load_eval_episodes

    ep = load_eval_episodes(run_dir / "eval_episodes.npz")
    assert ep["success"].shape == (2, 50) and (ep["shortest"][0] == ep["shortest"][1]).all()
    for p in s["per_seed"]:
        assert ep["success"][p["seed"]].mean() == pytest.approx(p["success_rate"])
        assert ep["timeout"][p["seed"]].mean() == pytest.approx(p["timeout_rate"])
    cfg = json.loads((run_dir / "config.json").read_text())["agent_config"]
    assert (cfg["total_steps"], cfg["hidden"], cfg["buffer_size"]) == (2000, [16], 2000)
    rows = (run_dir / "metrics.csv").read_text().splitlines()
    assert rows[0].startswith("chunk,env_steps,seed,episodes,success_rate")
    assert len(rows) == 1 + 2 * 2


def test_eval_run_and_controller_json(run_dir):
    r = rovernav("eval", "--run", run_dir, "--episodes", 30, "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    for k in ("success_rate", "collision_rate", "timeout_rate", "mean_steps", "spl", "episodes"):
        assert k in d
    r = rovernav("eval", "--env", ENV, "--controller", "astar", "--episodes", 50, "--json")
    d = json.loads(r.stdout)
    assert d["success_rate"] == 1.0 and d["spl"] == 1.0 and d["episodes"] == 50


def test_eval_of_seeds_gives_each_seed_and_the_ci_of_the_mean(run_dir, cli_main):
    code, out, err = cli_main("eval", "--run", run_dir, "--episodes", 30, "--json")
    assert code == 0, err
    d = json.loads(out)
    assert [p["seed"] for p in d["per_seed"]] == [0, 1]
    for k in ("success_rate", "collision_rate", "timeout_rate"):
        a, b = (p[k] for p in d["per_seed"])
        lo, hi = d["ci95"][k]
        assert d[k] == pytest.approx((a + b) / 2) and lo <= d[k] <= hi, k
    code, out, _ = cli_main("eval", "--run", run_dir, "--episodes", 30)
    lines = out.splitlines()
    for name in ("seed 0", "seed 1", "mean"):
        assert any(line.startswith(f"│ {name} ") for line in lines), name
    assert "95 % CI of the mean over 2 seeds" in out


def test_eval_by_path_length(run_dir, cli_main):
    code, out, err = cli_main(
        "eval", "--env", ENV, "--controller", "astar", "--episodes", 50,
        "--by-path-length", 4, "--json",
    )  # fmt: skip
    assert code == 0, err
    bins = json.loads(out)["by_path_length"]
    assert sum(b["episodes"] for b in bins) == 50
    for b in bins:
        lo, hi = b["path_length"]
        assert hi - lo == 4 and lo % 4 == 0
        # A* takes the shortest path: its steps fall in the bin's own range.
        assert b["success_rate"] == 1.0 and lo <= b["mean_steps"] < hi, b
    # A run's seeds meet the same scenes: the bins pool both seeds' episodes, and their
    # weighted success is the mean of the seeds' rates.
    code, out, err = cli_main(
        "eval", "--run", run_dir, "--episodes", 30, "--by-path-length", 5, "--json"
    )
    assert code == 0, err
    d = json.loads(out)
    bins = d["by_path_length"]
    assert sum(b["episodes"] for b in bins) == 60
    pooled = sum(b["success_rate"] * b["episodes"] for b in bins) / 60
    assert pooled == pytest.approx(d["success_rate"])
    code, out, _ = cli_main("eval", "--run", run_dir, "--episodes", 30, "--by-path-length", 5)
    assert code == 0 and "by shortest path" in out
    for b in bins:  # the table has a row per bin, named by its range of steps
        lo, hi = b["path_length"]
        assert f"│ {lo}-{hi - 1} " in out, out


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--env", ENV, "--controller", "astar", "--by-path-length", 0], "must be >= 1 step"),
        (
            ["--env", "rovernav/KheperaPositionContinuous-v0", "--controller", "ipc",
             "--by-path-length", 10],
            "has no shortest path (only the Mars ids do)",
        ),
    ],
)  # fmt: skip
def test_eval_by_path_length_refuses(cli_main, args, needle):
    code, out, err = cli_main("eval", *args)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and needle in err, err


def test_compare_a_run_with_its_copy_and_with_a_star(run_dir, tmp_path, cli_main):
    import shutil

    twin = tmp_path / "twin"
    shutil.copytree(run_dir, twin)
    code, out, err = cli_main("compare", run_dir, twin, "--episodes", 30, "--json")
    assert code == 0, err
    d = json.loads(out)
    assert (d["a"], d["b"]) == (f"dqn-her ({run_dir.name})", "dqn-her (twin)")
    assert d["episodes"] == 30 and d["seeds"] == [2, 2]
    _, ev, _ = cli_main("eval", "--run", run_dir, "--episodes", 30, "--json")
    ev = json.loads(ev)
    for k, m in d["metrics"].items():
        # The same policies on the same scenes: equal means, a difference of 0 inside its
        # CI, equal odds, and every scene tied.
        assert m["a"] == m["b"] == pytest.approx(ev[k]), k
        assert m["difference"] == 0 and m["ci_low"] <= 0 <= m["ci_high"], k
        assert m["p_a_better"] == 0.5, k
    assert d["scenes"] == {"a_better": 0, "b_better": 0, "tied": 30}
    code, out, err = cli_main(
        "compare", run_dir, "--controller", "astar", "--episodes", 30, "--json"
    )
    assert code == 0, err
    d = json.loads(out)
    s = d["metrics"]["success_rate"]
    assert d["b"] == "astar" and d["seeds"] == [2, 1]
    assert s["b"] == 1.0 and d["metrics"]["spl"]["b"] == 1.0
    assert s["a"] == pytest.approx(ev["success_rate"]) and s["difference"] == pytest.approx(
        ev["success_rate"] - 1.0
    )
    code, out, err = cli_main("compare", run_dir, twin, "--episodes", 30)
    assert code == 0, err
    assert "the same 30 fresh scenes" in out and "│ success " in out and "tied 30" in out


def test_compare_refuses_with_one_line(run_dir, tmp_path, cli_main):
    import shutil

    other = tmp_path / "denser"
    shutil.copytree(run_dir, other)
    cfg = json.loads((other / "config.json").read_text())
    cfg["env_params"] = {**cfg["env_params"], "density": 0.3}
    (other / "config.json").write_text(json.dumps(cfg))
    before = {p: p.read_bytes() for p in sorted(other.rglob("*")) if p.is_file()}
    for args, needle in [
        ([run_dir], "name two run folders to compare, got 1"),
        ([run_dir, run_dir, run_dir], "got 3"),
        ([run_dir, run_dir, "--controller", "astar"], "name one run folder with --controller"),
        ([run_dir, run_dir, "--episodes", 0], "--episodes must be >= 1"),
        ([run_dir, other], "trained on different envs"),
        ([run_dir, "--controller", "nonsense"], "nonsense"),
        ([run_dir, tmp_path / "nothing"], "is not a rovernav run"),
    ]:
        code, out, err = cli_main("compare", *args)
        assert code == 2 and out == "", args
        assert err.startswith("rovernav: error: ") and err.count("\n") == 1, err
        assert needle in err, (args, err)
    assert before == {p: p.read_bytes() for p in sorted(other.rglob("*")) if p.is_file()}


def test_seed_cis_by_hand():
    from rovernav.cli import seed_cis

    def seeds(*success):
        keys = ("collision_rate", "timeout_rate", "spl")
        return [{"success_rate": v, **dict.fromkeys(keys, 0.5)} for v in success]

    # A bootstrap resample of 2 seeds has mean a, (a + b) / 2 or b with chances 1/4, 1/2,
    # 1/4: the 2.5 and 97.5 percentiles are a and b. Of 3 seeds 0, 0.5, 1: mean 0 (or 1)
    # has chance 1/27 > 2.5 %, so again the extremes.
    assert seed_cis(seeds(0.2, 0.6))["success_rate"] == pytest.approx([0.2, 0.6])
    assert seed_cis(seeds(0.0, 0.5, 1.0))["success_rate"] == pytest.approx([0.0, 1.0])
    assert seed_cis(seeds(0.2, 0.6))["spl"] == pytest.approx([0.5, 0.5])
    assert seed_cis(seeds(0.7)) == {}  # one seed: no spread to report


def test_render_tour_and_target_drive_the_papers_test_runs(tmp_path, cli_main):
    import imageio.v3 as iio

    out = tmp_path / "tour.gif"
    env = "rovernav/KheperaPositionContinuous-v0"
    args = ["render", "--env", env, "--controller", "ipc", "--out", out]
    code, text, err = cli_main(*args, "--tour")
    assert code == 0, err
    # IPC finishes the tour (the study's three-target table); a plain episode has one target.
    assert "success" in text
    n_tour = iio.imread(out, index=None).shape[0]
    code, _, err = cli_main(*args, "--overwrite")
    assert code == 0, err
    assert n_tour > 2 * iio.imread(out, index=None).shape[0]
    code, _, err = cli_main(
        "render", "--env", ENV, "--controller", "astar", "--tour", "--out", tmp_path / "m.gif"
    )
    assert code == 2 and "--tour is for the Khepera" in err and not (tmp_path / "m.gif").exists()
    # --target B: the single-target test run to the target at B degrees, the one `rovernav
    # eval` times (IPC at 90 degrees: its time there, step for step).
    code, text, err = cli_main(*args, "--target", "90", "--overwrite")
    assert code == 0, err
    steps = int(re.search(r"success in (\d+) steps", text).group(1))
    code, js, err = cli_main(
        "eval", "--env", env, "--controller", "ipc", "--episodes", "1", "--json"
    )
    assert code == 0, err
    at = json.loads(js)["test_targets"]["per_seed"][0]["targets"]
    assert steps * 0.05 == pytest.approx(next(t["time"] for t in at if t["bearing_deg"] == 90))
    before = out.read_bytes()
    for extra, needle in [
        (["--target", "30", "--overwrite"], "--target must be a test target's bearing (178, 135"),
        (["--target", "90", "--tour", "--overwrite"], "--target and --tour are two"),
    ]:
        code, _, err = cli_main(*args, *extra)
        assert code == 2 and needle in err and err.count("\n") == 1, err
    assert out.read_bytes() == before
    mars = ["render", "--env", ENV, "--controller", "astar", "--out", tmp_path / "m.gif"]
    code, _, err = cli_main(*mars, "--target", "0")
    assert code == 2 and "--target is for the Khepera" in err and not (tmp_path / "m.gif").exists()


def test_render_gif(run_dir, tmp_path, cli_main):
    import imageio.v3 as iio

    # The run is rendered as a command; the controllers through ``rovernav.cli.main`` in
    # this process (the same code after the process start, which costs seconds a case).
    for i, args in enumerate(
        (
            ["--run", run_dir],
            ["--env", ENV, "--controller", "astar"],
            ["--env", "rovernav/Mars-10x10-MultiGoal-v0", "--controller", "astar"],
            ["--env", "rovernav/KheperaPositionContinuous-v0", "--controller", "ipc"],
        )
    ):
        out = tmp_path / f"ep{i}.gif"  # a new file each time (an existing one is refused)
        if args[0] == "--run":
            r = rovernav("render", *args, "--out", out)
            assert r.returncode == 0, (args, r.stderr)
        else:
            code, stdout, stderr = cli_main("render", *args, "--out", out)
            assert code in (0, None), (args, stderr)
            # The controllers reach their goals (the fixture's tiny run need not).
            assert "success" in stdout, stdout
        frames = iio.imread(out, index=None)
        assert frames.ndim == 4 and frames.shape[0] >= 2 and frames.shape[-1] in (3, 4)


BAD = [
    (["train", "rovernav/Nope-v0", "dqn"], "unknown env id"),
    (["train", ENV, "ppo-lstm"], "unknown agent"),
    (["train", ENV, "dqn", "--density", "1.0"], "density"),
    (["train", ENV, "dqn", "--density", "-0.2"], "density"),
    (["train", ENV, "dqn", "--steps", "0"], "--steps"),
    (["train", ENV, "dqn", "--steps", "-5"], "--steps"),
    (["train", ENV, "dqn", "--set", "learning_rat=0.1"], "unknown config key 'learning_rat'"),
    (["train", ENV, "dqn", "--seeds", "0"], "--seeds"),
    # A constructor argument is not a runtime parameter: another id makes that env.
    (["train", ENV, "dqn", "--env-set", "height=15"], "'height' is fixed by the env id"),
    # A value of the wrong kind: the key and the type in words, not ``<class 'float'>``.
    (["train", ENV, "dqn", "--set", "lr=fast"], "config key 'lr': cannot use 'fast' as float"),
    (["train", ENV, "dqn", "--set", "hidden=64,wide"], "cannot use '64,wide' as tuple of int"),
    (["train", ENV, "dqn", "--set", "double_dqn=maybe"], "'maybe' as bool"),
    (
        ["train", ENV, "dqn", "--set", "compute_dtype=float16"],
        "cannot use 'float16' as one of 'float32', 'bfloat16'",
    ),
    (["train", ENV, "dqn", "--set", "mirror=true"], "needs a mirror-symmetric env"),
    (["train", "rovernav/KheperaPositionContinuous-v0", "ddpg", "--set", "n_step=0"], "n_step"),
    (["train", ENV, "dqn-her", "--set", "n_step=2"], "n_step > 1 needs variant 'dqn', not 'her'"),
    (
        [
            "train",
            "rovernav/KheperaPositionContinuous-Obstacles-v0",
            "ddpg",
            "--set",
            "mirror=true",
        ],
        "mirror_gate=true asks for",
    ),
    (["train", ENV, "dqn", "--set", "mirror=true", "mirror_gate=true"], "sensor-gated reflection"),
    (["train", "rovernav/KheperaPosition-v0", "dqn", "--set", "mirror_gate=true"], "needs mirror"),
    (
        ["train", "rovernav/KheperaPositionContinuous-v0", "ddpg", "--set", "critic_form=v"],
        "critic",
    ),
    (["train", "rovernav/KheperaPositionContinuous-v0", "dqn-khepera"], "discrete action space"),
    (
        ["train", "rovernav/KheperaPosition-v0", "dqn", "--env-set", "ir_half_angle=90"],
        "ir_half_angle must be in [0, 90) degrees, got 90.0",
    ),
    (
        ["render", "--run", "runs/a", "--env-set", "ir_half_angle=20", "--out", "x.gif"],
        "--env-set goes with --env; a --run is rendered on its own env",
    ),
    (["train", ENV, "dqn", "--bogus"], "Unrecognized"),
    # A flag's value of the wrong type: the flag, the type in words and the value, whole.
    (
        ["train", ENV, "dqn", "--steps", "1e5"],
        "--steps takes a whole number, got '1e5' (write 100000)",
    ),
    (["train", ENV, "dqn", "--seeds", "two"], "--seeds takes a whole number, got 'two'"),
    (["train", ENV, "dqn", "--density", "high"], "--density takes a number, got 'high'"),
    (
        ["eval", "--env", ENV, "--controller", "astar", "--episodes", "1.5"],
        "--episodes takes a whole number, got '1.5'",
    ),
    # tyro's missing and unknown names, without the help text after them.
    (["train", ENV], "rovernav train needs AGENT (see rovernav train --help)"),
    (["render", "--env", ENV, "--controller", "astar"], "rovernav render needs --out PATH"),
    (["train", ENV, "dqn", "--steps"], "--steps needs a value"),
    # Near names of this command only (tyro suggests render's --seed as well).
    (["train", ENV, "dqn", "--sed", "3"], "Unrecognized options --sed, 3 (did you mean --seeds?)"),
    (["trian", ENV, "dqn"], "unknown command 'trian' (commands: list, train, eval,"),
    # A run folder given bare, as `plot` and `compare` take theirs: the flag it needs.
    (["eval", "runs/a"], "option runs/a (rovernav eval takes a run folder as --run runs/a)"),
    (["render", "runs/a", "--out", "x.gif"], "(rovernav render takes a run folder as --run"),
    # Another command's option: which commands take it.
    (["eval", "--run", "r", "--seed", "3"], "rovernav eval takes no --seed (rovernav render does;"),
    (
        ["eval", "--env", ENV, "--controller", "astar", "--overwrite"],
        "takes no --overwrite (rovernav plot and rovernav render do; see rovernav eval --help)",
    ),
    (["eval", "--env", ENV, "--controller", "teleport"], "unknown controller"),
    (["eval", "--env", ENV, "--controller", "ipc"], "drives the Khepera position envs"),
    (["eval", "--env", "rovernav/KheperaPosition-v0", "--controller", "villela"], "discrete"),
    (
        [
            "render",
            "--env",
            "rovernav/KheperaPositionContinuous-v0",
            "--controller",
            "astar",
            "--out",
            "x.gif",
        ],
        "plans on the Mars grid envs",
    ),
    (["eval", "--run", "/nonexistent/run"], "not a rovernav run"),
    (["render", "--env", ENV, "--controller", "astar", "--out", "x.mp4"], ".gif"),
]


def _bad_input_case(tmp_path, args):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    full = [*args, "--out", out] if args[0] == "train" else args
    return out, snapshot(out), [str(a) for a in full]


@pytest.mark.parametrize("args, needle", BAD)
def test_bad_input_one_line_exit_2(args, needle, tmp_path, monkeypatch, cli_main):
    # ``rovernav.cli.main`` in this process, from the folder a user would be in: the same
    # checks and message as the command (a process start per case would be most of the
    # time); the cases below also go through a real process start.
    out, before, full = _bad_input_case(tmp_path, args)
    monkeypatch.chdir(tmp_path)
    code, _, err = cli_main(*full)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert needle in lines[0] and "Traceback" not in err
    assert snapshot(out) == before


#: An unknown id, an unknown config key, an argument tyro refuses.
AS_COMMAND = ["unknown env id", "unknown config key 'learning_rat'", "Unrecognized"]


@pytest.mark.parametrize("needle", AS_COMMAND)
def test_bad_input_as_a_command(needle, tmp_path):
    (args,) = [a for a, n in BAD if n == needle]
    out, before, full = _bad_input_case(tmp_path, args)
    r = rovernav(*full, cwd=tmp_path)
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert needle in lines[0] and "Traceback" not in r.stderr
    assert snapshot(out) == before


def test_map_too_small_for_start_and_goal(tmp_path):
    # A 10x10 map cannot hold a start-goal distance of 30 (its longest path is 18).
    out = tmp_path / "o"
    for cmd in (
        ["train", ENV, "dqn", "--env-set", "min_goal_dist=30", "--out", out],
        ["eval", "--env", ENV, "--controller", "astar", "--env-set", "min_goal_dist=30"],
    ):
        r = rovernav(*cmd)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
        assert "too small" in r.stderr
    assert not out.exists()


def test_resume_refuses_corrupt_checkpoint_and_keeps_folder(run_dir, tmp_path):
    import shutil

    copy = tmp_path / "run"
    shutil.copytree(run_dir, copy)
    ck = copy / "checkpoint.npz"
    ck.write_bytes(ck.read_bytes()[:1000])
    before = snapshot(copy)
    r = rovernav("train", ENV, "dqn-her", "--out", copy, "--resume", "--seeds", 2, *TINY)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "corrupt" in r.stderr
    assert snapshot(copy) == before


def test_train_refuses_a_used_folder(run_dir):
    before = snapshot(run_dir)
    r = rovernav("train", ENV, "dqn-her", "--out", run_dir, *TINY)
    assert r.returncode == 2 and "not empty" in r.stderr
    assert snapshot(run_dir) == before


def test_unknown_config_key_in_file(tmp_path):
    cfg = tmp_path / "cfg.json"
    cfg.write_text(json.dumps({"gamma": 0.9, "warp_speed": 9}))
    out = tmp_path / "o"
    r = rovernav("train", ENV, "dqn", "--config", cfg, "--out", out)
    assert r.returncode == 2 and "unknown config key 'warp_speed'" in r.stderr
    assert not out.exists()


def test_an_output_path_that_cannot_be_written_is_one_line(tmp_path, monkeypatch, cli_main):
    monkeypatch.chdir(tmp_path)  # in this process, as test_bad_input_one_line_exit_2
    f = tmp_path / "notes.txt"
    f.write_text("mine")
    (tmp_path / "d.gif").mkdir()
    for args, needle in [
        (["train", ENV, "dqn", "--out", f], "is a file, not a folder"),
        (["train", ENV, "dqn", "--out", f / "run"], "is a file, not a folder"),
        (["reproduce", "gdh-dqn", "--quick", "--out", f], "is a file, not a folder"),
        (["render", "--env", ENV, "--controller", "astar", "--out", tmp_path / "d.gif"], "folder"),
        (["render", "--env", ENV, "--controller", "astar", "--out", f / "x.gif"], "a file"),
    ]:
        code, _, err = cli_main(*args)
        lines = err.strip().splitlines()
        assert code == 2 and len(lines) == 1 and needle in lines[0], (args, err)
    assert f.read_text() == "mine" and not any((tmp_path / "d.gif").iterdir())

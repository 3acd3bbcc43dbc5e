"""The CLI against damaged run folders, conflicting --resume options, files it writes
(GIF timing, PNG frames) and values that used to pass unchecked. In-process
(``rovernav.cli.main``) to keep the many cases cheap; each checks the exit code, that the
error is one line, and that no file in the folder changed."""

import json
import shutil
import threading
from functools import partial
from http.server import HTTPServer, SimpleHTTPRequestHandler

import numpy as np
import pytest

from rovernav.cli import main
from tests.conftest import run_main
from tests.test_cli import ENV, TINY


def run_cli(capsys, *args):
    """``rovernav ARGS`` in this process (``conftest.run_main``): (exit code, stderr lines)."""
    code, _, err = run_main(capsys, *args)
    return code, err.strip().splitlines()


def snapshot(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("files") / "run"
    code = main(
        ["train", ENV, "dqn-her", "--seeds", "2", "--out", str(out)]
        + ["--episodes", "20", "--quiet", *TINY]
    )
    assert code == 0
    return out


@pytest.fixture
def copy(run_dir, tmp_path):
    dst = tmp_path / "run"
    shutil.copytree(run_dir, dst)
    return dst


def refused(capsys, folder, args, needle):
    before = snapshot(folder)
    code, err = run_cli(capsys, *args)
    assert code == 2 and len(err) == 1, err
    assert needle in err[0], err
    assert snapshot(folder) == before


@pytest.mark.parametrize(
    "content, needle",
    [
        ("{bad", "not JSON"),
        ("[1, 2]", "not a JSON object"),
        ('{"foo": 1}', "unexpected keyword argument 'foo'"),
        ('{"env_id": "rovernav/Mars-10x10-v0", "agent": "dqn-her", "seeds": "two"}', "'seeds'"),
    ],
)
def test_corrupt_config_json(capsys, copy, content, needle):
    (copy / "config.json").write_text(content)
    refused(capsys, copy, ["train", ENV, "dqn-her", "--out", copy, "--resume"], needle)
    refused(capsys, copy, ["eval", "--run", copy], needle)


@pytest.mark.parametrize(
    "damage, needle",
    [
        (lambda t: t.replace("chunk,", "chonk,", 1), "header"),
        (lambda t: t + "abc,1,2,3,4,5,6,7,8,9,10\n", "invalid literal"),
        (lambda t: t + "1,2\n", "fields"),
        (lambda t: t + "1,2,3,4,5,6,7,8,9,10,11,12\n", "fields"),
    ],
)
def test_corrupt_metrics_on_resume(capsys, copy, damage, needle):
    m = copy / "metrics.csv"
    m.write_text(damage(m.read_text()))
    refused(capsys, copy, ["train", ENV, "dqn-her", "--out", copy, "--resume"], needle)


def test_corrupt_curve_on_resume_leaves_metrics_alone(capsys, copy):
    # metrics.csv was rewritten before curve.npz was read: every file is checked first now.
    c = copy / "curve.npz"
    c.write_bytes(c.read_bytes()[:100])
    refused(capsys, copy, ["train", ENV, "dqn-her", "--out", copy, "--resume"], "curve")


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--seeds", "5"], "has seeds 2, not 5"),
        (["--episodes", "7"], "has episodes 20, not 7"),
        (["--density", "0.4"], "density=0.4 conflicts"),
        (["--env-set", "max_steps=30"], "max_steps=30 conflicts"),
        (["--set", "hidden=32"], "hidden=(32,) conflicts"),
    ],
)
def test_resume_refuses_options_that_differ_from_the_run(capsys, copy, extra, needle):
    refused(capsys, copy, ["train", ENV, "dqn-her", "--out", copy, "--resume", *extra], needle)


def test_resume_accepts_options_equal_to_the_run(capsys, copy):
    # The run is finished: resuming it with its own options trains nothing more.
    code, err = run_cli(
        capsys,
        *["train", ENV, "dqn-her", "--out", copy, "--resume", "--seeds", "2"],
        *["--episodes", "20", "--density", "0.25", "--quiet"],
    )
    assert code == 0, err


def test_a_run_folder_has_one_writer_at_a_time(capsys, copy, tmp_path):
    from rovernav._folder_lock import FolderLock

    busy = "is in use: another rovernav process is training into it"
    empty = tmp_path / "new"
    empty.mkdir()
    with FolderLock() as held, FolderLock() as held_new:
        held.acquire(copy)  # as the process that trains into it would
        held_new.acquire(empty)
        refused(capsys, copy, ["train", ENV, "dqn-her", "--out", copy, "--resume"], busy)
        code, err = run_cli(capsys, "train", ENV, "dqn", "--out", empty, *TINY)
        assert code == 2 and len(err) == 1 and busy in err[0], err
        assert not any(empty.iterdir())
    # Given back (as at the end of that process), the finished run resumes to its end.
    code, err = run_cli(capsys, "train", ENV, "dqn-her", "--out", copy, "--resume", "--quiet")
    assert code == 0, err


def test_eval_run_refuses_env_options(capsys, copy):
    refused(capsys, copy, ["eval", "--run", copy, "--density", "0.4"], "go with --env")
    # An --env other than the run's was ignored once (the run's own env was evaluated).
    other = "rovernav/Mars-20x20-v0"
    said = f"--env {other} is not the env of the run in {copy} ({ENV})"
    refused(capsys, copy, ["eval", "--run", copy, "--env", other], said)
    gif = copy.parent / "episode.gif"
    refused(capsys, copy, ["render", "--run", copy, "--env", other, "--out", gif], said)
    assert not gif.exists()
    # The run's own id beside it is no contradiction.
    code, err = run_cli(capsys, "eval", "--run", copy, "--env", ENV, "--episodes", "4")
    assert code == 0, err


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--config", "{c}/list.json"], "must hold a JSON object, not an array"),
        (["--config", "{c}/num.json"], "must hold a JSON object, not a number"),
        (["--env-set", "bank=1"], "'bank' is internal"),
        (["--env-set", "reward_goal=nan"], "must be finite"),
        (["--env-set", "reward_step=-inf"], "must be finite"),
        (["--set", "hidden="], "hidden needs one or more widths"),
        (["--set", "learning_starts=-1"], "learning_starts must be >= 0"),
        (["--set", "batch_size=5000", "buffer_size=1000"], "batch_size (5000) must be at most"),
    ],
)
def test_values_that_used_to_pass(capsys, tmp_path, args, needle):
    (tmp_path / "list.json").write_text("[1, 2]")
    (tmp_path / "num.json").write_text("5")
    out = tmp_path / "out"
    args = [a.format(c=tmp_path) for a in args]
    code, err = run_cli(capsys, "train", ENV, "dqn", "--out", out, *args)
    assert code == 2 and len(err) == 1 and needle in err[0], err
    assert not out.exists()


def test_gif_frames_last_one_over_fps_seconds(capsys, tmp_path):
    from PIL import Image

    for fps, ms in [(4, 250), (10, 100), (2.5, 400)]:
        gif = tmp_path / f"a{fps}.gif"
        code, err = run_cli(
            capsys, "render", "--env", ENV, "--controller", "astar", "--out", gif, "--fps", fps
        )
        assert code == 0, err
        with Image.open(gif) as im:
            durations = []
            for i in range(im.n_frames):
                im.seek(i)
                durations.append(im.info["duration"])
        # Pillow merges identical consecutive frames, adding their durations up.
        assert durations and all(d > 0 and d % ms == 0 for d in durations), durations
        assert durations.count(ms) >= len(durations) - 2


@pytest.mark.parametrize("fps", ["0", "-1", "nan", "0.0001", "1e-310", "1000"])
def test_render_refuses_bad_fps(capsys, tmp_path, fps):
    gif = tmp_path / "a.gif"
    code, err = run_cli(
        capsys, "render", "--env", ENV, "--controller", "astar", "--out", gif, "--fps", fps
    )
    assert code == 2 and len(err) == 1 and "--fps" in err[0], err
    assert not gif.exists()


def test_render_png_frames(capsys, tmp_path):
    import imageio.v3 as iio

    folder = tmp_path / "frames"
    gif = tmp_path / "ep.gif"
    base = ["render", "--env", ENV, "--controller", "astar"]
    assert run_cli(capsys, *base, "--out", folder)[0] == 0
    assert run_cli(capsys, *base, "--out", gif)[0] == 0
    names = sorted(p.name for p in folder.iterdir())
    frames = iio.imread(gif, index=None)
    # One PNG per frame, the GIF's frames in order (A* on this scene: no repeated frame).
    assert names == [f"frame-{i:04d}.png" for i in range(len(names))]
    assert len(names) == frames.shape[0] >= 2
    for i in (0, len(names) - 1):
        assert np.array_equal(iio.imread(folder / names[i])[..., :3], frames[i][..., :3])
    # A folder that holds something is not written into, nor a GIF replaced unasked.
    refused(capsys, folder, [*base, "--out", folder], "not empty")
    gif.write_bytes(b"mine")
    code, err = run_cli(capsys, *base, "--out", gif)
    assert code == 2 and len(err) == 1 and f"--out {gif} exists" in err[0], err
    assert gif.read_bytes() == b"mine"
    assert run_cli(capsys, *base, "--out", gif, "--overwrite")[0] == 0
    assert np.array_equal(iio.imread(gif, index=None), frames)


def test_reproduce_refuses_a_finished_cell_with_a_corrupt_summary(capsys, tmp_path):
    from rovernav.experiments.gdh_dqn import NAME, cells

    out = tmp_path / "study"
    cell = cells(2, True)[0]
    cdir = out / "cells" / cell.name
    cdir.mkdir(parents=True)
    (out / "study.json").write_text(json.dumps({"study": NAME, "quick": True, "seeds": 2}))
    (cdir / "config.json").write_text(json.dumps(cell.run_config().to_json()))
    (cdir / "summary.json").write_text("{garbage")
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    code, err = run_cli(capsys, "reproduce", "gdh-dqn", "--quick", "--out", out)
    assert code == 2 and len(err) == 1 and "not a run summary" in err[0], err
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before


@pytest.fixture
def http_port():
    """A plain HTTP server on a free local port: it accepts TCP but is no Ray head."""

    class Quiet(SimpleHTTPRequestHandler):
        def log_message(self, *args):  # the request log would go to our stderr
            pass

    server = HTTPServer(("127.0.0.1", 0), partial(Quiet, directory="/nonexistent"))
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield server.server_address[1]
    server.shutdown()


@pytest.mark.parametrize("study", ["gdh-dqn", "position-control"])
def test_ray_address_that_is_not_a_ray_head(capsys, tmp_path, http_port, study):
    # Before: the TCP check passed and ray.init waited for minutes (measured: > 10 min).
    pytest.importorskip("grpc")
    out = tmp_path / "study"
    code, err = run_cli(
        capsys, "reproduce", study, "--quick", "--ray", f"127.0.0.1:{http_port}", "--out", out
    )
    assert code == 2 and len(err) == 1 and "not as a Ray cluster's head" in err[0], err
    assert not out.exists()


def fake_run(folder, counts, env=ENV, agent="dqn-her"):
    """A run folder with a hand-made training curve (per block: episodes, successes, ...)."""
    folder.mkdir(parents=True)
    rc = {"env_id": env, "agent": agent, "seeds": len(counts["episodes"])}
    (folder / "config.json").write_text(json.dumps(rc))
    np.savez(folder / "curve.npz", **{k: np.asarray(v, np.int32) for k, v in counts.items()})
    return folder


def test_plot_curves_of_runs(capsys, tmp_path):
    import imageio.v3 as iio

    # Seed 0: 6 episodes, outcomes S C S S T S (one block each); seed 1: 2 blocks of 3
    # episodes, listed success, collision, timeout within a block: S S C, then S T T.
    # Window 3, last points: success (S T S) 2/3 and (S T T) 1/3, mean 0.5; collision 0
    # and 0. Window 6: timeout 1/6 and 2/6, mean 0.25.
    counts = {
        "episodes": [[1, 1, 1, 1, 1, 1], [3, 0, 0, 3, 0, 0]],
        "successes": [[1, 0, 1, 1, 0, 1], [2, 0, 0, 1, 0, 0]],
        "collisions": [[0, 1, 0, 0, 0, 0], [1, 0, 0, 0, 0, 0]],
        "timeouts": [[0, 0, 0, 0, 1, 0], [0, 0, 0, 2, 0, 0]],
    }
    a = fake_run(tmp_path / "a", counts)
    b = fake_run(tmp_path / "b", counts, agent="dqn-shape")
    png = tmp_path / "c.png"
    code, err = run_cli(capsys, "plot", a, b, "--out", png, "--window", 3)
    assert code == 0, err
    assert iio.imread(png).ndim == 3
    # The PNG written is not replaced without --overwrite.
    kept = png.read_bytes()
    code, err = run_cli(capsys, "plot", a, "--out", png, "--window", 3)
    assert code == 2 and len(err) == 1 and "exists" in err[0] and "--overwrite" in err[0], err
    assert png.read_bytes() == kept
    again = ["plot", str(a), "--out", str(png), "--overwrite"]
    assert main([*again, "--window", "3"]) == 0
    assert "last success rate 0.500" in capsys.readouterr().out
    assert main([*again, "--window", "3", "--metric", "collision"]) == 0
    assert "last collision rate 0.000" in capsys.readouterr().out
    assert main([*again, "--window", "6", "--metric", "timeout"]) == 0
    assert "last timeout rate 0.250" in capsys.readouterr().out

    png.unlink()
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "config.json").write_text((a / "config.json").read_text())
    for args, needle in [
        ([a, "--out", tmp_path / "c.jpg"], "must name a .png"),
        ([a, "--out", png, "--window", 7], "fewer than --window 7"),
        ([a, "--out", png, "--window", 0], "--window must be >= 1"),
        ([tmp_path / "nope", "--out", png], "not a rovernav run"),
        ([tmp_path / "empty", "--out", png], "no training curve yet"),
    ]:
        code, err = run_cli(capsys, "plot", *args)
        assert code == 2 and len(err) == 1 and needle in err[0], (args, err)
    assert not png.exists()


def test_plot_a_trained_run(capsys, run_dir, tmp_path):
    png = tmp_path / "curve.png"
    code, err = run_cli(capsys, "plot", run_dir, "--out", png, "--window", 20)
    assert code == 0, err
    assert png.stat().st_size > 0


def test_trained_run_records_the_steps_of_its_successes(run_dir):
    # Mars 10x10: every goal is 5 to 20 BFS steps from the start (min/max_goal_dist) and
    # the time limit is 20 steps, so each success took 5..20 steps.
    with np.load(run_dir / "curve.npz") as z:
        succ, steps = z["successes"], z["success_steps"]
    assert succ.shape == steps.shape and succ.shape[0] == 2
    assert succ.sum() > 0
    assert np.all(steps >= 5 * succ) and np.all(steps <= 20 * succ)


def test_resume_with_settings_valid_only_together(capsys, tmp_path):
    # Each of min_goal_dist=2 / max_goal_dist=4 alone clashes with the other's default.
    out = tmp_path / "r"
    args = ["train", ENV, "dqn", "--out", out, "--episodes", "20", "--quiet", *TINY]
    args += ["--env-set", "min_goal_dist=2", "max_goal_dist=4"]
    assert run_cli(capsys, *args) == (0, [])  # --quiet: no progress lines either
    code, err = run_cli(capsys, *args, "--resume")
    assert code == 0, err


def test_resume_compares_array_env_params():
    from rovernav.agents.common.driver import (
        RunConfig,
        UserError,
        _check_same_env_params,
        build_env,
    )

    env_id = "rovernav/KheperaPosition-v0"
    saved = RunConfig(env_id=env_id, agent="dqn-khepera")
    _, have = build_env(env_id, {})

    def given(bearings):
        return RunConfig(env_id, "dqn-khepera", env_params={"test_bearings": bearings})

    with pytest.raises(UserError, match="test_bearings=.* conflicts"):
        _check_same_env_params(given("10"), saved, have)
    _check_same_env_params(given(np.asarray(have.test_bearings).tolist()), saved, have)


def test_resume_refuses_a_curve_of_another_shape(capsys, copy):
    c = copy / "curve.npz"
    with np.load(c) as z:
        one_seed = {k: z[k][:1] for k in z.files}
    np.savez(c, **one_seed)
    refused(capsys, copy, ["train", ENV, "dqn-her", "--out", copy, "--resume"], "not this run's")


def test_plot_refuses_malformed_curves(capsys, tmp_path):
    png = tmp_path / "c.png"
    ok = {"episodes": [[2, 1]], "successes": [[1, 1]], "collisions": [[0, 0]], "timeouts": [[0, 0]]}
    for name, bad, needle in [
        ("more", {**ok, "successes": [[3, 1]]}, "exceed"),
        ("shape", {**ok, "successes": [[1, 1, 0]]}, "of one shape"),
    ]:
        run = fake_run(tmp_path / name, bad)
        code, err = run_cli(capsys, "plot", run, "--out", png, "--window", 1)
        assert code == 2 and len(err) == 1 and needle in err[0], err
    assert not png.exists()
    # A new folder on the way is made.
    deep = tmp_path / "new" / "dir" / "c.png"
    code, err = run_cli(capsys, "plot", fake_run(tmp_path / "ok", ok), "--out", deep, "--window", 1)
    assert code == 0 and deep.exists(), err


def test_ray_client_address_is_not_probed_as_a_gcs(http_port):
    # ray://HOST:PORT is Ray Client's server, which does not answer GCS calls.
    from rovernav.experiments.runner import check_ray_address

    check_ray_address(f"ray://127.0.0.1:{http_port}")  # reachable: no error

"""The Makefile's own check: an older Python is refused in one line, before any venv.

`make test` runs this suite, so `make` is there wherever it runs."""

import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(("version", "refused"), [((3, 10, 13), True), ((3, 11, 0), False)])
def test_make_refuses_an_older_python_before_making_the_venv(tmp_path, version, refused):
    shutil.copy(ROOT / "Makefile", tmp_path / "Makefile")
    # A stand-in interpreter: this Python, told it is `version`, runs the Makefile's
    # check (``-c CODE``) and refuses anything else, so no venv can be made with it.
    fake = tmp_path / "oldpython"
    dotted = ".".join(map(str, version))
    fake.write_text(
        "#!/bin/sh\n"
        '[ "$1" = "-c" ] || { echo "not the check: $*" >&2; exit 3; }\n'
        f'exec "{sys.executable}" -c "import sys; sys.version_info = {version!r}; '
        f'sys.version = \'{dotted} (stand-in)\'; exec(sys.argv[1])" "$2"\n'
    )
    fake.chmod(fake.stat().st_mode | stat.S_IXUSR)
    r = subprocess.run(["make", "demo", f"PY={fake}"], cwd=tmp_path, capture_output=True, text=True)
    assert r.returncode != 0
    assert not (tmp_path / ".venv").exists()
    if refused:
        ours = [line for line in r.stderr.splitlines() if not line.startswith("make")]
        assert ours == [
            f"rovernav needs Python >= 3.11; {fake} is {dotted} (give another: make demo "
            "PY=python3.12)"
        ]
    else:  # the check passed and the next step, `PY -m venv`, reached the stand-in
        assert "not the check: -m venv .venv" in r.stderr

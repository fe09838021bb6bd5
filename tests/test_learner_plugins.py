"""``efuzzy plugins`` lists every built-in learner, and marks sindy unusable without pysindy.

pysindy's absence is simulated in a fresh interpreter (``sys.modules["pysindy"] = None``
makes ``import pysindy`` raise ImportError), so the learner's cached availability of this
process is not touched.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LEARNERS = ("ss-fbem", "rls-affine", "ets", "sindy", "oracle")


def plugins(without_pysindy: bool) -> dict[str, str]:
    """``name -> status`` of the learner rows of ``efuzzy plugins``."""
    code = ("import sys\n"
            + ("sys.modules['pysindy'] = None\n" if without_pysindy else "")
            + "from efuzzy.cli import main\nsys.exit(main(['plugins']))\n")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT)
    rows = [line.split(maxsplit=5) for line in run.stdout.splitlines()[1:]]  # origin: 2 words
    return {row[1]: row[5] for row in rows if row[0] == "learner"}


def test_plugins_lists_every_learner_as_usable():
    pytest.importorskip("pysindy")
    status = plugins(without_pysindy=False)
    assert set(LEARNERS) <= set(status)
    assert all(status[name] == "ok" for name in LEARNERS), status


def test_plugins_marks_sindy_unavailable_without_pysindy():
    status = plugins(without_pysindy=True)
    assert set(LEARNERS) <= set(status)
    assert status["sindy"].startswith("unavailable")
    assert all(status[name] == "ok" for name in LEARNERS if name != "sindy"), status


def test_the_peers_study_is_refused_without_pysindy_before_any_run(tmp_path):
    code = ("import sys\nsys.modules['pysindy'] = None\n"
            "from efuzzy.cli import main\n"
            "sys.exit(main(['run', 'studies/peers.toml', '--out', sys.argv[1]]))\n")
    out = tmp_path / "peers"
    run = subprocess.run([sys.executable, "-c", code, str(out)], capture_output=True,
                         text=True, cwd=ROOT)
    assert run.returncode == 2
    assert "learner plug-in 'sindy' (SINDy) is not available here" in run.stderr
    assert not out.exists()

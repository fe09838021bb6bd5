"""``import efuzzy`` is light: every public name is there, imported on first use."""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

import efuzzy

HEAVY = ("cvxpy", "clarabel", "scs", "scipy", "pandas", "pyarrow", "matplotlib", "control",
         "threadpoolctl", "dask", "gymnasium", "pysindy")


def _modules_after(code: str) -> list[str]:
    out = subprocess.run([sys.executable, "-c", f"import sys\n{code}\nprint(sorted(sys.modules))"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return eval(out.stdout.splitlines()[-1])


def test_import_efuzzy_imports_no_heavy_package_and_only_the_errors():
    loaded = _modules_after("import efuzzy")
    assert [m for m in loaded if m.split(".")[0] in HEAVY] == []
    assert [m for m in loaded if m.startswith("efuzzy")] == ["efuzzy", "efuzzy.errors"]


def test_a_name_imports_what_it_needs():
    loaded = _modules_after("import efuzzy\nefuzzy.simulate")
    assert "pandas" in loaded and "efuzzy.simulation" in loaded and "cvxpy" not in loaded


@pytest.mark.parametrize("name", efuzzy.__all__)
def test_every_public_name_resolves_to_its_modules_object(name):
    value = getattr(efuzzy, name)
    home = importlib.import_module(getattr(value, "__module__", "efuzzy"))
    assert getattr(home, getattr(value, "__name__", name), value) is value
    assert name in dir(efuzzy)


def test_submodules_are_attributes_and_unknown_names_are_not():
    assert efuzzy.plants.Henon is importlib.import_module("efuzzy.plants.henon").Henon
    with pytest.raises(AttributeError, match="no attribute 'simulat'"):
        efuzzy.simulat  # noqa: B018
    with pytest.raises(AttributeError):
        efuzzy.__wrapped__  # noqa: B018

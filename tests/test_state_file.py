"""The saved-state format: deterministic, checksummed files, and every damaged, tampered,
foreign or too new state refused with a StateError that names the problem, leaving the files
as they were."""

from __future__ import annotations

import hashlib
import io
import json
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import efuzzy
from efuzzy import OnlineController
from efuzzy.errors import EfuzzyError, StateError
from efuzzy.plants import Henon
from efuzzy.state import STATE_FILE, VERSION, _canonical, read_state, write_state


@pytest.fixture(scope="module")
def saved(tmp_path_factory) -> Path:
    """A controller with certified gains, saved once for the module."""
    ctl = OnlineController(efuzzy.make("learner", "ss-fbem", rho=0.3, rls_update="active"),
                           "lqr", input_limits=[(-2.0, 2.0)])
    plant, x = Henon(), Henon().x0
    for k in range(520):
        x = plant.step(k, x, ctl.step(x, control=k >= 500))
    return ctl.save(tmp_path_factory.mktemp("saved") / "state")


@pytest.fixture
def state(saved, tmp_path) -> Path:
    return Path(shutil.copytree(saved, tmp_path / "state"))


def _arrays_file(state: Path) -> Path:
    return next(state.glob("arrays-*.npz"))


def _manifest(state: Path) -> dict:
    return json.loads((state / STATE_FILE).read_text())


def _sign(state: Path, manifest: dict) -> None:
    """Write ``manifest`` with a matching integrity record (a consistent forgery)."""
    body = {k: v for k, v in manifest.items() if k != "integrity"}
    body["integrity"] = {"sha256": hashlib.sha256(_canonical(body)).hexdigest()}
    (state / STATE_FILE).write_text(json.dumps(body))


def _npz(arrays: dict, allow_pickle: bool = False) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name, arr in arrays.items():
            with zf.open(f"{name}.npy", "w") as f:
                np.lib.format.write_array(f, np.asanyarray(arr), allow_pickle=allow_pickle)
    return buf.getvalue()


def _replace_arrays(state: Path, data: bytes, names: list[str]) -> None:
    """Swap in another array file, with a manifest signed for it."""
    _arrays_file(state).unlink()
    digest = hashlib.sha256(data).hexdigest()
    name = f"arrays-{digest[:16]}.npz"
    (state / name).write_bytes(data)
    manifest = _manifest(state)
    manifest["arrays"] = {"file": name, "bytes": len(data), "sha256": digest, "names": names}
    _sign(state, manifest)


def _retamper(state: Path, change) -> None:
    """Change the manifest and arrays, then write them as a valid file would be (hashes
    recomputed): only the meaning of the values can be wrong."""
    manifest, arrays = read_state(state)
    change(manifest, arrays)
    write_state(state, manifest, arrays)


# --------------------------------------------------------------------------- format
def test_a_state_is_a_manifest_and_a_content_addressed_array_file(saved):
    files = sorted(p.name for p in saved.iterdir())
    assert files[1] == STATE_FILE and files[0].startswith("arrays-")
    manifest = _manifest(saved)
    assert manifest["format"] == "efuzzy-state" and manifest["version"] == VERSION
    data = _arrays_file(saved).read_bytes()
    assert manifest["arrays"]["sha256"] == hashlib.sha256(data).hexdigest()
    assert files[0] == f"arrays-{manifest['arrays']['sha256'][:16]}.npz"
    with np.load(_arrays_file(saved), allow_pickle=False) as npz:
        assert sorted(npz.files) == manifest["arrays"]["names"]
        assert {"learner.P", "law.gains.K", "law.gains.margin", "law.membership.lower",
                "loop.prev_e"} <= set(npz.files)
    assert set(manifest) == {"format", "version", "kind", "efuzzy_version", "config",
                             "learner", "loop", "law", "arrays", "integrity"}
    assert manifest["config"]["learner"]["name"] == "ss-fbem"
    assert manifest["config"]["learner"]["params"]["rls_update"] == "active"
    assert manifest["config"]["designer"]["name"] == "lqr"


def test_the_same_state_gives_the_same_bytes(saved, tmp_path):
    again = OnlineController.load(saved).save(tmp_path / "again")
    for name in (STATE_FILE, _arrays_file(saved).name):
        assert (again / name).read_bytes() == (saved / name).read_bytes()


def test_json_values_round_trip_exactly(tmp_path):
    body = {"x": {"a": [1, 2.5, None, True, "s"], "tiny": 5e-324, "third": 1 / 3}}
    arrays = {"f": np.array([[np.inf, -0.0]]), "i": np.arange(3), "b": np.array([True])}
    manifest, back = read_state(write_state(tmp_path / "s", body, arrays))
    assert manifest["x"] == body["x"]
    assert all(back[k].dtype == v.dtype and np.array_equal(back[k], v) for k, v in arrays.items())
    with pytest.raises(StateError, match="dtype float32"):
        write_state(tmp_path / "t", {}, {"f": np.zeros(2, np.float32)})
    assert not (tmp_path / "t").exists()


def test_a_state_is_not_written_into_a_file_or_a_missing_parent(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(StateError, match="it is a file"):
        write_state(tmp_path / "file", {}, {})
    with pytest.raises(StateError, match="parent directory does not exist"):
        write_state(tmp_path / "no" / "s", {}, {})


# ------------------------------------------------------------------ refused files
def _flip_byte(state: Path) -> None:
    path = _arrays_file(state)
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))


def _version(value):
    def change(state):
        manifest = _manifest(state)
        manifest["version"] = value
        _sign(state, manifest)
    return change


def _edit(state: Path) -> None:
    manifest = _manifest(state)
    manifest["law"]["fallback"] = "keep"
    (state / STATE_FILE).write_text(json.dumps(manifest))


def _other_arrays(state: Path) -> None:
    names = _manifest(state)["arrays"]
    path = _arrays_file(state)
    path.write_bytes(_npz({n: np.zeros(1) for n in names["names"]})[: names["bytes"]]
                     .ljust(names["bytes"], b"\0"))


def _traversal(state: Path) -> None:
    manifest = _manifest(state)
    manifest["arrays"]["file"] = "../arrays-0123456789abcdef.npz"
    _sign(state, manifest)


def _pickled(state: Path) -> None:
    _replace_arrays(state, _npz({"learner.P": np.array([{"run": "code"}], dtype=object)},
                                allow_pickle=True), ["learner.P"])


def _extra_array(state: Path) -> None:
    with np.load(_arrays_file(state), allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    names = sorted(arrays)
    arrays["smuggled"] = np.zeros(1)
    _replace_arrays(state, _npz(arrays), names)


def _float32(state: Path) -> None:
    with np.load(_arrays_file(state), allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    arrays["learner.theta"] = arrays["learner.theta"].astype(np.float32)
    _replace_arrays(state, _npz(arrays), sorted(arrays))


BAD_FILES = {
    "directory missing": (lambda s: shutil.rmtree(s), "not a directory"),
    "manifest missing": (lambda s: (s / STATE_FILE).unlink(), "state.json is missing"),
    "manifest truncated": (lambda s: (s / STATE_FILE).write_bytes(
        (s / STATE_FILE).read_bytes()[:300]), "not valid JSON"),
    "manifest empty": (lambda s: (s / STATE_FILE).write_bytes(b""), "not valid JSON"),
    "manifest binary": (lambda s: (s / STATE_FILE).write_bytes(b"\xff\xfe\x00garbage"),
                        "not valid JSON"),
    "manifest a list": (lambda s: (s / STATE_FILE).write_text("[1, 2]"), "JSON list"),
    "another format": (lambda s: (s / STATE_FILE).write_text('{"format": "hdf5"}'),
                       "format is 'hdf5'"),
    "newer version": (_version(VERSION + 1), f"format version {VERSION + 1}.*upgrade"),
    "version 0": (_version(0), "version must be an integer >= 1, got 0"),
    "version a string": (_version("1"), "version must be an integer >= 1, got '1'"),
    "no integrity record": (lambda s: (s / STATE_FILE).write_text(json.dumps(
        {k: v for k, v in _manifest(s).items() if k != "integrity"})), "no integrity record"),
    "manifest edited": (_edit, "state.json.*modified after it was written"),
    "array file missing": (lambda s: _arrays_file(s).unlink(), "array file .* is missing"),
    "array file truncated": (lambda s: _arrays_file(s).write_bytes(
        _arrays_file(s).read_bytes()[:1000]), "truncated or extended: 1000 bytes"),
    "array file byte flipped": (_flip_byte, "npz.*modified after it was written"),
    "array file replaced": (_other_arrays, "npz.*modified after it was written"),
    "array path traversal": (_traversal, "must name an arrays-<hex>.npz file"),
    "pickled object array": (_pickled, "not a readable npz file.*pickle"),
    "array not in manifest": (_extra_array, "holds the arrays .*smuggled"),
    "float32 array": (_float32, "learner.theta.*float64"),
}


@pytest.mark.parametrize("loader", ["OnlineController.load", "load_policy"])
@pytest.mark.parametrize("damage", list(BAD_FILES))
def test_a_damaged_file_is_refused_naming_the_problem_and_left_as_it_is(damage, loader, state):
    change, match = BAD_FILES[damage]
    change(state)
    before = {p.name: p.read_bytes() for p in state.iterdir()} if state.exists() else None
    load = OnlineController.load if loader == "OnlineController.load" else efuzzy.load_policy
    with pytest.raises(StateError, match=match):
        load(state)
    after = {p.name: p.read_bytes() for p in state.iterdir()} if state.exists() else None
    assert after == before


def _array(name, change):
    def apply(manifest, arrays):
        arrays[name] = change(arrays[name].copy())
    return apply


def _value(section, key, value):
    def apply(manifest, arrays):
        target = manifest
        for part in section:
            target = target[part]
        target[key] = value
    return apply


def _nan(a):
    a.flat[0] = np.nan
    return a


def _indefinite(P):
    P[0] = -P[0]
    return P


def _first_certified(name, value):
    def apply(manifest, arrays):
        has = np.flatnonzero(arrays["law.gains.revision"] >= 0)[0]
        arrays[name] = arrays[name].copy()
        arrays[name][has] = value
    return apply


def _limits(a):
    return a[:, ::-1].copy()


BAD_STATES = {
    "NaN in a local model": (_array("learner.theta", _nan),
                             "SSFBeM state: entry 'theta' must be finite, got nan"),
    "indefinite covariance": (_array("learner.P", _indefinite), "P.*positive definite"),
    "gains without a margin": (_first_certified("law.gains.margin", np.nan),
                               "margin.*finite and >= 0"),
    "negative margin": (_first_certified("law.gains.margin", -0.1), "margin.*finite and >= 0"),
    "NaN gain": (_first_certified("law.gains.K", np.nan), "gains.K.*must be finite"),
    "revision below -1": (_array("law.gains.revision", lambda a: a - 5), "gains.revision.*>= -1"),
    "negative model revision": (_array("law.revision", lambda a: -a), "revision.*must be >= 0"),
    "law and learner disagree": (_array("law.a0", lambda a: a + 1e-15),
                                 "rule base is not the saved one"),
    "limits low above high": (_array("law.input_limits", _limits), "low must be below high"),
    "granule out of order": (_array("law.membership.lower", lambda a: a + 1.0),
                             "box membership is not valid.*lower > upper"),
    "negative step": (_value(["loop"], "k", -1), "loop.*'k' must be >= 0"),
    "more skipped than steps": (_value(["loop"], "skipped", 10**6), "skipped.*<= 520"),
    "rule count": (_value(["learner"], "rules", 3),
                   "SSFBeM state: entry 'lower' must have shape \\(3, 2\\)"),
    "unknown learner entry": (_value(["learner"], "extra", 1), "unexpected entries.*extra"),
    "learner parameter": (_value(["config", "learner", "params"], "rho", 5.0),
                          "learner parameters are not valid.*rho must lie in"),
    "membership family": (_value(["law", "rule_base", "membership"], "family", "hexagon"),
                          "family 'hexagon'"),
    "fallback": (_value(["law"], "fallback", "bogus"), "fallback.*must be one of"),
    "kind": (_value([], "kind", "study"), "not an OnlineController's"),
    "dimensions": (_value(["config"], "n_states", 3), "config 3 and 1"),
}


@pytest.mark.parametrize("damage", list(BAD_STATES))
def test_a_consistently_signed_state_with_bad_values_is_refused(damage, state):
    change, match = BAD_STATES[damage]
    _retamper(state, change)
    with pytest.raises(StateError, match=match):
        OnlineController.load(state)


def test_an_unknown_learner_name_is_refused_by_the_registry(state):
    _retamper(state, _value(["config", "learner"], "name", "ss-fbme"))
    with pytest.raises(EfuzzyError, match="no learner plug-in named 'ss-fbme'.*ss-fbem"):
        OnlineController.load(state)


def test_a_reader_never_deletes_and_a_state_json_path_is_accepted(saved):
    files = sorted(p.name for p in saved.iterdir())
    manifest, arrays = read_state(saved / STATE_FILE)
    assert manifest["kind"] == "online-controller" and arrays
    assert sorted(p.name for p in saved.iterdir()) == files


@pytest.mark.fuzz
@settings(max_examples=40, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(which=st.sampled_from([STATE_FILE, "arrays"]), where=st.floats(0.0, 1.0),
       value=st.integers(0, 255), cut=st.booleans())
def test_any_damaged_byte_is_refused_or_changes_nothing(saved, tmp_path, which, where, value,
                                                         cut):
    """Overwrite one byte of either file, or cut the file there: the state is refused with a
    StateError, or (a byte of the manifest's layout) loads as the very same state."""
    state = tmp_path / f"s-{which}-{where}-{value}-{cut}"
    shutil.copytree(saved, state)
    path = state / STATE_FILE if which == STATE_FILE else _arrays_file(state)
    data = bytearray(path.read_bytes())
    at = min(int(where * len(data)), len(data) - 1)
    if cut:
        del data[at:]
    else:
        data[at] = value
    path.write_bytes(bytes(data))
    try:
        manifest, arrays = read_state(state)
    except StateError:
        return
    original, kept = read_state(saved)
    assert manifest == original
    assert arrays.keys() == kept.keys() and all(
        arrays[k].tobytes() == kept[k].tobytes() for k in kept)

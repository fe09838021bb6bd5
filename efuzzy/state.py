"""Saved state on disk: versioned JSON plus an ``.npz`` of arrays, written atomically.

A saved state is a directory of two files::

    DIR/state.json                   the manifest: format name and version, every value that
                                     is not an array, the array file's name, size and SHA-256,
                                     and the SHA-256 of the manifest itself
    DIR/arrays-<sha256[:16]>.npz     every array by name (numpy's npz; no pickle)

Nothing in it runs code when it is read: the manifest is plain JSON and the arrays are read
with ``numpy.load(..., allow_pickle=False)``; only ``float64``, ``int64`` and ``bool`` arrays
are accepted.

**Atomic writes** (:func:`write_state`). The array file is written to a temporary file of
the writer's own, flushed to disk, and renamed to its content-addressed name; then the
manifest is written the same way and renamed over ``state.json`` (``os.replace``): that
rename is the commit. A crash before it leaves the previous state as it was (plus, at most,
an unreferenced array file); a crash after it leaves the new state. Array files that the
committed manifest does not reference are removed after the commit, and a writer's
temporary files are removed only once that writer's process is gone. One writer per
directory at a time: two processes saving to the same directory concurrently is not
supported.

**Reading** (:func:`read_state`) checks, in order: the manifest is JSON and names this
format; its version is one this efuzzy reads (:data:`VERSION`; a newer file is refused with
the version it has); its own SHA-256 matches (an edited manifest is refused); the array file
exists, has the recorded size (a truncated file is refused) and SHA-256 (a modified one is
refused), holds exactly the recorded arrays and nothing but numbers. What the arrays *mean*
(shapes, finiteness, positive definite covariances, counters) is checked by their readers
(:class:`StateReader`). Every problem is a :class:`~efuzzy.errors.StateError` naming the
file and what is wrong.

**Version policy.** :data:`VERSION` changes when an existing field changes meaning or a new
field becomes required; it does not change for new optional fields. This efuzzy reads every
version up to its own.

This module imports numpy and the standard library only: a frozen policy
(:func:`efuzzy.load_policy`) reads states on machines without the design stack.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import re
import uuid
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .errors import StateError

__all__ = ["FORMAT", "VERSION", "STATE_FILE", "ARRAY_DTYPES", "write_state", "read_state",
           "to_json", "from_json", "component_json", "StateReader"]

#: The ``format`` field of every manifest.
FORMAT = "efuzzy-state"
#: The format version this efuzzy writes (and the newest it reads).
VERSION = 1
#: The manifest's file name inside a state directory.
STATE_FILE = "state.json"
#: The dtypes an array of a saved state may have.
ARRAY_DTYPES = (np.dtype(np.float64), np.dtype(np.int64), np.dtype(np.bool_))

_ARRAY_FILE = re.compile(r"arrays-[0-9a-f]{16}\.npz")
_TEMP = re.compile(r"\.tmp-(\d+)-[0-9a-f]{32}-.*")
_HEX = re.compile(r"[0-9a-f]{64}")
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)  # fixed entry times: the same arrays give the same bytes


# ----------------------------------------------------------------------- JSON values
def to_json(value: Any, where: str) -> Any:
    """``value`` as a JSON value that :func:`from_json` turns back into an equal one.

    Accepted: None, bool, int, float (non-finite ones as ``{"$float": "inf"}``), str, lists
    and tuples (read back as lists), mappings with string keys, numpy scalars and arrays
    (``{"$array": [...], "shape": [...], "dtype": ...}``) and efuzzy plug-ins
    (``{"$component": {"group", "name", "params"}}``, rebuilt by registry name).

    Raises
    ------
    StateError
        For anything else (a callable, an arbitrary object), naming ``where``.
    """
    from .base import Component  # light: numpy only

    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else {"$float": repr(v)}
    if isinstance(value, np.ndarray):
        if value.dtype not in ARRAY_DTYPES and value.dtype.kind not in "iufb":
            raise StateError(f"{where}: an array of dtype {value.dtype} cannot be saved")
        return {"$array": [to_json(v, where) for v in value.reshape(-1).tolist()],
                "shape": list(value.shape), "dtype": str(value.dtype)}
    if isinstance(value, (list, tuple)):
        return [to_json(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, Mapping):
        out = {}
        for key, item in value.items():
            if not isinstance(key, str) or key.startswith("$"):
                raise StateError(f"{where}: the key {key!r} cannot be saved (keys are strings "
                                 "not starting with '$')")
            out[key] = to_json(item, f"{where}.{key}")
        return out
    if isinstance(value, Component):
        return {"$component": component_json(value, where)}
    raise StateError(
        f"{where} = {_short(value)} (a {type(value).__name__}) cannot be saved: only numbers, "
        "strings, arrays, lists, mappings and registered plug-ins can")


def component_json(obj: Any, where: str) -> dict[str, Any]:
    """``{"group", "name", "class", "params"}`` of a plug-in instance; ``name`` is its
    registry name, or None for a class that is not registered (it must then be given again
    when the state is loaded)."""
    from .registry import INTERFACES, registered_name

    group = next((g for g, kind in INTERFACES.items() if isinstance(obj, kind)), None)
    cls = type(obj)
    name = None if group is None else registered_name(group, cls)
    params = to_json(obj.get_params(), f"{where} ({cls.__name__}) parameters")
    return {"group": group, "name": name, "class": f"{cls.__module__}.{cls.__qualname__}",
            "params": params}


def from_json(value: Any, where: str = "value") -> Any:
    """The value :func:`to_json` encoded (plug-ins are made again by registry name)."""
    if isinstance(value, list):
        return [from_json(v, where) for v in value]
    if not isinstance(value, dict):
        return value
    if "$float" in value:
        text = value["$float"]
        if text not in ("inf", "-inf", "nan"):
            raise StateError(f"{where}: {value!r} is not a saved number")
        return float(text)
    if "$array" in value:
        try:
            arr = np.array([from_json(v, where) for v in value["$array"]],
                           dtype=np.dtype(value["dtype"]))
            return arr.reshape(value["shape"])
        except (KeyError, TypeError, ValueError) as exc:
            raise StateError(f"{where}: {_short(value)} is not a saved array ({exc})") from None
    if "$component" in value:
        spec = value["$component"]
        from .registry import make

        if not isinstance(spec, dict) or not spec.get("name"):
            label = spec.get("class") if isinstance(spec, dict) else spec
            raise StateError(f"{where}: the plug-in {label!r} was not saved by registry name "
                             "and cannot be made again")
        return make(spec["group"], spec["name"], **from_json(spec.get("params", {}), where))
    return {key: from_json(item, f"{where}.{key}") for key, item in value.items()}


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _canonical(body: Mapping[str, Any]) -> bytes:
    return json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=True,
                      allow_nan=False).encode()


# ----------------------------------------------------------------------------- write
def _npz_bytes(arrays: Mapping[str, np.ndarray]) -> bytes:
    """The arrays as npz bytes, deterministic (sorted entries, fixed entry times)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED, allowZip64=True) as zf:
        for name in sorted(arrays):
            arr = np.ascontiguousarray(arrays[name])
            if arr.dtype not in ARRAY_DTYPES:
                raise StateError(
                    f"array {name!r} has dtype {arr.dtype}; a saved state holds only "
                    f"{', '.join(str(d) for d in ARRAY_DTYPES)} arrays")
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_TIME)
            with zf.open(info, "w", force_zip64=True) as f:
                np.lib.format.write_array(f, arr, allow_pickle=False)
    return buf.getvalue()


def _atomic_write(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a private temporary file and ``os.replace``."""
    temp = path.with_name(f".tmp-{os.getpid()}-{uuid.uuid4().hex}-{path.name}")
    try:
        with open(temp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(temp, path)
    finally:
        temp.unlink(missing_ok=True)


def _fsync_directory(directory: Path) -> None:
    if os.name != "posix":
        return
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _writer_gone(pid: int) -> bool:
    """Whether process ``pid`` is provably gone (POSIX only; elsewhere never)."""
    if os.name != "posix" or pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except OSError:
        return False
    return False


def write_state(path: str | os.PathLike, body: Mapping[str, Any],
                arrays: Mapping[str, np.ndarray]) -> Path:
    """Write a state directory atomically (module docstring) and return its path.

    Parameters
    ----------
    path : the state directory; created if missing (its parent must exist).
    body : the manifest's values (JSON values only: see :func:`to_json`); ``format``,
        ``version``, ``arrays`` and ``integrity`` are filled in here.
    arrays : the arrays by name (``float64``, ``int64`` or ``bool``).

    Raises
    ------
    StateError
        ``path`` is a file or its parent does not exist, a value is not JSON, or an array
        has another dtype. Nothing is written then.
    """
    directory = Path(path)
    if directory.exists() and not directory.is_dir():
        raise StateError(f"cannot save to {str(directory)!r}: it is a file (a state is saved "
                         "as a directory)")
    if not directory.parent.is_dir():
        raise StateError(f"cannot save to {str(directory)!r}: its parent directory does not "
                         "exist; create it first")
    data = _npz_bytes(arrays)
    digest = hashlib.sha256(data).hexdigest()
    name = f"arrays-{digest[:16]}.npz"
    manifest = {key: value for key, value in body.items()
                if key not in ("format", "version", "arrays", "integrity")}
    manifest.update(format=FORMAT, version=VERSION,
                    arrays={"file": name, "bytes": len(data), "sha256": digest,
                            "names": sorted(arrays)})
    try:
        text = _canonical(manifest)
    except (TypeError, ValueError) as exc:
        raise StateError(f"the state's manifest is not JSON: {exc}") from None
    manifest["integrity"] = {"sha256": hashlib.sha256(text).hexdigest()}
    blob = (json.dumps(manifest, indent=1, sort_keys=True, allow_nan=False) + "\n").encode()
    directory.mkdir(exist_ok=True)
    _atomic_write(directory / name, data)
    _atomic_write(directory / STATE_FILE, blob)  # the commit
    _fsync_directory(directory)
    for old in directory.iterdir():
        if _ARRAY_FILE.fullmatch(old.name) and old.name != name:
            old.unlink(missing_ok=True)
        temp = _TEMP.fullmatch(old.name)
        if temp and _writer_gone(int(temp[1])):
            old.unlink(missing_ok=True)
    return directory


# ------------------------------------------------------------------------------ read
def _manifest(directory: Path) -> dict[str, Any]:
    file = directory / STATE_FILE
    try:
        raw = file.read_bytes()
    except FileNotFoundError:
        raise StateError(
            f"no saved state in {str(directory)!r}: {STATE_FILE} is missing") from None
    except OSError as exc:
        raise StateError(f"cannot read {str(file)!r}: {exc}") from None
    try:
        manifest = json.loads(raw.decode())
    except (UnicodeDecodeError, ValueError) as exc:
        raise StateError(f"{str(file)!r} is not valid JSON (truncated or corrupted?): "
                         f"{exc}") from None
    if not isinstance(manifest, dict):
        raise StateError(f"{str(file)!r} is not an efuzzy state: it holds a JSON "
                         f"{type(manifest).__name__}, not an object")
    if manifest.get("format") != FORMAT:
        raise StateError(f"{str(file)!r} is not an efuzzy state: format is "
                         f"{manifest.get('format')!r}, expected {FORMAT!r}")
    version = manifest.get("version")
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise StateError(f"{str(file)!r}: version must be an integer >= 1, got {version!r}")
    if version > VERSION:
        raise StateError(f"{str(file)!r} has format version {version}; this efuzzy reads "
                         f"versions 1 to {VERSION}: upgrade efuzzy to load it")
    integrity = manifest.pop("integrity", None)
    recorded = integrity.get("sha256") if isinstance(integrity, dict) else None
    if recorded is None:
        raise StateError(f"{str(file)!r} has no integrity record (integrity.sha256)")
    try:
        actual = hashlib.sha256(_canonical(manifest)).hexdigest()
    except (TypeError, ValueError) as exc:
        raise StateError(f"{str(file)!r} holds values that are not JSON: {exc}") from None
    if actual != recorded:
        raise StateError(f"{str(file)!r} was modified after it was written: its SHA-256 "
                         "does not match the recorded one (tampered or corrupted)")
    manifest["integrity"] = integrity
    return manifest


def _array_entry(manifest: Mapping[str, Any], file: str) -> tuple[str, int, str, list[str]]:
    entry = manifest.get("arrays")
    ok = (isinstance(entry, dict) and isinstance(entry.get("file"), str)
          and _ARRAY_FILE.fullmatch(entry["file"]) and isinstance(entry.get("bytes"), int)
          and isinstance(entry.get("sha256"), str) and _HEX.fullmatch(entry["sha256"])
          and isinstance(entry.get("names"), list)
          and all(isinstance(n, str) for n in entry["names"]))
    if not ok:
        raise StateError(f"{file!r}: the 'arrays' record must name an arrays-<hex>.npz file "
                         f"with its bytes, sha256 and array names, got {_short(entry)}")
    return entry["file"], entry["bytes"], entry["sha256"], entry["names"]


def _arrays(directory: Path, name: str, size: int, digest: str,
            names: list[str]) -> dict[str, np.ndarray]:
    file = directory / name
    data = file.read_bytes()  # FileNotFoundError: the caller retries or reports
    if len(data) != size:
        raise StateError(f"{str(file)!r} is truncated or extended: {len(data)} bytes, the "
                         f"manifest records {size}")
    if hashlib.sha256(data).hexdigest() != digest:
        raise StateError(f"{str(file)!r} was modified after it was written: its SHA-256 does "
                         "not match the manifest (tampered or corrupted)")
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            found = sorted(npz.files)
            if found != sorted(names):
                raise StateError(f"{str(file)!r} holds the arrays {found}; the manifest "
                                 f"records {sorted(names)}")
            arrays = {key: npz[key] for key in found}
    except StateError:
        raise
    except Exception as exc:  # noqa: BLE001 - a bad zip or npy header is a corrupt file
        raise StateError(f"{str(file)!r} is not a readable npz file: "
                         f"{type(exc).__name__}: {exc}") from None
    for key, arr in arrays.items():
        if arr.dtype not in ARRAY_DTYPES:
            raise StateError(f"{str(file)!r}: array {key!r} has dtype {arr.dtype}; a state "
                             f"holds only {', '.join(str(d) for d in ARRAY_DTYPES)} arrays")
    return arrays


def read_state(path: str | os.PathLike) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The manifest and the arrays of a state directory, checked (module docstring).

    ``path`` is the directory or its ``state.json``. A save that replaces the state while
    it is being read is waited out (the read starts again, a few times at most).

    Raises
    ------
    StateError
        A missing, truncated, modified, foreign or too new state, naming the file.
    """
    directory = Path(path)
    if directory.name == STATE_FILE and directory.is_file():
        directory = directory.parent
    if not directory.is_dir():
        raise StateError(f"no saved state at {str(directory)!r}: not a directory "
                         f"(a state is a directory holding {STATE_FILE})")
    for _ in range(5):
        manifest = _manifest(directory)
        name, size, digest, names = _array_entry(manifest, str(directory / STATE_FILE))
        try:
            return manifest, _arrays(directory, name, size, digest, names)
        except FileNotFoundError:
            if _manifest(directory).get("arrays", {}).get("file") != name:
                continue  # a save replaced the state meanwhile: read the new one
            raise StateError(f"{str(directory)!r}: the array file {name} that "
                             f"{STATE_FILE} records is missing") from None
    raise StateError(f"{str(directory)!r} kept changing while it was read; read it again "
                     "once the writer has finished")


# -------------------------------------------------------------------- entry checks
class StateReader:
    """Checked access to the entries of a state (a learner's, a controller's, a law's).

    Every getter names the entry and says what was expected; :meth:`finish` refuses
    entries that were never read (a state of another learner, or added by hand).

    Parameters
    ----------
    state : the entries by name (arrays and JSON values).
    subject : what the state belongs to, for the messages (e.g. ``"SSFBeM state"``).
    """

    def __init__(self, state: Mapping[str, Any], subject: str) -> None:
        if not isinstance(state, Mapping):
            raise StateError(f"{subject} must be a mapping of entries, got "
                             f"{type(state).__name__}")
        self.state, self.subject = state, subject
        self._read: set[str] = set()

    def _get(self, key: str) -> Any:
        if key not in self.state:
            raise StateError(f"{self.subject}: entry {key!r} is missing")
        self._read.add(key)
        return self.state[key]

    def has(self, key: str) -> bool:
        return key in self.state

    def fail(self, key: str, problem: str) -> StateError:
        """The error for entry ``key`` (to raise)."""
        return StateError(f"{self.subject}: entry {key!r} {problem}")

    def int(self, key: str, low: int = 0, high: int | None = None, *,
            optional: bool = False) -> int | None:
        """An integer in ``[low, high]`` (None allowed when ``optional``)."""
        value = self._get(key)
        if value is None and optional:
            return None
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise self.fail(key, f"must be an integer, got {_short(value)}")
        if value < low or (high is not None and value > high):
            top = "" if high is None else f", <= {high}"
            raise self.fail(key, f"must be >= {low}{top}, got {value}")
        return int(value)

    def float(self, key: str, low: float | None = None) -> float:
        """A finite float, ``>= low`` if given."""
        value = self._get(key)
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
            raise self.fail(key, f"must be a number, got {_short(value)}")
        v = float(value)
        if not math.isfinite(v) or (low is not None and v < low):
            raise self.fail(key, f"must be finite{'' if low is None else f' and >= {low}'}, "
                            f"got {v!r}")
        return v

    def choice(self, key: str, choices: tuple[str, ...]) -> str:
        value = self._get(key)
        if value not in choices:
            raise self.fail(key, f"must be one of {', '.join(map(repr, choices))}, got "
                            f"{_short(value)}")
        return value

    def value(self, key: str) -> Any:
        """A JSON value, unchecked."""
        return self._get(key)

    def array(self, key: str, shape: tuple[int | None, ...], kind: str = "f", *,
              low: float | None = None, finite: bool = True) -> np.ndarray:
        """A fresh, writable array of ``shape`` (None: any length) and kind ``"f"``
        (float64), ``"i"`` (int64) or ``"b"`` (bool), finite and ``>= low`` if asked."""
        value = self._get(key)
        if not isinstance(value, np.ndarray):
            raise self.fail(key, f"must be an array, got {type(value).__name__}")
        dtype = {"f": np.float64, "i": np.int64, "b": np.bool_}[kind]
        if value.dtype != dtype:
            raise self.fail(key, f"must be a {np.dtype(dtype)} array, got dtype {value.dtype}")
        if value.ndim != len(shape) or any(
                s is not None and s != a for s, a in zip(shape, value.shape, strict=True)):
            want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
            raise self.fail(key, f"must have shape {want}, got {value.shape}")
        if finite and kind == "f" and not np.isfinite(value).all():
            bad = np.argwhere(~np.isfinite(value))[0].tolist()
            raise self.fail(key, f"must be finite, got {value[tuple(bad)].item()!r} at index "
                            f"{bad}")
        if low is not None and value.size and value.min() < low:
            raise self.fail(key, f"must be >= {low}, got {value.min().item()!r}")
        return np.array(value, dtype=dtype, copy=True)

    def covariances(self, key: str, shape: tuple[int | None, ...], held: int = 0
                    ) -> np.ndarray:
        """A stack of symmetric positive definite matrices (Cholesky factorisable).

        With ``held > 0`` a matrix may instead have its last ``held`` rows and columns
        exactly zero (a block of parameters that RLS holds exactly); its leading block must
        then be positive definite.
        """
        P = self.array(key, shape)
        if P.shape[0] == 0:
            return P
        asym = np.abs(P - P.swapaxes(-1, -2)).max(axis=(-1, -2))
        scale = np.maximum(np.abs(P).max(axis=(-1, -2)), 1.0)
        bad = np.flatnonzero(asym > 1e-12 * scale)
        if bad.size:
            raise self.fail(key, f"must hold symmetric matrices; matrix {int(bad[0])} is not "
                            f"(|P - P^T| = {asym[bad[0]]:.3g})")
        for i, matrix in enumerate(P):
            if held and not (matrix[-held:].any() or matrix[:, -held:].any()):
                matrix = matrix[:-held, :-held]
            try:
                np.linalg.cholesky(matrix)
            except np.linalg.LinAlgError:
                raise self.fail(key, f"must hold positive definite matrices; matrix {i} is "
                                f"not (smallest eigenvalue "
                                f"{np.linalg.eigvalsh(matrix)[0]:.3g})") from None
        return P

    def finish(self) -> None:
        """Refuse entries that were not read."""
        extra = sorted(set(self.state) - self._read)
        if extra:
            raise StateError(f"{self.subject}: unexpected entries {extra} (a state of another "
                             "learner or version?)")


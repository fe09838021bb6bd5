"""The results store of a study: one Parquet part per finished run, written atomically.

Layout under the output directory ``DIR``::

    DIR/study.json                     the study as run (what `efuzzy report` reads)
    DIR/study.toml                     its source text, for people
    DIR/store/part-<key>.parquet       one result row per run key
    DIR/store/<artifact>-<key>.parquet tables an experiment returned (trajectories...)

Every file is written to a temporary name in the same directory, flushed to disk and moved
into place with :func:`os.replace`, so a crash (even SIGKILL) never leaves half a file. A
run's artifacts are written before its part: the part is the commit record, and a key with a
part is complete. Re-running a study skips keys whose part says ``status == "ok"`` and
retries failed ones (their part is replaced).
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import pandas as pd

__all__ = ["Store"]

_PART = re.compile(r"^part-([0-9a-f]{16})\.parquet$")


def _write_atomic(df: pd.DataFrame, path: Path) -> None:
    tmp = path.with_name(f".tmp-{os.getpid()}-{path.name}")
    with open(tmp, "wb") as fh:
        df.to_parquet(fh, index=False)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


class Store:
    """Results store rooted at ``out`` (created if missing, unless ``create=False``)."""

    def __init__(self, out: str | Path, create: bool = True) -> None:
        self.out = Path(out)
        self.root = self.out / "store"
        if not create and not self.root.is_dir():
            from ..errors import ConfigError

            raise ConfigError(f"{str(self.out)!r} holds no study (it has no store/ directory): "
                              "run `efuzzy run STUDY --out DIR` first")
        try:
            self.root.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            from ..errors import ConfigError

            raise ConfigError(f"out: cannot create the results store under {str(self.out)!r} "
                              f"(it must be a writable directory): {exc}") from None
        for stale in self.root.glob(".tmp-*"):  # left by a killed writer
            stale.unlink(missing_ok=True)

    @property
    def study_file(self) -> Path:
        """The study as run last (its parsed TOML as JSON), read by `efuzzy report`."""
        return self.out / "study.json"

    def save_study(self, data: Mapping[str, Any], text: str = "") -> None:
        """Keep the study with its results, so the store can be reported on by itself.

        ``data`` is the parsed study; ``text``, its TOML source, is kept for people as
        ``study.toml``.
        """
        files = [(self.study_file, json.dumps(data, indent=2, default=str))]
        if text:
            files.append((self.out / "study.toml", text))
        for path, content in files:
            tmp = path.with_name(f".tmp-{os.getpid()}-{path.name}")
            tmp.write_text(content)
            os.replace(tmp, path)

    def load_study(self):
        """The :class:`~efuzzy.study.spec.Study` saved with this store."""
        from ..errors import ConfigError
        from .spec import Study

        if not self.study_file.exists():
            raise ConfigError(f"{str(self.out)!r} holds no study ({self.study_file.name} is "
                              "missing): run `efuzzy run STUDY --out DIR` first")
        return Study.from_dict(json.loads(self.study_file.read_text()), str(self.study_file))

    def part_path(self, key: str) -> Path:
        return self.root / f"part-{key}.parquet"

    def artifact_path(self, key: str, name: str) -> Path:
        return self.root / f"{name}-{key}.parquet"

    def write(self, row: Mapping[str, Any], artifacts: Mapping[str, pd.DataFrame] = ()) -> None:
        """Persist one finished run: its artifacts, then its result row (the commit)."""
        key = row["key"]
        for name, table in dict(artifacts).items():
            _write_atomic(table, self.artifact_path(key, name))
        _write_atomic(pd.DataFrame([dict(row)]), self.part_path(key))

    def keys(self) -> list[str]:
        """Keys of every stored run, finished or failed."""
        return sorted(m.group(1) for p in self.root.iterdir() if (m := _PART.match(p.name)))

    def load(self, keys: Iterable[str] | None = None) -> pd.DataFrame:
        """Result rows of ``keys`` (every stored run if None), in the order given."""
        wanted = self.keys() if keys is None else [k for k in keys if self.part_path(k).exists()]
        frames = [pd.read_parquet(self.part_path(k)) for k in wanted]
        if not frames:
            return pd.DataFrame(columns=["key", "status"])
        order = list(dict.fromkeys(c for f in frames for c in f.columns))
        # all-null cells (a failed run's metrics, an ok run's error) must not decide dtypes
        frames = [f.dropna(axis=1, how="all") for f in frames]
        df = pd.concat(frames, ignore_index=True).reindex(columns=order)
        for col in ("error", "traceback"):  # text columns, even when no run failed
            if col in df:
                df[col] = df[col].astype(object).where(df[col].notna(), None).astype("str")
        return df

    def completed(self) -> set[str]:
        """Keys whose run finished successfully (resume skips these)."""
        return {
            k for k in self.keys()
            if pd.read_parquet(self.part_path(k), columns=["status"])["status"].iloc[0] == "ok"
        }

    def read_artifact(self, key: str, name: str) -> pd.DataFrame | None:
        """An artifact table of run ``key``, or None if that run stored none."""
        path = self.artifact_path(key, name)
        return pd.read_parquet(path) if path.exists() else None

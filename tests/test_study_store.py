"""The results store: atomic parts, artifacts, completed keys, tidy loading."""

from __future__ import annotations

import pandas as pd

from efuzzy.study.store import Store

OK = {"key": "0" * 16, "rho": 0.1, "seed": 0, "status": "ok", "error": None,
      "traceback": None, "time_s": 0.5, "rules": 60, "rmse": 0.03}
FAILED = {"key": "1" * 16, "rho": 0.2, "seed": 0, "status": "error",
          "error": "ValueError: boom", "traceback": "Traceback ...", "time_s": 0.1}


def test_rows_round_trip_with_tidy_dtypes(tmp_path):
    store = Store(tmp_path)
    store.write(FAILED)
    store.write(OK)
    df = store.load([OK["key"], FAILED["key"]])
    assert df["key"].tolist() == [OK["key"], FAILED["key"]]  # in the order asked
    assert df.loc[0, "rules"] == 60 and pd.isna(df.loc[1, "rules"])
    assert df.loc[1, "error"] == "ValueError: boom" and pd.isna(df.loc[0, "error"])
    assert store.completed() == {OK["key"]}
    assert set(store.keys()) == {OK["key"], FAILED["key"]}


def test_error_column_is_text_even_when_nothing_failed(tmp_path):
    store = Store(tmp_path)
    store.write(OK)
    df = store.load()
    assert pd.api.types.is_string_dtype(df["error"]) and df["error"].isna().all()


def test_a_retried_run_replaces_its_part(tmp_path):
    store = Store(tmp_path)
    store.write({**FAILED, "key": OK["key"]})
    assert store.completed() == set()
    store.write(OK)
    assert store.completed() == {OK["key"]} and len(store.load()) == 1


def test_writes_leave_no_temporary_files_and_stale_ones_are_removed(tmp_path):
    store = Store(tmp_path)
    traj = pd.DataFrame({"k": [0, 1], "rules": [1, 2]})
    store.write(OK, {"trajectory": traj})
    assert sorted(p.name for p in store.root.iterdir()) == [
        f"part-{OK['key']}.parquet", f"trajectory-{OK['key']}.parquet"]
    pd.testing.assert_frame_equal(store.read_artifact(OK["key"], "trajectory"), traj)
    assert store.read_artifact(OK["key"], "granules") is None
    (store.root / ".tmp-123-part-2222222222222222.parquet").write_bytes(b"half a row")
    assert Store(tmp_path).keys() == [OK["key"]]
    assert not list(store.root.glob(".tmp-*"))


def test_empty_store_loads_an_empty_table(tmp_path):
    df = Store(tmp_path / "new").load()
    assert len(df) == 0 and "status" in df.columns

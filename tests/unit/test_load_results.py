"""``fddbench.load_results``: typed tables; ``fddbench export --format parquet``."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

import fddbench

from ..cli.test_cli_simulate import fddbench as cli


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("res") / "r"
    fddbench.run_campaign(
        ["ekf", "aekf"], ["addsafe-disconnection", "addsafe-nominal"], runs=3, seed=5, jobs=1, out=out
    )
    return out


def test_dtypes(folder: Path) -> None:
    res = fddbench.load_results(folder)
    r = res.runs
    assert r["detected"].dtype == "boolean" and r["isolated_correctly"].dtype == "boolean"
    assert r["detected"].isna().sum() == 3 * 2  # fault-free runs: neither detected nor missed
    for c in ("scenario", "contender", "detector", "tuning", "status", "fault_kind"):
        assert isinstance(r[c].dtype, pd.CategoricalDtype), c
    assert r["run"].dtype == "Int64" and r["detection_delay_s"].dtype == "Float64"
    assert r.loc[r.scenario == "addsafe-nominal", "detection_delay_s"].isna().all()
    assert res.summary["detection_rate"].dtype == "Float64" and res.summary["runs"].dtype == "Int64"
    assert res.manifest["seed"] == 5 and res.confusion is None
    cmp = fddbench.compare(res, baseline="aekf")
    assert set(cmp["contender"]) == {"ekf"} and set(cmp["baseline"]) == {"aekf"}


def test_not_a_results_folder_is_one_line(tmp_path: Path) -> None:
    from fddbench.errors import InputError

    with pytest.raises(InputError, match=r"runs\.csv"):
        fddbench.load_results(tmp_path)


def test_export_parquet(folder: Path, tmp_path: Path) -> None:
    pytest.importorskip("pyarrow")
    res = cli("export", str(folder), "--format", "parquet", "--out", str(tmp_path / "pq"))
    assert res.returncode == 0, res.stderr
    back = pd.read_parquet(tmp_path / "pq" / "runs.parquet")
    assert back["detected"].dtype == "boolean" and len(back) == 12
    assert len(pd.read_parquet(tmp_path / "pq" / "summary.parquet")) == 4


def test_a_bool_column_read_as_bools_or_as_text_is_typed_alike() -> None:
    from fddbench.score.load import typed_runs

    as_bools = pd.DataFrame({"detected": [True, False, True], "isolated_correctly": [False, False, True]})
    as_text = pd.DataFrame(
        {"detected": ["true", "false", "True"], "isolated_correctly": ["false", "FALSE", "true"]}
    )
    got = typed_runs(as_bools)
    pd.testing.assert_frame_equal(got, typed_runs(as_text))
    assert all(str(t) == "boolean" for t in got.dtypes)
    with_empty = typed_runs(pd.DataFrame({"detected": ["true", None, "false"]}))["detected"]
    assert with_empty.isna().tolist() == [False, True, False] and str(with_empty.dtype) == "boolean"

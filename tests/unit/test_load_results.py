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


def _typed_by_pandas(frame: pd.DataFrame, ints: tuple[str, ...]) -> pd.DataFrame:
    """The column types through pandas' own conversions, one column at a time (the reference
    of the typing's direct construction)."""
    from fddbench.score.load import CATEGORY_COLUMNS, STATUSES

    out = {}
    for c in frame.columns:
        s = frame[c]
        if c == "status":
            out[c] = s.astype("string").replace("", pd.NA).astype(pd.CategoricalDtype(list(STATUSES)))
        elif c in CATEGORY_COLUMNS:
            out[c] = s.astype("string").replace("", pd.NA).astype("category")
        elif c in ints:
            out[c] = pd.to_numeric(s, errors="coerce").astype("Int64")
        else:
            out[c] = pd.to_numeric(s, errors="coerce").astype("Float64")
    return pd.DataFrame(out, index=frame.index)


def test_the_typing_equals_pandas_conversions_missing_cells_included() -> None:
    import numpy as np

    from fddbench.score.load import _RUN_INTS, typed_runs

    frame = pd.DataFrame(
        {
            "scenario": ["b", "", "a", "ä", "b"],  # sorted categories, the empty cell missing
            "status": ["ok", "", "diverged", "error", "ok"],
            "fault_kind": [None, "x", np.nan, "y", ""],  # not read as text: missing cells
            "contender": ["aekf"] * 5,
            "run": [1, 2, 3, 4, 5],
            "seed": [1.0, np.nan, 2.0, 3.0, 4.0],  # an int column with an empty cell
            "duration_s": [1, 2, 3, 4, 5],  # a float column every value of which is whole
            "rmse_pre_fault": [1.5, np.nan, -0.0, np.inf, 2.0],
            "fault_time_s": ["1.5", "", "x", "2", "3"],  # read as text: coerced
        },
        index=[3, 1, 4, 0, 2],
    )
    got, want = typed_runs(frame), _typed_by_pandas(frame, _RUN_INTS)
    pd.testing.assert_frame_equal(got, want, check_exact=True)
    assert [str(t) for t in got.dtypes] == [str(t) for t in want.dtypes]
    assert np.signbit(got["rmse_pre_fault"].to_numpy(dtype=float, na_value=np.nan)[2])
    odd = typed_runs(pd.DataFrame({"status": ["ok", "bogus"]}))["status"]
    assert odd.isna().tolist() == [False, True]  # a label outside the statuses is missing
    # The typed table owns its numbers: writing into it leaves the frame read as it was.
    got.loc[got.index[0], "rmse_pre_fault"] = 9.0
    assert frame["rmse_pre_fault"].iloc[0] == 1.5


def test_a_campaign_s_tables_are_typed_as_pandas_converts_them(folder: Path) -> None:
    from fddbench.score.load import _RUN_INTS, _SUMMARY_INTS, TEXT_COLUMNS, typed_runs, typed_summary
    from fddbench.score.results import read_runs_frame

    frame = read_runs_frame(folder / "runs.csv")
    summary = pd.read_csv(folder / "summary.csv")  # types inferred, as a computed summary has them
    for table, typed, ints in ((frame, typed_runs, _RUN_INTS), (summary, typed_summary, _SUMMARY_INTS)):
        plain = [
            c for c in table.columns if c not in TEXT_COLUMNS and c not in ("detected", "isolated_correctly")
        ]
        pd.testing.assert_frame_equal(
            typed(table[plain]), _typed_by_pandas(table[plain], ints), check_exact=True
        )

"""Parquet result parts: atomic writes, rerun overwrite, failures, collect."""

import os

import pandas as pd
import pyarrow.parquet as pq
import pytest

from hmjax.protocol import results


def _rows(n=3, value=0.5, condition="M1"):
    return pd.DataFrame(
        dict(
            condition=[condition] * n,
            fold=list(range(n)),
            num_states=[4] * n,
            iteration=[2] * n,
            metric=["cca_sh_turn"] * n,
            value=[value] * n,
            corpus=["simulated"] * n,
        )
    )


def test_write_read_roundtrip_with_metadata(tmp_path):
    path = results.write_part(
        _rows(),
        tmp_path,
        stage="cv",
        job="a",
        config_yaml="x: 1\n",
        code_version="hmjax 0.1.0+gabc",
    )
    assert path == tmp_path / "stage=cv" / "part-a.parquet"
    meta = pq.read_schema(path).metadata
    assert meta[b"hmjax.config"] == b"x: 1\n"
    assert meta[b"hmjax.code_version"] == b"hmjax 0.1.0+gabc"
    rows, problems = results.read_parts(tmp_path)
    assert problems == []
    assert set(results.COLUMNS) <= set(rows.columns)
    assert (rows.stage == "cv").all() and (rows.job == "a").all()
    assert rows.code_version.iloc[0] == "hmjax 0.1.0+gabc"
    # pyarrow's hive dataset reader agrees (partition column from the folder name).
    ds = pq.read_table(tmp_path, partitioning="hive").to_pandas()
    assert len(ds) == 3 and set(ds["stage"].astype(str)) == {"cv"}


def test_rerun_overwrites_its_own_part(tmp_path):
    results.write_part(_rows(value=0.1), tmp_path, stage="cv", job="a")
    results.write_part(_rows(value=0.7), tmp_path, stage="cv", job="b")
    results.write_part(_rows(value=0.9), tmp_path, stage="cv", job="a")
    rows, _ = results.read_parts(tmp_path)
    assert len(rows) == 6
    assert sorted(rows[rows.job == "a"].value.unique()) == [0.9]
    assert sorted(rows[rows.job == "b"].value.unique()) == [0.7]


def test_interrupted_write_keeps_old_part_and_leaves_no_temp(tmp_path, monkeypatch):
    results.write_part(_rows(value=0.1), tmp_path, stage="cv", job="a")

    def broken(table, where, **kwargs):
        where.write(b"PAR1 half a file")
        raise OSError("disk full")

    monkeypatch.setattr(results.pq, "write_table", broken)
    with pytest.raises(OSError, match="disk full"):
        results.write_part(_rows(value=0.9), tmp_path, stage="cv", job="a")
    monkeypatch.undo()
    assert os.listdir(tmp_path / "stage=cv") == ["part-a.parquet"]
    rows, problems = results.read_parts(tmp_path)
    assert problems == [] and rows.value.unique().tolist() == [0.1]


def test_hidden_temp_files_are_ignored_and_corrupt_parts_reported(tmp_path):
    results.write_part(_rows(), tmp_path, stage="grid", job="ok")
    (tmp_path / "stage=grid" / ".part-x.parquet.123.tmp").write_bytes(b"partial")
    (tmp_path / "stage=grid" / "part-bad.parquet").write_bytes(b"not parquet")
    rows, problems = results.read_parts(tmp_path)
    assert len(rows) == 3
    assert len(problems) == 1 and "part-bad" in problems[0][0]


def test_failure_notes_are_reported_and_cleared_by_a_successful_rerun(tmp_path):
    results.write_part(_rows(), tmp_path, stage="cv", job="good")
    results.record_failure(tmp_path, "bad", ValueError("K=99 needs more frames"))
    rows, problems = results.read_parts(tmp_path)
    assert len(rows) == 3
    assert [p[1] for p in problems] == ["ValueError: K=99 needs more frames"]
    results.write_part(_rows(), tmp_path, stage="cv", job="bad")
    assert results.read_parts(tmp_path)[1] == []


def test_collect_merges_and_is_idempotent(tmp_path):
    results.write_part(_rows(condition="M1"), tmp_path / "r", stage="cv", job="a")
    results.write_part(_rows(condition="C1"), tmp_path / "r", stage="grid", job="b")
    out = tmp_path / "all.parquet"
    merged = results.collect(tmp_path / "r", out)
    again = results.collect(tmp_path / "r", out)
    assert len(merged) == len(again) == len(pd.read_parquet(out)) == 6
    assert set(merged.stage) == {"cv", "grid"}


def test_missing_columns_and_job_ids(tmp_path):
    with pytest.raises(ValueError, match="value"):
        results.write_part(_rows().drop(columns="value"), tmp_path, stage="cv", job="a")
    a = results.job_id({"fold": 1, "K": 4})
    assert a == results.job_id({"K": 4, "fold": 1}) != results.job_id({"fold": 2, "K": 4})
    assert "/" not in results.job_id("conditions.num_states=4/eval.fold=0")


def test_check_part_accepts_only_complete_parts_of_the_same_config(tmp_path):
    check = lambda job, chash="h1": results.check_part(tmp_path, "cv", job, chash)
    assert check("a") == results.PartCheck(False, "missing")
    path = results.write_part(
        _rows(), tmp_path, stage="cv", job="a", config_hash="h1", code_version="v1"
    )
    assert check("a") == results.PartCheck(True, "", ("v1",))
    assert not check("a", "h2").done and "h2" in check("a", "h2").reason
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])  # truncated (a copy cut short, a full disk)
    assert not check("a").done and check("a").reason.startswith("unreadable")
    path.write_bytes(b"PAR1" + bytes(100) + b"PAR1")  # corrupt
    assert not check("a").done and check("a").reason.startswith("unreadable")
    results.write_part(_rows(0), tmp_path, stage="cv", job="a", config_hash="h1")
    assert check("a") == results.PartCheck(False, "no rows")

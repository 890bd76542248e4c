"""Atomic outputs: complete files appear with normal permissions; failures leave nothing."""

import os
import stat

import pandas as pd
import pytest

from bouncelab.outputs import OutputPlan, atomic_path, to_json, write_csv, write_json


def test_written_file_has_umask_permissions(tmp_path):
    mask = os.umask(0o022)
    try:
        write_csv(pd.DataFrame({"a": [1]}), tmp_path / "x.csv")
    finally:
        os.umask(mask)
    mode = stat.S_IMODE((tmp_path / "x.csv").stat().st_mode)
    assert mode == 0o644


def test_interrupted_write_leaves_old_file_and_no_temp(tmp_path):
    target = tmp_path / "out.json"
    write_json({"v": 1}, target)
    with pytest.raises(KeyboardInterrupt), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise KeyboardInterrupt
    assert target.read_text().strip().endswith("}")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]


def test_json_nan_becomes_null():
    assert to_json({"x": float("nan")}, indent=None) == '{"x": null}'


def test_json_nan_inside_containers_and_strings():
    import numpy as np

    text = to_json({"name": "NaN-file.wav", "v": [1.0, np.inf, np.float64("nan")]}, indent=None)
    assert text == '{"name": "NaN-file.wav", "v": [1.0, null, null]}'


def test_plan_tolerates_a_folder_made_by_another_worker_meanwhile(tmp_path, monkeypatch):
    # the race of the archive's workers on the shared .tables/ folder (seen in CI as
    # "r0.wav: .../.tables: File exists"): the folder appears between the check and mkdir
    import pathlib

    shared = tmp_path / "o" / ".tables"
    real_mkdir = pathlib.Path.mkdir

    def racing_mkdir(self, *a, **kw):
        if self == shared and not shared.exists():
            real_mkdir(self)  # the other worker wins the race
        return real_mkdir(self, *a, **kw)

    monkeypatch.setattr(pathlib.Path, "mkdir", racing_mkdir)
    plan = OutputPlan()
    target = shared / "a.parquet"
    plan.add(target, option="--out")
    with plan:
        plan.tmp(target).write_text("x")
    assert target.read_text() == "x"
    # the folder was the other worker's: an abort of a second plan leaves it
    plan2 = OutputPlan()
    plan2.add(shared / "b.parquet", option="--out")
    plan2.tmp(shared / "b.parquet")
    plan2.abort()
    assert shared.is_dir() and not list(shared.glob(".b.parquet.*"))


def test_plan_makes_a_folder_again_that_another_worker_removed(tmp_path, monkeypatch):
    import tempfile

    shared = tmp_path / "o" / ".tables"
    real_mkstemp = tempfile.mkstemp
    calls = []

    def racing_mkstemp(*a, **kw):
        calls.append(1)
        if len(calls) == 1:
            shared.rmdir()  # another worker's abort removed the (empty) folder
        return real_mkstemp(*a, **kw)

    monkeypatch.setattr(tempfile, "mkstemp", racing_mkstemp)
    plan = OutputPlan()
    target = shared / "a.parquet"
    plan.add(target, option="--out")
    with plan:
        plan.tmp(target).write_text("y")
    assert target.read_text() == "y" and len(calls) == 2

"""Atomic outputs: complete files appear with normal permissions; failures leave nothing."""

import os
import stat

import pandas as pd
import pytest

from bouncelab.outputs import atomic_path, to_json, write_csv, write_json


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

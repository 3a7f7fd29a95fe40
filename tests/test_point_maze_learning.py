"""benchmarks/point_maze_learning.py's CSVs of a study's finished runs."""

from __future__ import annotations

import csv

import numpy as np

from benchmarks.point_maze_learning import write_csvs


def test_write_csvs(tmp_path):
    runs = [
        dict(
            label="shiro-hl-learned+code",
            seed=1,
            steps=np.array([4000, 8000, 12000]),
            rate=np.array([0.0, 0.67, 1.0]),
            seconds=61.26,
        ),
        dict(label="shiro-hl-learned", seed=0, steps=np.array([4000, 8000]), rate=np.array([0.0, 0.33]), seconds=30.0),
    ]
    runs_csv, curves_csv = write_csvs(runs, str(tmp_path / "out"))
    with open(runs_csv) as f:
        rows = list(csv.DictReader(f))
    assert [(r["run"], r["first_50"], r["first_80"], r["final"]) for r in rows] == [
        ("shiro-hl-learned+code", "8000.0", "12000.0", "1.0"),
        ("shiro-hl-learned", "nan", "nan", "0.33"),
    ]
    with open(curves_csv) as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 5 and rows[2] == {
        "run": "shiro-hl-learned+code",
        "seed": "1",
        "timesteps": "12000",
        "success_rate": "1.0",
    }

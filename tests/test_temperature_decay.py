"""benchmarks/temperature_decay.py on two synthetic run folders whose temperatures fall at known rates."""

from __future__ import annotations

import csv
import json
import math
import os
import struct
import sys

import numpy as np
import pytest
from matplotlib.figure import Figure

from benchmarks import temperature_decay


def write_run(folder, variant: str, rate: float) -> str:
    os.makedirs(folder)
    with open(os.path.join(folder, "config.json"), "w") as f:
        json.dump({"variant": variant, "env": "ShiroAntMaze-v0", "seed": 0}, f)
    steps = np.arange(2_500, 300_001, 2_500)
    with open(os.path.join(folder, "progress.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time/total_timesteps", "train/high_ent_coef", "train/high_entropy", "temperature/high_target_entropy"])
        for i, t in enumerate(steps):
            # an evaluation row between two training rows: no train/ values
            w.writerow([t, math.exp(-rate * t), -2.0 - 1e-5 * t, -15.0])
            if i % 10 == 0:
                w.writerow([t, "", "", ""])
    return str(folder)


def png_size(path) -> tuple[int, int]:
    """(width, height) in pixels from the PNG's signature and IHDR chunk (refused if it is not a PNG)."""
    with open(path, "rb") as f:
        head = f.read(24)
    assert head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR", f"{path} is not a PNG"
    return struct.unpack(">II", head[16:24])


def test_rates_adam_limits_table_and_figure(tmp_path, capsys, monkeypatch):
    paper = write_run(tmp_path / "paper", "shiro-hl-learned", 3e-6)
    code = write_run(tmp_path / "code", "shiro-hl-learned+code", 1.5e-6)
    runs = [temperature_decay.read_run(folder, "high") for folder in (paper, code)]
    assert [r["label"] for r in runs] == ["shiro-hl-learned", "shiro-hl-learned+code"]
    # Adam's limit: lr 3e-5 per temperature step, one per 10 env steps, every second in the code mode
    assert [r["adam_limit"] for r in runs] == pytest.approx([3e-6, 1.5e-6])
    rows = temperature_decay.summary(runs, 50_000, float("inf"))
    assert rows[0]["decay_per_step"] == pytest.approx(3e-6, rel=1e-6)
    assert rows[1]["decay_vs_first"] == pytest.approx(0.5, rel=1e-6)
    assert rows[1]["alpha_100k"] == pytest.approx(math.exp(-0.15), rel=1e-6)
    assert rows[0]["late_entropy"] == pytest.approx(-2.0 - 1e-5 * np.arange(225_000, 300_001, 2_500).mean(), rel=1e-3)
    saved = []
    savefig = Figure.savefig

    def keep(fig, *args, **kwargs):
        saved.append(fig)
        return savefig(fig, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", keep)
    argv = ["temperature_decay.py", paper, code, "--out", str(tmp_path / "f.png"), "--csv", str(tmp_path / "d.csv")]
    monkeypatch.setattr(sys, "argv", argv)
    temperature_decay.main()
    # two panels, temperatures (log axis) and entropies, a line per run each; 10 x 3.8 inches at 110 dpi
    (fig,) = saved
    assert [ax.get_ylabel() for ax in fig.axes] == ["high-level temperature alpha", "high-level policy entropy (-log pi)"]
    assert fig.axes[0].get_yscale() == "log"
    assert [len(ax.get_lines()) for ax in fig.axes] == [2, 3], "a line per run; the target entropy on the right"
    assert png_size(tmp_path / "f.png") == (1100, 418)
    with open(tmp_path / "d.csv") as f:
        assert [r["run"] for r in csv.DictReader(f)] == ["shiro-hl-learned", "shiro-hl-learned+code"]
    assert "decay_vs_first" in capsys.readouterr().out


def test_a_level_without_temperature_is_refused(tmp_path):
    folder = write_run(tmp_path / "paper", "shiro-hl-learned", 3e-6)
    with pytest.raises(SystemExit, match="no train/low_ent_coef"):
        temperature_decay.read_run(folder, "low")

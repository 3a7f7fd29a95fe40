"""Logger output formats: a CSV log that a resumed run continues instead of overwriting."""

from __future__ import annotations

import csv
import os

from stable_baselines3.common.logger import CSVOutputFormat


class AppendingCSVOutputFormat(CSVOutputFormat):
    """SB3's CSV format, continuing an existing file: its header is kept and new rows are appended.

    ``resume_step``: rows logged after this ``time/total_timesteps`` (by a run that went on past its last
    checkpoint before it was killed) are dropped first, so the resumed run's rows are not doubled.
    """

    def __init__(self, filename: str, resume_step: int | None = None) -> None:
        if resume_step is None or not os.path.exists(filename):
            super().__init__(filename)
            return
        with open(filename, newline="") as f:
            rows = list(csv.reader(f))
        header, body = (rows[0], rows[1:]) if rows else ([], [])
        col = header.index("time/total_timesteps") if "time/total_timesteps" in header else None
        keep = [r for r in body if len(r) == len(header) and (col is None or not r[col] or float(r[col]) <= resume_step)]
        with open(filename, "w", newline="") as f:
            writer = csv.writer(f)
            if header:
                writer.writerow(header)
            writer.writerows(keep)
        self.file = open(filename, "r+")
        self.file.seek(0, os.SEEK_END)
        self.keys = list(header)
        self.separator = ","
        self.quotechar = '"'

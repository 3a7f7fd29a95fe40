"""Logger output formats for resumed runs: a CSV log that is continued instead of overwritten, and a
TensorBoard stream whose steps after the checkpoint are purged, so that no step appears twice."""

from __future__ import annotations

import csv
import os
import warnings

from stable_baselines3.common.logger import CSVOutputFormat
from stable_baselines3.common.logger import TensorBoardOutputFormat as SB3TensorBoardOutputFormat

from sb3_shiro.common.files import naming, replacing

STEP_KEY = "time/total_timesteps"


def resumed_rows(header: list[str], body: list[list[str]], resume_step: int) -> list[list[str]]:
    """The rows of a CSV log that a run resumed at ``resume_step`` keeps: those logged up to that step,
    each evaluation (a row with ``eval/`` values) once: the last row of its step, the one of the run that went
    on. A row without a step counts as logged at the step of the row before it."""
    col = header.index(STEP_KEY) if STEP_KEY in header else None
    eval_cols = [i for i, key in enumerate(header) if key.startswith("eval/")]
    kept: list[tuple[float, bool, list[str]]] = []
    last = 0.0
    for row in body:
        is_eval = any(row[j] for j in eval_cols)
        if col is not None and row[col]:
            last = float(row[col])
        if last <= resume_step:
            kept.append((last, is_eval, row))
    final_eval_row = {step: i for i, (step, is_eval, _) in enumerate(kept) if is_eval}
    return [row for i, (step, is_eval, row) in enumerate(kept) if not is_eval or final_eval_row[step] == i]


class AppendingCSVOutputFormat(CSVOutputFormat):
    """SB3's CSV format, continuing an existing file: its header is kept and new rows are appended.

    ``resume_step``: the file is first cut back to the rows ``resumed_rows`` keeps (a run killed after its
    last checkpoint went on logging; the resumed run logs those steps again), rewritten atomically with
    ``\\n`` line ends, as SB3 writes them.
    """

    def __init__(self, filename: str, resume_step: int | None = None) -> None:
        self.filename = filename
        if resume_step is None or not os.path.exists(filename):
            super().__init__(filename)
            return
        with open(filename, newline="") as f:
            rows = list(csv.reader(f))
        header, body = (rows[0], rows[1:]) if rows else ([], [])
        whole = [r for r in body if len(r) == len(header)]
        if len(whole) < len(body):
            warnings.warn(f"{filename}: {len(body) - len(whole)} rows with a wrong number of fields dropped", stacklevel=2)
        keep = resumed_rows(header, whole, resume_step)
        with replacing(filename) as tmp, open(tmp, "w", newline="") as f:
            writer = csv.writer(f, lineterminator="\n")
            if header:
                writer.writerow(header)
            writer.writerows(keep)
            f.flush()
            os.fsync(f.fileno())
        self.file = open(filename, "r+")
        self.file.seek(0, os.SEEK_END)
        self.keys = list(header)
        self.separator = ","
        self.quotechar = '"'

    def write(self, key_values: dict, key_excluded: dict, step: int = 0) -> None:
        """SB3's write; a failed write (a full disk) names the file."""
        with naming(self.filename):
            super().write(key_values, key_excluded, step)


class TensorBoardOutputFormat(SB3TensorBoardOutputFormat):
    """SB3's TensorBoard format; ``purge_step`` (a resumed run: its checkpoint's step + 1) marks the events
    file so that TensorBoard drops the events of the earlier files from that step on (TensorBoard's own
    mechanism for restarts), and every step is shown once."""

    def __init__(self, folder: str, purge_step: int | None = None) -> None:
        self.folder = folder
        if purge_step is None:
            super().__init__(folder)
            return
        from torch.utils.tensorboard import SummaryWriter

        self.writer = SummaryWriter(log_dir=folder, purge_step=purge_step)
        self._is_closed = False

    def write(self, key_values: dict, key_excluded: dict, step: int = 0) -> None:
        """SB3's write; a failed write of the events file names its folder."""
        with naming(self.folder):
            super().write(key_values, key_excluded, step)

    def close(self) -> None:
        with naming(self.folder):
            super().close()

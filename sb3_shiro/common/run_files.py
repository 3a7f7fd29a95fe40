"""The names of the files in a run's folder, in one place for the code that writes them (``runs``, ``callbacks``)
and the code that reads them (``plotting``, ``failures``)."""

from __future__ import annotations

CONFIG_FILE = "config.json"
DONE_FILE = "done.json"
LOCK_FILE = "run.lock"
#: The folder of the run's ``step_<N>`` checkpoints.
CHECKPOINTS_DIR = "checkpoints"
#: SB3's CSV log.
PROGRESS_FILE = "progress.csv"
#: The evaluations: the name SB3's ``EvalCallback`` writes too, so that rl-zoo3's runs read the same.
EVALUATIONS_FILE = "evaluations.npz"
#: The temporary the evaluations are written to, then renamed: ``np.savez`` adds ".npz" to a name without it.
EVALUATIONS_TMP = EVALUATIONS_FILE + ".tmp.npz"
#: The key of ``evaluations.npz`` holding the movable blocks' final x, y, z per episode, (n_evals, episodes,
#: 3 * n_blocks), for an env whose step info reports them (AntPush, AntFall) and for none other.
BLOCK_KEY = "final_block_xyz"

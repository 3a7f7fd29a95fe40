"""Run ``sb3-shiro ARGS`` and SIGKILL it at an exact point of its checkpointing, so the kill tests need no timing.

``python tests/kill_switch.py STEP WHEN ARGS...``: WHEN ``after`` kills the process once the checkpoint at STEP is
complete (renamed into place, before anything else runs); ``during`` kills it while that checkpoint is being
written (its model and replay buffer written under the temporary name; its state file just opened, empty, and no
manifest).
"""

from __future__ import annotations

import os
import signal
import sys

from sb3_shiro import checkpoints, cli


def _kill() -> None:
    sys.stdout.flush()
    os.kill(os.getpid(), signal.SIGKILL)


def arm(step: int, when: str) -> None:
    """Patch the checkpoint writer to kill this process at ``step``, ``when`` ('after' or 'during')."""
    if when == "after":
        save = checkpoints.save_checkpoint

        def save_then_kill(model, root, keep_last=checkpoints.KEEP_LAST):
            path = save(model, root, keep_last)
            if model.num_timesteps == step:
                _kill()
            return path

        checkpoints.save_checkpoint = save_then_kill
    elif when == "during":
        state = checkpoints._checkpoint_state

        def kill_mid_write(model):
            if model.num_timesteps == step:
                _kill()
            return state(model)

        checkpoints._checkpoint_state = kill_mid_write
    else:
        raise ValueError(f"WHEN must be 'after' or 'during', got {when!r}")


if __name__ == "__main__":
    arm(int(sys.argv[1]), sys.argv[2])
    sys.exit(cli.main(sys.argv[3:]))

"""Run a stage script and SIGKILL it in the middle of training step K (0-based, after its optimizer step).

``python tests/kill_at_step.py K stages/train_ddm.py ARGS...``: no cleanup of any kind runs, as
with ``kill -9``.  The hook is the training loop's call of ``ema_decay_at`` (once per step).
"""
import os
import runpy
import signal
import sys
from pathlib import Path

import uniclothdiff.train.loop as training


def main(argv: list[str]) -> None:
    kill_at, script = int(argv[0]), argv[1]
    decay = training.ema_decay_at

    def ema_decay_at(t, cfg):
        if t == kill_at:
            os.kill(os.getpid(), signal.SIGKILL)
        return decay(t, cfg)

    training.ema_decay_at = ema_decay_at
    sys.argv = argv[1:]
    sys.path[0] = str(Path(script).resolve().parent)  # as `python SCRIPT` would have it
    runpy.run_path(script, run_name="__main__")


if __name__ == "__main__":
    main(sys.argv[1:])

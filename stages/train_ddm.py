"""DVC stage `train_ddm`: see `uniclothdiff train_ddm --help` and docs/architecture.md.

Runs on one process, or on several with `torchrun --nproc_per_node N stages/train_ddm.py ...`.
"""
from _run import run

if __name__ == "__main__":
    run("train_ddm")

"""DVC stage `train_dpm`: see `uniclothdiff train_dpm --help` and docs/architecture.md.

Runs on one process, or on several with `torchrun --nproc_per_node N stages/train_dpm.py ...`.
"""
from _run import run

if __name__ == "__main__":
    run("train_dpm")

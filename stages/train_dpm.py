"""DVC stage `train_dpm`: see `uniclothdiff train_dpm --help` and docs/architecture.md.

Runs on one process, or on several with `torchrun --nproc_per_node N stages/train_dpm.py ...`.
"""
import sys

from uniclothdiff.cli import main

if __name__ == "__main__":
    sys.exit(main(["train_dpm", *sys.argv[1:]]))

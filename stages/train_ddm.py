"""DVC stage `train_ddm`: see `uniclothdiff train_ddm --help` and docs/architecture.md.

Runs on one process, or on several with `torchrun --nproc_per_node N stages/train_ddm.py ...`.
"""
import sys

from uniclothdiff.cli import main

if __name__ == "__main__":
    sys.exit(main(["train_ddm", *sys.argv[1:]]))

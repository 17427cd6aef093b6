"""DVC stage `train_gnn`: see `uniclothdiff train_gnn --help` and docs/architecture.md.

Runs on one process, or on several with `torchrun --nproc_per_node N stages/train_gnn.py ...`.
"""
import sys

from uniclothdiff.cli import main

if __name__ == "__main__":
    sys.exit(main(["train_gnn", *sys.argv[1:]]))

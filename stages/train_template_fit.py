"""DVC stage `train_template_fit`: see `uniclothdiff train_template_fit --help` and docs/architecture.md.

Runs on one process, or on several with `torchrun --nproc_per_node N stages/train_template_fit.py ...`.
"""
import sys

from uniclothdiff.cli import main

if __name__ == "__main__":
    sys.exit(main(["train_template_fit", *sys.argv[1:]]))

"""DVC stage `train_template_fit`: see `uniclothdiff train_template_fit --help` and docs/architecture.md.

Runs on one process, or on several with `torchrun --nproc_per_node N stages/train_template_fit.py ...`.
"""
from _run import run

if __name__ == "__main__":
    run("train_template_fit")

"""DVC stage `train_gnn`: see `uniclothdiff train_gnn --help` and docs/architecture.md.

Runs on one process, or on several with `torchrun --nproc_per_node N stages/train_gnn.py ...`.
"""
from _run import run

if __name__ == "__main__":
    run("train_gnn")

"""DVC stage `fuse`: see `uniclothdiff fuse --help` and docs/architecture.md."""
from _run import run

if __name__ == "__main__":
    run("fuse")

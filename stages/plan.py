"""DVC stage `plan`: see `uniclothdiff plan --help` and docs/architecture.md."""
from _run import run

if __name__ == "__main__":
    run("plan")

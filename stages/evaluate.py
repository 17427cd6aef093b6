"""DVC stage `evaluate`: see `uniclothdiff evaluate --help` and docs/architecture.md."""
from _run import run

if __name__ == "__main__":
    run("evaluate")

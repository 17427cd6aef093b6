"""DVC stage `simulate`: see `uniclothdiff simulate --help` and docs/architecture.md."""
from _run import run

if __name__ == "__main__":
    run("simulate")

"""DVC stage `assets`: see `uniclothdiff assets --help` and docs/architecture.md."""
from _run import run

if __name__ == "__main__":
    run("assets")

"""DVC stage `headline@<garment>`: see `uniclothdiff headline --help` and docs/architecture.md."""
from _run import run

if __name__ == "__main__":
    run("headline")

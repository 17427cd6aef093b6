"""DVC stage `report`: see `uniclothdiff report --help` and docs/architecture.md."""
from _run import run

if __name__ == "__main__":
    run("report")

"""DVC stage `report`: see `uniclothdiff report --help` and docs/architecture.md."""
import sys

from uniclothdiff.cli import main

if __name__ == "__main__":
    sys.exit(main(["report", *sys.argv[1:]]))

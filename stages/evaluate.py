"""DVC stage `evaluate`: see `uniclothdiff evaluate --help` and docs/architecture.md."""
import sys

from uniclothdiff.cli import main

if __name__ == "__main__":
    sys.exit(main(["evaluate", *sys.argv[1:]]))

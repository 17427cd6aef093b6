"""DVC stage `plan`: see `uniclothdiff plan --help` and docs/architecture.md."""
import sys

from uniclothdiff.cli import main

if __name__ == "__main__":
    sys.exit(main(["plan", *sys.argv[1:]]))

"""DVC stage `fuse`: see `uniclothdiff fuse --help` and docs/architecture.md."""
import sys

from uniclothdiff.cli import main

if __name__ == "__main__":
    sys.exit(main(["fuse", *sys.argv[1:]]))

"""DVC stage `assets`: see `uniclothdiff assets --help` and docs/architecture.md."""
import sys

from uniclothdiff.cli import main

if __name__ == "__main__":
    sys.exit(main(["assets", *sys.argv[1:]]))

"""DVC stage `deploy`: see `uniclothdiff deploy --help`, docs/deploy.md and docs/architecture.md."""
import sys

from uniclothdiff.cli import main

if __name__ == "__main__":
    sys.exit(main(["deploy", *sys.argv[1:]]))

"""What every stage script does: run its `uniclothdiff` verb with the package of the working tree
the script lies in, ahead of any installed copy.

`dvc exp run --queue` and `--temp` run a stage in a copy of the repository; with the package
installed in editable mode, a plain `import uniclothdiff` would load the main workspace's code
while DVC hashed the copy's. Putting this tree's root first on the path makes every run execute
the code its `dvc.lock` entry names.
"""
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run(verb: str) -> None:
    """Call `uniclothdiff VERB ARGS...` with this checkout's package; exit with its code."""
    if sys.path[:1] != [str(ROOT)]:
        sys.path.insert(0, str(ROOT))
    from uniclothdiff.cli import main

    sys.exit(main([verb, *sys.argv[1:]]))

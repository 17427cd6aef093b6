"""Publish a params profile's results (e.g. params/repro.yaml, run by scripts/repro) under reports/<name>/.

A profile runs in a scratch checkout of a commit, so that the default study's committed outputs stay as
they are. Its report is copied in the layout of `reports/` (tables.md, metrics/, plots/, figures/,
timings.md, and the run's dvc.lock), with a header naming the commit it ran at, the profile file and the
wall time, and summary.md is written from the copied metrics (summary.py). The folder is replaced whole: a
failed copy leaves the previous results in place.

    python -m uniclothdiff.report.profile SCRATCH_ROOT reports/repro --commit SHA --profile params/repro.yaml \
        --wall-s 3456
"""
from __future__ import annotations

import argparse
import os
import shutil
import sys
from pathlib import Path

from .summary import write_summary
from .tables import relink

PARTS = ("tables.md", "timings.md", "metrics", "plots", "figures")  # under the scratch run's reports/


def header(commit: str, profile: str, wall_s: float, cores: int) -> str:
    return (f"> **Profile run.** `{profile}` at commit `{commit}` (a scratch checkout of that commit; "
            f"`bash scripts/repro` regenerates this folder). The whole run took {wall_s / 60:.1f} min of wall "
            f"time on {cores} cores; the time per stage is in [timings.md](timings.md), the run's lock in "
            f"[dvc.lock](dvc.lock). The code and params hashes below are the report stage's own.\n\n")


def publish(run_root: Path, dst: Path, commit: str, profile: str, wall_s: float, cores: int | None = None) -> Path:
    """Copy the scratch run's report (run_root/reports/..., run_root/dvc.lock) to dst, replacing dst whole."""
    run_root, dst = Path(run_root), Path(dst)
    src = run_root / "reports"
    missing = [p for p in (*PARTS, "../dvc.lock") if not (src / p).exists()]
    if missing:
        raise ValueError(f"{run_root}: the profile run lacks {', '.join(m.lstrip('./') for m in missing)} "
                         f"(did `dvc repro` and `uniclothdiff timings` finish?)")
    staging = dst.with_name(f".{dst.name}.staging")
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir(parents=True)
    for p in PARTS:
        (shutil.copytree if (src / p).is_dir() else shutil.copy2)(src / p, staging / p)
    shutil.copy2(run_root / "dvc.lock", staging / "dvc.lock")
    tables = staging / "tables.md"
    tables.write_text(header(commit, profile, wall_s, cores or os.cpu_count() or 1)
                      + relink(tables.read_text(), staging))
    write_summary(staging)  # from the copied metrics, by this checkout's code: an older commit's run has none
    old = dst.with_name(f".{dst.name}.old")
    shutil.rmtree(old, ignore_errors=True)
    if dst.exists():
        os.replace(dst, old)
    os.replace(staging, dst)
    shutil.rmtree(old, ignore_errors=True)
    return dst


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_root", help="the scratch checkout the profile ran in")
    ap.add_argument("dst", help="e.g. reports/repro")
    ap.add_argument("--commit", required=True)
    ap.add_argument("--profile", required=True, help="the params file the run used")
    ap.add_argument("--wall-s", type=float, required=True)
    args = ap.parse_args(argv)
    try:
        out = publish(Path(args.run_root), Path(args.dst), args.commit, args.profile, args.wall_s)
    except (ValueError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"profile: {args.profile} at {args.commit[:12]} -> {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

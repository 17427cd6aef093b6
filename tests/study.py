"""The suite's one tiny study: built once per test run by `dvc repro` in a scratch git + DVC copy of the
project, shared read-only by every test that needs a finished study, and cloned (git clone + the shared
DVC cache) by the tests that change it.

Garments: the square cloth and a long-sleeve shirt under a key with a hyphen (`long-sleeve`), so the
study also checks that a garment name is never parsed back out of a stage or folder name.

Every scratch copy's compiled simulator kernels (numba's cache, `uniclothdiff/sim/__pycache__`) are the
project checkout's own folder, linked: numba keys its cache by the source's content, so each kernel
compiles once per checkout, not once per copy and stage process.
"""
from __future__ import annotations

import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import yaml
from helpers import ROOT, run, tiny_params_dict

LONG_SLEEVE = "long-sleeve"
GARMENTS = ("cloth", LONG_SLEEVE)
# Every model trains this many steps (tiny params: a checkpoint every 2), so a kill after step 3 or 4
# resumes from a checkpoint before it (tests/test_train_stages.py).
STEPS = 6
GIT = ["git", "-c", "user.name=test", "-c", "user.email=test@example.com"]
KERNELS = Path("uniclothdiff") / "sim" / "__pycache__"


def study_params() -> dict:
    """The tiny params with the study's two garments and STEPS training steps per model."""
    d = tiny_params_dict()
    d["garments"] = list(GARMENTS)
    specs = d["assets"]["specs"]
    specs[LONG_SLEEVE] = {**specs["longsleeve"], "resolution": 7}
    d["evaluate"]["horizon"][LONG_SLEEVE] = 2
    d["plan"]["tasks"][LONG_SLEEVE] = ["pull"]
    d["plan"]["fold_task"][LONG_SLEEVE] = "pull"
    for kind in ("dpm", "ddm", "gnn", "template_fit"):
        d[kind]["steps"] = STEPS
    return d


def share_compiled_kernels(dst: Path) -> None:
    """Link dst's numba cache folder to the project checkout's (made if absent)."""
    shared = ROOT / KERNELS
    shared.mkdir(exist_ok=True)
    link = dst / KERNELS
    if link.is_symlink() or link.exists():
        return
    link.symlink_to(shared, target_is_directory=True)


def scratch_study(dst: Path, params: dict) -> Path:
    """A git + DVC copy of the project's code in dst (no data, reports or dvc.lock) with these params."""
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, capture_output=True,
                           text=True, check=True).stdout.split()
    for f in files:
        if f.startswith(("data/", "reports/")) or f == "dvc.lock" or not (ROOT / f).is_file():
            continue
        (dst / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / f, dst / f)
    (dst / "params.yaml").write_text(yaml.safe_dump(params))
    share_compiled_kernels(dst)
    run(["git", "init", "-q"], dst)
    # dvclive reads the current commit, as in any real checkout of the project.
    run(["git", "add", "-A"], dst)
    run([*GIT, "commit", "-qm", "scratch"], dst)
    run(["dvc", "config", "core.analytics", "false"], dst)
    return dst


@dataclass(frozen=True)
class Study:
    """A finished tiny study: its folder, and what its first and second `dvc repro` printed."""

    root: Path
    first_repro: str
    second_repro: str


def build_study(dst: Path) -> Study:
    """The study in dst: `dvc repro` twice, then its dvc.lock and reports committed (data and models stay in
    its DVC cache), so that a clone plus the cache is the finished study."""
    scratch_study(dst, study_params())
    first = run(["dvc", "repro"], dst)
    second = run(["dvc", "repro"], dst)
    run(["git", "add", "-A"], dst)
    run([*GIT, "commit", "-qm", "the tiny study, reproduced"], dst)
    (dst / "first_repro.log").write_text(first)
    (dst / "second_repro.log").write_text(second)
    return Study(dst, first, second)


def load_study(dst: Path) -> Study:
    return Study(dst, (dst / "first_repro.log").read_text(), (dst / "second_repro.log").read_text())


def copy_study(study: Study, dst: Path) -> Path:
    """A clone of the finished study in dst that reads and writes the study's DVC cache: every output
    checked out, `dvc status` clean. Change it freely; the study itself stays as built."""
    run(["git", "clone", "-q", str(study.root), str(dst)], dst.parent)
    run(["dvc", "cache", "dir", "--local", str(study.root / ".dvc" / "cache")], dst)
    run(["dvc", "checkout", "-q"], dst)
    share_compiled_kernels(dst)
    return dst


def stages_run(out: str) -> set[str]:
    """The stages a `dvc repro` / `dvc exp run` output says it ran."""
    return {line.split("'")[1] for line in out.splitlines() if line.startswith("Running stage '")}


def lock_outs(project: Path, stage: str) -> dict[str, str]:
    """md5 of every output DVC recorded for a stage in project's dvc.lock."""
    lock = yaml.safe_load((project / "dvc.lock").read_text())["stages"]
    return {o["path"]: o["md5"] for o in lock[stage]["outs"]}


def set_params(project: Path, edit) -> None:
    """Rewrite project's params.yaml after edit(params dict)."""
    p = yaml.safe_load((project / "params.yaml").read_text())
    edit(p)
    (project / "params.yaml").write_text(yaml.safe_dump(p))

"""scripts/scaling on a clone of the tiny study: the first share whose experiment fails stops the study with
an error naming it, and nothing is published."""
from helpers import run, run_status
from study import GIT

# Shares of the failing run: train_subset 7 is outside the params schema's (0, 1], so its experiment's first
# train stage refuses it at once. It comes first: the test trains nothing, and share 0.5 must never run.
SHARES = "7 0.5"


def _publish_placeholders(project) -> dict:
    """Commit stand-ins for a published scaling study (reports/scaling.md and its figure): {path: bytes}."""
    published = {project / "reports" / "scaling.md": b"the published scaling study\n",
                 project / "reports" / "figures" / "scaling.png": b"the published figure\n"}
    for path, content in published.items():
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(content)
    run(["git", "add", *(str(p.relative_to(project)) for p in published)], project)
    run([*GIT, "commit", "-qm", "a published scaling study"], project)
    return published


def test_a_failing_share_stops_the_scaling_study_naming_it_and_publishes_nothing(study_copy):
    project = study_copy
    published = _publish_placeholders(project)
    # UNICLOTHDIFF_SKIP_SETUP: the clone has no .venv; the script runs this venv's dvc and python.
    done = run_status(["bash", "scripts/scaling"], project, SCALING_SUBSETS=SHARES, UNICLOTHDIFF_SKIP_SETUP="1")
    out = done.stdout + done.stderr
    assert done.returncode == 1, out
    assert "train_subset = 7" in done.stderr  # the experiment ran, and its first train stage refused the share
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("error: scaling share 7 failed (experiment scale-7") and "nothing published" in last
    assert "scale-0.5" not in out  # stopped at the first failure
    assert {path: path.read_bytes() for path in published} == published
    assert run(["git", "status", "--porcelain"], project) == ""  # params.yaml and the rest as committed
    refs = run(["git", "for-each-ref", "--format=%(refname)", "refs/exps"], project).split()
    assert not [r for r in refs if r.endswith(("/scale-7", "/scale-0.5"))], refs

"""The training loop's dvclive curves: always rewritten whole from the rows a checkpoint holds."""
from __future__ import annotations


def open_live(live_dir, logged: list[dict]):
    """A fresh dvclive folder holding the rows logged up to the checkpoint (none on a fresh run).

    Curves are always rewritten from the checkpoint's log, never appended to, so a resumed run,
    a forced rerun of a finished one and an uninterrupted one write the same bytes.
    """
    from dvclive import Live  # imports dvc: slow, and only rank 0 with a live_dir needs it

    # resume=False: dvclive deletes the old curves (rows after the checkpoint died with a killed run).
    # dvcyaml=False: never write dvc.yaml; save_dvc_exp=False: never create a DVC experiment.
    live = Live(dir=str(live_dir), resume=False, save_dvc_exp=False, dvcyaml=False, report=None)
    for row in logged:
        log_row(live, row)
    return live


def log_row(live, row: dict) -> None:
    """One logged row (its step and metrics) into a dvclive Live."""
    live.step = row["step"]
    for k in sorted(row):  # the checkpoint's JSON sorts keys; metrics.json keeps the logging order
        if k != "step":
            live.log_metric(k, row[k])
    live.next_step()

"""The arguments of every `uniclothdiff` verb (cli.py's stage table pairs them with the verbs' functions).

Data only: each option is (flags, keywords of argparse's add_argument); a ("where", options) pair is a
mutually exclusive group. The train verbs' options come from their kind's registry record (train_options).
"""
from __future__ import annotations


def opt(*flags, **kw) -> tuple:
    """One argparse argument of a verb: its flags and add_argument's keywords."""
    return flags, kw


PARAMS = opt("--params", default="params.yaml", help="params file")
# A verb working on one garment: --garment, --params and --assets, then its own options.
GARMENT = (opt("--garment", required=True, help="garment to work on (one of params.yaml's garments)"), PARAMS,
           opt("--assets", default="data/assets", help="garment templates (assets stage output)"))
MODELS = opt("--models", default="models", help="train stage outputs")


def train_options(kind) -> tuple:
    """The options of the train verb of a kind (registry.Kind): its variants, data, outputs."""
    variant = (opt("--variant", required=True, choices=list(kind.variants),
                   help="the diffusion model or its regression ablation"),) if kind.variants else ()
    perceived = () if kind.perception else (
        opt("--fuse", default="data/fuse", help="fuse stage output (reads the episode frames of <fuse>/<garment>)"),
        opt("--perception", default="models/dpm", help="DPM models (reads <perception>/<garment>-diffusion): "
                                                       "the perceived histories"))
    return GARMENT + variant + (
        opt("--data", default=f"data/{kind.input_stage}", help="training data (reads <data>/<garment>)"),
        opt("--out", default=f"models/{kind.name}", help="writes <out>/<garment>[-<variant>]/model.*"),
        opt("--metrics", required=True, help="metrics JSON to write"),
        opt("--live", required=True, help="dvclive folder")) + perceived


OPTIONS = {
    "assets": (PARAMS, opt("--out", default="data/assets", help="output folder (templates + manifest.json)")),
    "simulate": GARMENT + (opt("--out", default="data/simulate", help="writes <out>/<garment>/"),),
    "fuse": GARMENT + (
        opt("--simulate", default="data/simulate", help="simulate stage output (reads <simulate>/<garment>)"),
        opt("--out", default="data/fuse", help="writes <out>/<garment>/"),
        opt("--figure", default=None, help="write an example figure (PNG) of one saved observation")),
    "evaluate": GARMENT + (
        opt("--simulate", default="data/simulate", help="simulate stage output"),
        opt("--fuse", default="data/fuse", help="fuse stage output"), MODELS,
        opt("--captures", default=None, help="ingest output folder of this garment's real captures"),
        opt("--metrics", default="reports/metrics", help="writes <metrics>/<garment>/*.json"),
        opt("--plots", default="reports/plots", help="writes <plots>/<garment>/*.csv")),
    "plan": GARMENT + (
        MODELS, opt("--metrics", default="reports/metrics", help="writes <metrics>/<garment>/plan.json"),
        opt("--plots", default="reports/plots", help="writes <plots>/<garment>/plan_*.csv")),
    "ingest": (
        opt("paths", nargs="+", metavar="PATH", help="capture files (PLY, PCD or NPZ `points`)"),
        opt("--garment", required=True, help="template the captures show (for later stages)"),
        opt("--params", default="params.yaml", help="params file (its fuse section)"),
        opt("--out", default="data/captures", help="writes <out>/<garment>/")),
    "headline": (
        opt("--garment", required=True, help="garment whose evaluate and plan metrics to read"),
        opt("--reports", default="reports", help="reads metrics/<garment>/*.json; writes metrics/<garment>/headline.json")),
    "report": (
        PARAMS, opt("--reports", default="reports", help="reads metrics/, plots/; writes tables.md, figures/"),
        opt("--data", default="data", help="reads assets/ and the simulate and fuse manifests")),
    "timings": (opt("--reports", default="reports", help="reads timings/*.json; writes timings.md"),),
    "scaling": (
        opt("--params", default="params.yaml", help="params file (its garments)"),
        opt("--baseline", required=True, metavar="COMMIT",
            help="the experiments' baseline commit, fraction 1 (its sha, a prefix, or its name in dvc exp show)"),
        opt("--experiment", required=True, action="append", dest="experiments", metavar="NAME",
            help="an experiment of the study derived from the baseline, repeated (scripts/scaling: "
                 "scale-<share>); the verb refuses if any is missing or failed"),
        opt("--exp-show", default=None, help="a saved `dvc exp show --json` output (else it is run on --baseline)"),
        opt("--reports", default="reports", help="writes scaling.md and figures/scaling.png")),
    "provenance": (opt("code_hash", nargs="?", metavar="CODE_HASH", help="a report's or a bundle's code hash"),),
    "deploy": (
        PARAMS, MODELS, opt("--assets", default="data/assets", help="garment templates"),
        opt("--fuse", default="data/fuse", help="held-out observations for the fresh-process check"),
        opt("--out", default="models/bundle", help="the bundle folder to write"),
        opt("--metrics", default="reports/deploy.json", help="metrics JSON to write (numbers only)"),
        opt("--provenance", default="reports/bundle.json",
            help="JSON of the bundle id and its code and params hashes (git-tracked)"),
        opt("--threads", type=int, default=1, help="torch threads of the check (in-process and fresh)")),
    "serve": (
        opt("--bundle", default="models/bundle", help="bundle folder (verified against its manifest)"),
        opt("--host", default="127.0.0.1", help="anything but loopback needs a token"),
        opt("--port", type=int, default=8000, help="TCP port"),
        opt("--token-file", default=None, help="file whose first line is the bearer token (else $UNICLOTHDIFF_TOKEN)"),
        opt("--threads", type=int, default=None, help="torch threads (default: torch's)"),
        opt("--log-level", default="info", choices=["critical", "error", "warning", "info", "debug"],
            help="uvicorn's log level (info and debug log every request)"),
        opt("--self-check", action="store_true", help="before serving, repeat the bundle's check plans "
                                                      "here and refuse to start if they differ")),
    "plan-once": (
        opt("capture", metavar="CAPTURE", help="PLY / PCD / NPZ `points` cloud (or NPZ `mesh`)"),
        opt("--goal", required=True, help="NPZ `mesh` (V, 3), or a cloud file like CAPTURE"),
        opt("--garment", required=True, help="a garment of the bundle"),
        ("where", (opt("--bundle", default="models/bundle", help="plan in this process from a bundle (default)"),
                   opt("--url", default=None, help="or ask a running service, e.g. http://127.0.0.1:8000"))),
        opt("--token-file", default=None, help="with --url: bearer token file (else $UNICLOTHDIFF_TOKEN)"),
        opt("--embodiment", default="gripper", choices=["gripper", "hand"],
            help="must be the one the garment's DDM was trained for"),
        opt("--method", default=None, choices=["cem", "mppi"], help="planner (default: the bundle's plan params)"),
        opt("--iterations", type=int, default=None, help="planner iterations (default: the bundle's)"),
        opt("--samples", type=int, default=None, help="action sequences per iteration (default: the bundle's)"),
        opt("--horizon", type=int, default=None, help="actions per plan (default: the bundle's)"),
        opt("--seed", type=int, default=None, help="request seed (default: the bundle's seed)"),
        opt("--uncertainty", action="store_true", help="add the per-vertex spread of DDM samples"),
        opt("--states", action="store_true", help="add the predicted states"),
        opt("--threads", type=int, default=None, help="torch threads (local planning)"),
        opt("--urdf", default=None, help="also solve joint positions for the waypoints (SAPIEN Pinocchio)"),
        opt("--ee-link", default=None, help="with --urdf: the end-effector link"),
        opt("--initial-qpos", default=None, help="with --urdf: comma-separated start joint positions"),
        opt("--out", default=None, help="write the plan JSON here (default: stdout)")),
}

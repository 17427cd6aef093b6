"""`uniclothdiff VERB ...`: one verb per pipeline stage (the DVC stage scripts call these).

Errors in params or inputs are one line on stderr (exit code 2); set UNICLOTHDIFF_TRACEBACK=1
to see the full traceback instead.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from .cli_options import OPTIONS, train_options
from .config import ConfigError, load_params


def _fail(msg: str) -> int:
    print(f"error: {msg}", file=sys.stderr)
    return 2


def cmd_assets(args) -> int:
    """Build the garment templates named in params into data/assets/."""
    from .assets.stage import build_assets, summary

    print(summary(build_assets(load_params(args.params), Path(args.out), args.params), Path(args.out)))
    return 0


class MissingInput(FileNotFoundError):
    """An upstream stage's output that is not there yet."""


def _require(upstream: dict[str, str]) -> None:
    """Every path of upstream ({path: stage that makes it}) exists, or a MissingInput naming the stage."""
    for need, stage in upstream.items():
        if not Path(need).exists():
            raise MissingInput(f"{need}: missing (run `dvc repro {stage}` first)")


def _garment_inputs(args, upstream: dict[str, str]):
    """Validated params, and the garment's template, after checking the upstream outputs exist.

    upstream maps a path that must exist to the stage that makes it.
    """
    from .assets import load_template

    params = load_params(args.params)
    if args.garment not in params.garments:
        raise ConfigError(f"--garment {args.garment!r}: not in garments = {params.garments}")
    template_path = Path(args.assets) / f"{args.garment}.npz"
    _require({str(template_path): "assets", **upstream})
    return params, load_template(template_path), template_path


def cmd_simulate(args) -> int:
    """Simulate dynamics episodes and perception states for one garment."""
    from .sim.stage import simulate_garment, summary

    params, template, path = _garment_inputs(args, {})
    print(summary(args.garment, simulate_garment(params, args.garment, template, path, Path(args.out) / args.garment)))
    return 0


def cmd_fuse(args) -> int:
    """Render, fuse and augment point clouds of one garment's simulated states."""
    from .perception.stage import fuse_garment, summary
    from .perception.figure import example_figure
    from .registry import stage_name

    sim_dir = Path(args.simulate) / args.garment
    params, template, _ = _garment_inputs(args, {str(sim_dir / "manifest.json"): stage_name("simulate", args.garment)})
    out = Path(args.out) / args.garment
    m = fuse_garment(params, args.garment, template, sim_dir, out)
    if args.figure:
        example_figure(out, template, Path(args.figure))
    print(summary(args.garment, m))
    return 0


def cmd_ingest(args) -> int:
    """Turn segmented real point clouds (PLY, PCD, NPZ; robot base frame) into observations."""
    from .perception.ingest import ingest

    params = load_params(args.params)
    out = Path(args.out) / args.garment
    m = ingest([Path(p) for p in args.paths], args.garment, params.fuse, params.seed, out)
    print(f"ingest {args.garment}: {m['counts']['observations']} captures -> {out}")
    return 0


def cmd_train(args) -> int:
    """Train one model of a kind (args.kind, registry.KINDS) for one garment (and variant)."""
    from .registry import KINDS, ModelRef, stage_name
    from .train.fitting import PerceptionSource, fit, summary

    record = KINDS[args.kind]
    ref = ModelRef(args.kind, args.garment, getattr(args, "variant", None))
    data = Path(args.data) / args.garment
    upstream, source = {str(data / "manifest.json"): ref.input_stage}, None
    if not record.perception:  # a dynamics model: the DPM's estimates of the episodes' frames
        dpm = ModelRef("dpm", args.garment, "diffusion")
        source = PerceptionSource(Path(args.perception) / dpm.item, Path(args.fuse) / args.garment)
        upstream.update({str(source.fuse_dir / "manifest.json"): stage_name("fuse", args.garment),
                         str(source.dpm_dir / "model.safetensors"): dpm.stage})
    params, template, _ = _garment_inputs(args, upstream)
    m = fit(params, args.kind, args.garment, ref.variant or record.train_variants[0], template, data,
            Path(args.out) / ref.item, Path(args.metrics), Path(args.live), Path(".checkpoints") / ref.checkpoint_name,
            perception=source)
    if m:  # rank 0
        args.stage_timings = {"train_samples_per_s": m["train_samples_per_s"]}
        print(summary(ref, m))
    return 0


def _model_inputs(models: Path, refs) -> dict[str, str]:
    """Saved-model files a stage needs (registry.ModelRef), each mapped to the train stage that writes it."""
    return {str(models / ref.folder / "model.json"): ref.stage for ref in refs}


def cmd_evaluate(args) -> int:
    """Evaluate every model and baseline of one garment on its held-out episodes and observations."""
    from .evaluation.stage import evaluate_garment, summary
    from .registry import models_of, stage_name

    sim_dir, fuse_dir, models = Path(args.simulate) / args.garment, Path(args.fuse) / args.garment, Path(args.models)
    g = args.garment
    need = {str(sim_dir / "manifest.json"): stage_name("simulate", g),
            str(fuse_dir / "manifest.json"): stage_name("fuse", g), **_model_inputs(models, models_of(g))}  # all six
    if args.captures:
        need[str(Path(args.captures) / "manifest.json")] = "ingest"
    params, template, _ = _garment_inputs(args, need)
    r = evaluate_garment(params, g, template, sim_dir, fuse_dir, models, Path(args.metrics) / g,
                         Path(args.plots) / g, Path(args.captures) if args.captures else None)
    print(summary(g, r))
    return 0


def cmd_plan(args) -> int:
    """Closed-loop MPC trials of one garment in the simulator: success tables, EMD curves."""
    from .planning.stage import plan_garment, plan_models, summary

    g, models = args.garment, Path(args.models)
    perception, dynamics = plan_models(g)
    params, template, path = _garment_inputs(args, _model_inputs(models, (*perception.values(), *dynamics.values())))
    r = plan_garment(params, g, path, models, Path(args.metrics) / g, Path(args.plots) / g)
    args.stage_timings = {"mean_trial_wall_s": round(r["timings"]["mean_trial_wall_s"], 2)}
    print(summary(g, r))
    return 0


def cmd_report(args) -> int:
    """The paper's tables (reports/tables.md) and figures (reports/figures/results/) from this run's outputs."""
    from .report.stage import build_report

    params = load_params(args.params)
    r = build_report(params, Path(args.reports), Path(args.data))
    print(f"report: tables for {', '.join(r['garments'])} and {r['figures']} figures in {r['wall_s']:.1f} s -> "
          f"{Path(args.reports) / 'tables.md'}")
    return 0


def cmd_headline(args) -> int:
    """The garment's headline claims (reports/metrics/<garment>/headline.json, the study's DVC metrics) from its
    evaluate and plan metric files."""
    from .report.summary import FILES, write_headline

    folder = Path(args.reports) / "metrics" / args.garment
    lacking = [f for f in FILES.values() if not (folder / f).is_file()]
    if lacking:
        print(f"error: {folder}: no {', '.join(lacking)} (run the evaluate and plan stages of {args.garment})",
              file=sys.stderr)
        return 2
    out = write_headline(Path(args.reports), args.garment)
    print(f"headline {args.garment}: -> {out}")
    return 0


def cmd_timings(args) -> int:
    """The wall time per stage (reports/timings.md) from the timing files the stages wrote (reports/timings/)."""
    from .report.timings import TABLE, write_timings

    t = write_timings(Path(args.reports))
    print(f"timings: {len(t)} stage runs, {sum(r['wall_s'] for r in t.values()) / 60:.1f} min in all -> "
          f"{Path(args.reports) / TABLE}")
    return 0


def cmd_scaling(args) -> int:
    """The data-scaling study (reports/scaling.md, figures/scaling.png) from the named experiments' metrics
    and their baseline commit's."""
    from .report.scaling import exp_show_json, spans, write_scaling

    params = load_params(args.params)
    c = write_scaling(exp_show_json(args.exp_show, args.baseline), list(params.garments), Path(args.reports),
                      "bash scripts/scaling", args.baseline, args.experiments)
    print(f"scaling: {'; '.join(spans(c))} -> {Path(args.reports) / 'scaling.md'}")
    return 0


def cmd_provenance(args) -> int:
    """The code hash of this checkout, or (given CODE_HASH) the commits whose committed report names it."""
    from .report.provenance import REPORT, code_hash, commits_with_code

    if not args.code_hash:
        print(code_hash())
        return 0
    found = commits_with_code(args.code_hash)
    if not found:
        raise ValueError(f"code hash {args.code_hash}: no committed {REPORT} names it (run this in the repository)")
    for commit, subject in found:
        print(f"{commit[:12]} {subject}")
    return 0


def cmd_deploy(args) -> int:
    """Bundle the DPM, DDM, templates and planner params for a robot host (models/bundle), checked afresh."""
    from .registry import deployed_models, stage_name
    from .serve.stage import deploy, summary

    params = load_params(args.params)
    models, assets, fuse = Path(args.models), Path(args.assets), Path(args.fuse)
    need = {}
    for g in params.garments:
        need.update({str(assets / f"{g}.npz"): "assets", str(fuse / g / "manifest.json"): stage_name("fuse", g),
                     **_model_inputs(models, deployed_models(g).values())})
    _require(need)
    m, timings = deploy(params, models, assets, fuse, Path(args.out), Path(args.metrics), args.threads,
                        Path(args.provenance))
    args.stage_timings = {"garments": timings}
    print(summary(m, timings, Path(args.out)))
    return 0


def cmd_serve(args) -> int:
    """Serve /v1/estimate and /v1/plan over HTTP from a bundle (loopback unless a bearer token is set)."""
    from .serve.server import serve

    serve(args.bundle, args.host, args.port, args.token_file, args.threads, args.log_level, args.self_check)
    return 0


def cmd_plan_once(args) -> int:
    """Plan once for a capture file (segmented cloud: PLY, PCD or NPZ `points`, base frame) towards a goal file."""
    from .serve.once import add_joint_trajectory, plan_once, summary, write_plan

    budget = {k: getattr(args, k) for k in ("method", "iterations", "samples", "horizon") if getattr(args, k)}
    r = plan_once(args.garment, args.capture, args.goal, bundle=args.bundle, url=args.url, token_file=args.token_file,
                  embodiment=args.embodiment, budget=budget, seed=args.seed, uncertainty=args.uncertainty,
                  states=args.states, threads=args.threads)
    if args.urdf:
        add_joint_trajectory(r, args.urdf, args.ee_link, args.initial_qpos)
    write_plan(r, args.out)
    print(summary(args.garment, r, args.out), file=sys.stderr)
    return 0


def _stage_name(args) -> str:
    """The DVC stage this run is: the verb, `verb@garment` (foreach) or `verb@garment-variant` (matrix)."""
    from .registry import ModelRef, stage_name

    garment = getattr(args, "garment", None)
    if garment is None:
        return args.verb
    if getattr(args, "kind", None):
        return stage_name(args.verb, ModelRef(args.kind, garment, getattr(args, "variant", None)).item)
    return stage_name(args.verb, garment)


def _write_timing(args, wall_s: float) -> None:
    """The run's stage name, wall time and the machine's core count, with any finer timings the verb left
    in args.stage_timings: a side output for reports/timings.md (`uniclothdiff timings`), declared in no
    DVC stage, so wall times stay out of the results and out of dvc.lock."""
    from .data.npz import write_json

    path = Path(args.timing)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_json(path, {"stage": _stage_name(args), "verb": args.verb, "garment": getattr(args, "garment", None),
                      "variant": getattr(args, "variant", None), "wall_s": round(wall_s, 1),
                      "cpu_count": os.cpu_count(), **getattr(args, "stage_timings", {})})


def stage_table() -> list[tuple]:
    """Every verb: (name, function, options, defaults), the options from cli_options.py. The train verbs,
    one per kind of the model registry, sit between fuse and evaluate, as in the stage graph."""
    from .registry import KINDS

    verbs = {"assets": cmd_assets, "simulate": cmd_simulate, "fuse": cmd_fuse, "evaluate": cmd_evaluate,
             "plan": cmd_plan, "ingest": cmd_ingest, "headline": cmd_headline, "report": cmd_report,
             "timings": cmd_timings,
             "scaling": cmd_scaling, "provenance": cmd_provenance, "deploy": cmd_deploy, "serve": cmd_serve,
             "plan-once": cmd_plan_once}
    trains = [(f"train_{k.name}", cmd_train, train_options(k), {"kind": k.name, "doc": f"Train {k.title} for one "
                                                                                        "garment."})
              for k in KINDS.values()]
    rows = [(name, func, OPTIONS[name], {}) for name, func in verbs.items()]
    return rows[:3] + trains + rows[3:]


class _DefaultsHelp(argparse.ArgumentDefaultsHelpFormatter):
    """Every option's default in --help, except where there is none (None) or the help already names it."""

    def _get_help_string(self, action):
        if action.default is None or "(default" in (action.help or ""):
            return action.help
        return super()._get_help_string(action)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("uniclothdiff")
    except PackageNotFoundError:  # a source tree that is not installed
        from . import __version__

        return __version__


def build_parser() -> argparse.ArgumentParser:
    """The CLI from stage_table(): one subcommand per verb, its docstring as description, every default
    in --help, and --timing on every verb."""
    p = argparse.ArgumentParser(prog="uniclothdiff", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = p.add_subparsers(dest="verb", required=True, metavar="VERB")
    for name, func, options, defaults in stage_table():
        doc = defaults.get("doc", func.__doc__)
        s = sub.add_parser(name, help=doc, description=doc, formatter_class=_DefaultsHelp)
        s.set_defaults(func=func, **defaults)
        for flags, kw in options:
            if flags == "where":  # a mutually exclusive pair
                group = s.add_mutually_exclusive_group()
                for f, k in kw:
                    group.add_argument(*f, **k)
            else:
                s.add_argument(*flags, **kw)
        s.add_argument("--timing", default=None, metavar="JSON", help="write the run's wall time here")
    return p


def _expected_errors() -> tuple:
    """The errors reported as one line: bad params or inputs, a missing, corrupt or mismatched model file
    (CheckpointError) and a fanned-out item that failed. Each is looked up only if its module is loaded (a
    CheckpointError can only come from uniclothdiff.train.checkpoint, a MapItemError from uniclothdiff.flows), so
    that the verbs that never import them (assets, simulate, fuse) do not load them either."""
    found = [getattr(sys.modules.get(f"{__package__}.{module}"), name, None)
             for module, name in (("train.checkpoint", "CheckpointError"), ("flows", "MapItemError"))]
    return (ConfigError, ValueError, FileNotFoundError, *(e for e in found if e is not None))


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        t0 = time.time()
        rc = args.func(args)
        if rc == 0 and getattr(args, "timing", None):
            _write_timing(args, time.time() - t0)
        return rc
    except Exception as err:
        if os.environ.get("UNICLOTHDIFF_TRACEBACK"):
            raise
        if isinstance(err, ModuleNotFoundError) and err.name and err.name.split(".")[0] != __package__:
            # The base install (docs/deploy.md) lacks the study extra that the study verbs need.
            return _fail(f"{args.verb}: no module named {err.name!r} (not installed; the study verbs need the "
                         f"study extra: pip install -e '.[study]', or bash scripts/setup)")
        if not isinstance(err, _expected_errors()):
            raise
        return _fail(str(err).splitlines()[0] if str(err) else type(err).__name__)
    except KeyboardInterrupt:
        return _fail("interrupted; outputs of this run were not written")


if __name__ == "__main__":
    sys.exit(main())

"""The report stage: the paper's tables and figures regenerated from this run's outputs.

    paper.py       the paper's published Tables 1-5
    inputs.py      reads the stage outputs
    tables.py      markdown tables; figures.py matplotlib figures
    summary.py     summary.md: the paper's headline claims from the metric files alone (the README links it)
    provenance.py  the header's code and params hashes; the commits naming a code hash
    stage.py       the report stage (build_report, build_figures, render_tables)
    timings.py     reports/timings.md from the stages' timing files (`uniclothdiff timings`, not a stage)

Import from the modules: the package imports none of them, so `uniclothdiff provenance` (provenance.py)
runs on the base install, without matplotlib.
"""

# The study's DAG. Each stage names exactly the params, code and data it reads.
stages:
  assets:
    cmd: python stages/assets.py --params params.yaml --out data/assets --timing reports/timings/assets.json
    deps:
      - stages/assets.py
      - uniclothdiff/assets
      - uniclothdiff/data/npz.py
    params:
      - seed
      - garments
      - assets
    outs:
      - data/assets
    metrics:
      - reports/timings/assets.json:
          cache: false

  simulate:
    foreach: ${garments}
    do:
      cmd: >-
        python stages/simulate.py --garment ${item} --assets data/assets --out data/simulate
        --timing reports/timings/simulate-${item}.json
      deps:
        - stages/simulate.py
        - uniclothdiff/sim
        - uniclothdiff/data/npz.py
        - uniclothdiff/data/episodes.py
        - uniclothdiff/flows.py
        - uniclothdiff/assets/template.py
        - data/assets/${item}.npz
      params:
        - seed
        - simulate
      outs:
        - data/simulate/${item}
      metrics:
        - reports/timings/simulate-${item}.json:
            cache: false

  fuse:
    foreach: ${garments}
    do:
      cmd: >-
        python stages/fuse.py --garment ${item} --assets data/assets --simulate data/simulate
        --out data/fuse --figure reports/figures/fuse_${item}.png --timing reports/timings/fuse-${item}.json
      deps:
        - stages/fuse.py
        - uniclothdiff/perception
        - uniclothdiff/data/npz.py
        - uniclothdiff/data/episodes.py
        - uniclothdiff/data/observations.py
        - uniclothdiff/flows.py
        - data/assets/${item}.npz
        - data/simulate/${item}
      params:
        - seed
        - fuse
      outs:
        - data/fuse/${item}
        - reports/figures/fuse_${item}.png:
            cache: false
      metrics:
        - reports/timings/fuse-${item}.json:
            cache: false

  train_dpm:
    matrix:
      garment: ${garments}
      variant: [diffusion, regression]
    cmd: >-
      python stages/train_dpm.py --garment ${item.garment} --variant ${item.variant}
      --data data/fuse --out models/dpm
      --metrics reports/metrics/train_dpm-${item.garment}-${item.variant}.json
      --live reports/live/train_dpm-${item.garment}-${item.variant}
      --timing reports/timings/train_dpm-${item.garment}-${item.variant}.json
    deps:
      - stages/train_dpm.py
      - uniclothdiff/models
      - uniclothdiff/training.py
      - uniclothdiff/checkpoint.py
      - uniclothdiff/fitting.py
      - uniclothdiff/data
      - data/assets/${item.garment}.npz
      - data/fuse/${item.garment}
    params:
      - seed
      - dpm
    outs:
      - models/dpm/${item.garment}-${item.variant}
    metrics:
      - reports/metrics/train_dpm-${item.garment}-${item.variant}.json:
          cache: false
      - reports/timings/train_dpm-${item.garment}-${item.variant}.json:
          cache: false
    plots:
      - reports/live/train_dpm-${item.garment}-${item.variant}/plots:
          cache: false

  train_ddm:
    matrix:
      garment: ${garments}
      variant: [diffusion, regression]
    cmd: >-
      python stages/train_ddm.py --garment ${item.garment} --variant ${item.variant}
      --data data/simulate --out models/ddm
      --metrics reports/metrics/train_ddm-${item.garment}-${item.variant}.json
      --live reports/live/train_ddm-${item.garment}-${item.variant}
      --timing reports/timings/train_ddm-${item.garment}-${item.variant}.json
    deps:
      - stages/train_ddm.py
      - uniclothdiff/models
      - uniclothdiff/training.py
      - uniclothdiff/checkpoint.py
      - uniclothdiff/fitting.py
      - uniclothdiff/data
      - data/assets/${item.garment}.npz
      - data/simulate/${item.garment}
    params:
      - seed
      - ddm
      - simulate.embodiment
      - simulate.hand_radius_m
    outs:
      - models/ddm/${item.garment}-${item.variant}
    metrics:
      - reports/metrics/train_ddm-${item.garment}-${item.variant}.json:
          cache: false
      - reports/timings/train_ddm-${item.garment}-${item.variant}.json:
          cache: false
    plots:
      - reports/live/train_ddm-${item.garment}-${item.variant}/plots:
          cache: false

  train_gnn:
    foreach: ${garments}
    do:
      cmd: >-
        python stages/train_gnn.py --garment ${item} --data data/simulate --out models/gnn
        --metrics reports/metrics/train_gnn-${item}.json --live reports/live/train_gnn-${item}
        --timing reports/timings/train_gnn-${item}.json
      deps:
        - stages/train_gnn.py
        - uniclothdiff/baselines/gnn.py
        - uniclothdiff/models
        - uniclothdiff/training.py
        - uniclothdiff/checkpoint.py
        - uniclothdiff/fitting.py
        - uniclothdiff/data
        - data/assets/${item}.npz
        - data/simulate/${item}
      params:
        - seed
        - gnn
        - simulate.embodiment
        - simulate.hand_radius_m
      outs:
        - models/gnn/${item}
      metrics:
        - reports/metrics/train_gnn-${item}.json:
            cache: false
        - reports/timings/train_gnn-${item}.json:
            cache: false
      plots:
        - reports/live/train_gnn-${item}/plots:
            cache: false

  train_template_fit:
    foreach: ${garments}
    do:
      cmd: >-
        python stages/train_template_fit.py --garment ${item} --data data/fuse --out models/template_fit
        --metrics reports/metrics/train_template_fit-${item}.json --live reports/live/train_template_fit-${item}
        --timing reports/timings/train_template_fit-${item}.json
      deps:
        - stages/train_template_fit.py
        - uniclothdiff/baselines/template_fit.py
        - uniclothdiff/models
        - uniclothdiff/training.py
        - uniclothdiff/checkpoint.py
        - uniclothdiff/fitting.py
        - uniclothdiff/data
        - data/assets/${item}.npz
        - data/fuse/${item}
      params:
        - seed
        - template_fit
      outs:
        - models/template_fit/${item}
      metrics:
        - reports/metrics/train_template_fit-${item}.json:
            cache: false
        - reports/timings/train_template_fit-${item}.json:
            cache: false
      plots:
        - reports/live/train_template_fit-${item}/plots:
            cache: false

  evaluate:
    foreach: ${garments}
    do:
      cmd: >-
        python stages/evaluate.py --garment ${item} --metrics reports/metrics --plots reports/plots
        --timing reports/timings/evaluate-${item}.json
      deps:
        - stages/evaluate.py
        - uniclothdiff/evaluation
        - uniclothdiff/model_folders.py
        - uniclothdiff/rollouts.py
        - uniclothdiff/baselines
        - uniclothdiff/metrics.py
        - uniclothdiff/sim
        - uniclothdiff/models
        - uniclothdiff/fitting.py
        - uniclothdiff/checkpoint.py
        - uniclothdiff/data
        - data/assets/${item}.npz
        - data/simulate/${item}
        - data/fuse/${item}
        - models/dpm/${item}-diffusion
        - models/dpm/${item}-regression
        - models/template_fit/${item}
        - models/ddm/${item}-diffusion
        - models/ddm/${item}-regression
        - models/gnn/${item}
      params:
        - seed
        - evaluate
        - simulate
        - dpm.diffusion.samples
        - ddm.diffusion.samples
        - ddm.commit
      metrics:
        - reports/metrics/${item}/perception.json:
            cache: false
        - reports/metrics/${item}/dynamics_gt.json:
            cache: false
        - reports/metrics/${item}/dynamics_perceived.json:
            cache: false
        - reports/timings/evaluate-${item}.json:
            cache: false
      outs:  # per-step curves; `dvc plots show` draws them through the top-level plots below
        - reports/plots/${item}/dynamics_gt.csv:
            cache: false
        - reports/plots/${item}/dynamics_perceived.csv:
            cache: false
        - reports/plots/${item}/examples.npz:  # a few predictions for the report's figures
            cache: false

  plan:
    foreach: ${garments}
    do:
      cmd: >-
        python stages/plan.py --garment ${item} --metrics reports/metrics --plots reports/plots
        --timing reports/timings/plan-${item}.json
      deps:
        - stages/plan.py
        - uniclothdiff/planning
        - uniclothdiff/model_folders.py
        - uniclothdiff/rollouts.py
        - uniclothdiff/baselines
        - uniclothdiff/perception
        - uniclothdiff/metrics.py
        - uniclothdiff/sim
        - uniclothdiff/models
        - uniclothdiff/fitting.py
        - uniclothdiff/checkpoint.py
        - uniclothdiff/flows.py
        - data/assets/${item}.npz
        - models/dpm/${item}-diffusion
        - models/dpm/${item}-regression
        - models/ddm/${item}-diffusion
        - models/ddm/${item}-regression
        - models/gnn/${item}
      params:
        - seed
        - plan
        - simulate
        - fuse
        - ddm.commit
      metrics:
        - reports/metrics/${item}/plan.json:
            cache: false
        - reports/timings/plan-${item}.json:
            cache: false
      outs:
        - reports/plots/${item}/plan_emd.csv:
            cache: false
        - reports/plots/${item}/plan_emd_mean.csv:
            cache: false
        - reports/plots/${item}/plan_threshold.csv:
            cache: false
        - reports/plots/${item}/plan_trials.json:
            cache: false
        - reports/plots/${item}/plan_example.npz:  # one trial's states, for the report's image strip
            cache: false

  deploy:  # the robot-host bundle (DPM, DDM, templates, planner params, manifest) checked in a fresh process
    cmd: >-
      python stages/deploy.py --params params.yaml --models models --assets data/assets --fuse data/fuse
      --out models/bundle --metrics reports/deploy.json --timing reports/timings/deploy.json
    deps:
      - stages/deploy.py
      - uniclothdiff  # all of it: the manifest names the package source's hash (code_sha256)
      - data/assets
      - data/fuse
      - models/dpm
      - models/ddm
    params:
      - seed
      - garments
      - simulate
      - fuse
      - plan
      - ddm
      - deploy
    outs:
      - models/bundle
    metrics:
      - reports/deploy.json:
          cache: false
      - reports/timings/deploy.json:
          cache: false

  report:  # the paper's tables and figures from the stages' outputs (no model runs); see reports/README.md
    cmd: python stages/report.py --params params.yaml --reports reports --data data
    deps:
      - stages/report.py
      - uniclothdiff  # all of it: the header names the package source's hash
      - data/assets
      - data/simulate
      - data/fuse
      - reports/metrics
      - reports/plots
      - reports/timings
    params:
      - params.yaml:
    outs:
      - reports/tables.md:
          cache: false
    plots:  # PNG images: `dvc plots show` / `dvc plots diff` put them side by side
      - reports/figures/results:
          cache: false

# Long-horizon dynamics MSE per step (the paper's Figure 5), one plot per default garment and input.
# Columns also hold <method>_cd_mm, <method>_emd_mm and every _ci95 half-width; add entries for other garments.
plots:
  - dynamics_gt_cloth:
      title: "cloth: vertex MSE (mm^2) per step, ground-truth input"
      x: step
      y:
        reports/plots/cloth/dynamics_gt.csv: [ddm_mse_mm2, transformer_mse_mm2, gnn_mse_mm2, no_motion_mse_mm2]
  - dynamics_perceived_cloth:
      title: "cloth: vertex MSE (mm^2) per step, perceived input"
      x: step
      y:
        reports/plots/cloth/dynamics_perceived.csv: [ddm_mse_mm2, transformer_mse_mm2, gnn_mse_mm2, analytical_mse_mm2, no_motion_mse_mm2]
  - dynamics_gt_tshirt:
      title: "tshirt: vertex MSE (mm^2) per step, ground-truth input"
      x: step
      y:
        reports/plots/tshirt/dynamics_gt.csv: [ddm_mse_mm2, transformer_mse_mm2, gnn_mse_mm2, no_motion_mse_mm2]
  - dynamics_perceived_tshirt:
      title: "tshirt: vertex MSE (mm^2) per step, perceived input"
      x: step
      y:
        reports/plots/tshirt/dynamics_perceived.csv: [ddm_mse_mm2, transformer_mse_mm2, gnn_mse_mm2, analytical_mse_mm2, no_motion_mse_mm2]
  - plan_threshold_cloth:
      title: "cloth: DDM+DPM success rate against the EMD threshold (mm)"
      x: threshold_mm
      y:
        reports/plots/cloth/plan_threshold.csv: success_rate
  - plan_threshold_tshirt:
      title: "tshirt: DDM+DPM success rate against the EMD threshold (mm)"
      x: threshold_mm
      y:
        reports/plots/tshirt/plan_threshold.csv: success_rate
  - plan_emd_cloth:
      title: "cloth: mean EMD to the goal (mm) after each executed action, per system variant"
      x: step
      y:
        reports/plots/cloth/plan_emd_mean.csv: [ddm+dpm, transformer+dpm, gnn+dpm]
  - plan_emd_tshirt:
      title: "tshirt: mean EMD to the goal (mm) after each executed action, per system variant"
      x: step
      y:
        reports/plots/tshirt/plan_emd_mean.csv: [ddm+dpm, transformer+dpm, gnn+dpm]

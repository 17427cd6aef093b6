# The study's DAG. Each stage names exactly the params, code and data it reads.
stages:
  assets:
    cmd: python stages/assets.py --params params.yaml --out data/assets --timing reports/timings/assets.json
    deps:
      - stages/_run.py
      - stages/assets.py
      - uniclothdiff/__init__.py
      - uniclothdiff/assets
      - uniclothdiff/cli.py
      - uniclothdiff/cli_options.py
      - uniclothdiff/config.py
      - uniclothdiff/data/__init__.py
      - uniclothdiff/data/config.py
      - uniclothdiff/data/episodes.py
      - uniclothdiff/data/npz.py
      - uniclothdiff/data/observations.py
      - uniclothdiff/data/publish.py
      - uniclothdiff/evaluation/__init__.py
      - uniclothdiff/evaluation/config.py
      - uniclothdiff/kinds/__init__.py
      - uniclothdiff/kinds/config.py
      - uniclothdiff/models/__init__.py
      - uniclothdiff/models/config.py
      - uniclothdiff/perception/__init__.py
      - uniclothdiff/perception/config.py
      - uniclothdiff/planning/__init__.py
      - uniclothdiff/planning/config.py
      - uniclothdiff/registry.py
      - uniclothdiff/section.py
      - uniclothdiff/serve/__init__.py
      - uniclothdiff/serve/config.py
      - uniclothdiff/sim/__init__.py
      - uniclothdiff/sim/config.py
      - uniclothdiff/train/__init__.py
      - uniclothdiff/train/config.py
    params:
      - seed
      - garments
      - assets
    outs:
      - data/assets

  simulate:
    foreach: ${garments}
    do:
      cmd: >-
        python stages/simulate.py --garment ${item} --assets data/assets --out data/simulate
        --timing reports/timings/simulate-${item}.json
      deps:
        - stages/_run.py
        - stages/simulate.py
        - uniclothdiff/__init__.py
        - uniclothdiff/assets/__init__.py
        - uniclothdiff/assets/config.py
        - uniclothdiff/assets/garments.py
        - uniclothdiff/assets/mesh_clean.py
        - uniclothdiff/assets/mesh_import.py
        - uniclothdiff/assets/mesh_quality.py
        - uniclothdiff/assets/patches.py
        - uniclothdiff/assets/resample.py
        - uniclothdiff/assets/template.py
        - uniclothdiff/cli.py
        - uniclothdiff/cli_options.py
        - uniclothdiff/config.py
        - uniclothdiff/data/__init__.py
        - uniclothdiff/data/config.py
        - uniclothdiff/data/episodes.py
        - uniclothdiff/data/npz.py
        - uniclothdiff/data/observations.py
        - uniclothdiff/data/publish.py
        - uniclothdiff/evaluation/__init__.py
        - uniclothdiff/evaluation/config.py
        - uniclothdiff/flows.py
        - uniclothdiff/kinds/__init__.py
        - uniclothdiff/kinds/config.py
        - uniclothdiff/models/__init__.py
        - uniclothdiff/models/config.py
        - uniclothdiff/perception/__init__.py
        - uniclothdiff/perception/config.py
        - uniclothdiff/planning/__init__.py
        - uniclothdiff/planning/config.py
        - uniclothdiff/registry.py
        - uniclothdiff/section.py
        - uniclothdiff/seeds.py
        - uniclothdiff/serve/__init__.py
        - uniclothdiff/serve/config.py
        - uniclothdiff/sim
        - uniclothdiff/train/__init__.py
        - uniclothdiff/train/config.py
        - data/assets/${item}.npz
      params:
        - seed
        - simulate
      outs:
        - data/simulate/${item}

  fuse:
    foreach: ${garments}
    do:
      cmd: >-
        python stages/fuse.py --garment ${item} --assets data/assets --simulate data/simulate
        --out data/fuse --figure reports/figures/fuse_${item}.png --timing reports/timings/fuse-${item}.json
      deps:
        - stages/_run.py
        - stages/fuse.py
        - uniclothdiff/__init__.py
        - uniclothdiff/assets/__init__.py
        - uniclothdiff/assets/config.py
        - uniclothdiff/assets/garments.py
        - uniclothdiff/assets/mesh_clean.py
        - uniclothdiff/assets/mesh_import.py
        - uniclothdiff/assets/mesh_quality.py
        - uniclothdiff/assets/patches.py
        - uniclothdiff/assets/resample.py
        - uniclothdiff/assets/template.py
        - uniclothdiff/cli.py
        - uniclothdiff/cli_options.py
        - uniclothdiff/config.py
        - uniclothdiff/data/__init__.py
        - uniclothdiff/data/config.py
        - uniclothdiff/data/episodes.py
        - uniclothdiff/data/npz.py
        - uniclothdiff/data/observations.py
        - uniclothdiff/data/publish.py
        - uniclothdiff/evaluation/__init__.py
        - uniclothdiff/evaluation/config.py
        - uniclothdiff/flows.py
        - uniclothdiff/kinds/__init__.py
        - uniclothdiff/kinds/config.py
        - uniclothdiff/models/__init__.py
        - uniclothdiff/models/config.py
        - uniclothdiff/perception/__init__.py
        - uniclothdiff/perception/cameras.py
        - uniclothdiff/perception/config.py
        - uniclothdiff/perception/exact.py
        - uniclothdiff/perception/figure.py
        - uniclothdiff/perception/fusion.py
        - uniclothdiff/perception/occluders.py
        - uniclothdiff/perception/raycast.py
        - uniclothdiff/perception/sensor.py
        - uniclothdiff/perception/stage.py
        - uniclothdiff/planning/__init__.py
        - uniclothdiff/planning/config.py
        - uniclothdiff/registry.py
        - uniclothdiff/section.py
        - uniclothdiff/seeds.py
        - uniclothdiff/serve/__init__.py
        - uniclothdiff/serve/config.py
        - uniclothdiff/sim/__init__.py
        - uniclothdiff/sim/config.py
        - uniclothdiff/train/__init__.py
        - uniclothdiff/train/config.py
        - data/assets/${item}.npz
        - data/simulate/${item}
      params:
        - seed
        - fuse
      outs:
        - data/fuse/${item}
        - reports/figures/fuse_${item}.png:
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
      - stages/_run.py
      - stages/train_dpm.py
      - uniclothdiff/__init__.py
      - uniclothdiff/assets/__init__.py
      - uniclothdiff/assets/config.py
      - uniclothdiff/assets/garments.py
      - uniclothdiff/assets/mesh_clean.py
      - uniclothdiff/assets/mesh_import.py
      - uniclothdiff/assets/mesh_quality.py
      - uniclothdiff/assets/patches.py
      - uniclothdiff/assets/resample.py
      - uniclothdiff/assets/template.py
      - uniclothdiff/cli.py
      - uniclothdiff/cli_options.py
      - uniclothdiff/config.py
      - uniclothdiff/data/__init__.py
      - uniclothdiff/data/cases.py
      - uniclothdiff/data/config.py
      - uniclothdiff/data/datasets.py
      - uniclothdiff/data/episodes.py
      - uniclothdiff/data/npz.py
      - uniclothdiff/data/observations.py
      - uniclothdiff/evaluation/__init__.py
      - uniclothdiff/evaluation/config.py
      - uniclothdiff/kinds/__init__.py
      - uniclothdiff/kinds/config.py
      - uniclothdiff/kinds/dpm.py
      - uniclothdiff/models/__init__.py
      - uniclothdiff/models/blocks.py
      - uniclothdiff/models/config.py
      - uniclothdiff/models/decoder.py
      - uniclothdiff/models/diffusion.py
      - uniclothdiff/models/embeddings.py
      - uniclothdiff/models/networks.py
      - uniclothdiff/models/point_encoder.py
      - uniclothdiff/models/predictors.py
      - uniclothdiff/models/shape.py
      - uniclothdiff/models/tokenizer.py
      - uniclothdiff/perception/__init__.py
      - uniclothdiff/perception/config.py
      - uniclothdiff/planning/__init__.py
      - uniclothdiff/planning/config.py
      - uniclothdiff/registry.py
      - uniclothdiff/section.py
      - uniclothdiff/seeds.py
      - uniclothdiff/serve/__init__.py
      - uniclothdiff/serve/config.py
      - uniclothdiff/sim/__init__.py
      - uniclothdiff/sim/config.py
      - uniclothdiff/train
      - data/assets/${item.garment}.npz
      - data/fuse/${item.garment}
    params:
      - seed
      - train_subset
      - dpm.net
      - dpm.steps
      - dpm.batch_size
      - dpm.grad_accum
      - dpm.lr
      - dpm.weight_decay
      - dpm.warmup_steps
      - dpm.min_lr_ratio
      - dpm.clip_norm
      - dpm.ema_decay
      - dpm.precision
      - dpm.checkpoint_every
      - dpm.log_every
      - dpm.val_fraction
      - dpm.augment
      - dpm.shape
      - simulate.yaw_range_deg
      - dpm.${item.variant}
    outs:
      - models/dpm/${item.garment}-${item.variant}
      - reports/live/train_dpm-${item.garment}-${item.variant}:
          cache: false
      - reports/metrics/train_dpm-${item.garment}-${item.variant}.json:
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
      - stages/_run.py
      - stages/train_ddm.py
      - uniclothdiff/__init__.py
      - uniclothdiff/assets/__init__.py
      - uniclothdiff/assets/config.py
      - uniclothdiff/assets/garments.py
      - uniclothdiff/assets/mesh_clean.py
      - uniclothdiff/assets/mesh_import.py
      - uniclothdiff/assets/mesh_quality.py
      - uniclothdiff/assets/patches.py
      - uniclothdiff/assets/resample.py
      - uniclothdiff/assets/template.py
      - uniclothdiff/cli.py
      - uniclothdiff/cli_options.py
      - uniclothdiff/config.py
      - uniclothdiff/data/__init__.py
      - uniclothdiff/data/cases.py
      - uniclothdiff/data/config.py
      - uniclothdiff/data/datasets.py
      - uniclothdiff/data/episodes.py
      - uniclothdiff/data/npz.py
      - uniclothdiff/data/observations.py
      - uniclothdiff/data/perceived.py
      - uniclothdiff/evaluation/__init__.py
      - uniclothdiff/evaluation/config.py
      - uniclothdiff/kinds/__init__.py
      - uniclothdiff/kinds/config.py
      - uniclothdiff/kinds/ddm.py
      - uniclothdiff/kinds/perceived.py
      - uniclothdiff/models/__init__.py
      - uniclothdiff/models/blocks.py
      - uniclothdiff/models/config.py
      - uniclothdiff/models/decoder.py
      - uniclothdiff/models/diffusion.py
      - uniclothdiff/models/embeddings.py
      - uniclothdiff/models/networks.py
      - uniclothdiff/models/point_encoder.py
      - uniclothdiff/models/predictors.py
      - uniclothdiff/models/rollouts.py
      - uniclothdiff/models/shape.py
      - uniclothdiff/models/tokenizer.py
      - uniclothdiff/perception/__init__.py
      - uniclothdiff/perception/config.py
      - uniclothdiff/planning/__init__.py
      - uniclothdiff/planning/config.py
      - uniclothdiff/registry.py
      - uniclothdiff/section.py
      - uniclothdiff/seeds.py
      - uniclothdiff/serve/__init__.py
      - uniclothdiff/serve/config.py
      - uniclothdiff/sim/__init__.py
      - uniclothdiff/sim/config.py
      - uniclothdiff/train
      - data/assets/${item.garment}.npz
      - data/simulate/${item.garment}
      - data/fuse/${item.garment}
      - models/dpm/${item.garment}-diffusion
    params:
      - seed
      - train_subset
      - ddm.net
      - ddm.history
      - ddm.future
      - ddm.steps
      - ddm.batch_size
      - ddm.grad_accum
      - ddm.lr
      - ddm.weight_decay
      - ddm.warmup_steps
      - ddm.min_lr_ratio
      - ddm.clip_norm
      - ddm.ema_decay
      - ddm.precision
      - ddm.checkpoint_every
      - ddm.log_every
      - ddm.val_fraction
      - ddm.history_noise_m
      - ddm.perceived_share
      - dpm.track_steps
      - evaluate.horizon
      - ddm.${item.variant}
      - dynamics_prior
      - simulate.embodiment
      - simulate.hand_radius_m
    outs:
      - models/ddm/${item.garment}-${item.variant}
      - reports/live/train_ddm-${item.garment}-${item.variant}:
          cache: false
      - reports/metrics/train_ddm-${item.garment}-${item.variant}.json:
          cache: false

  train_gnn:
    foreach: ${garments}
    do:
      cmd: >-
        python stages/train_gnn.py --garment ${item} --data data/simulate --out models/gnn
        --metrics reports/metrics/train_gnn-${item}.json --live reports/live/train_gnn-${item}
        --timing reports/timings/train_gnn-${item}.json
      deps:
        - stages/_run.py
        - stages/train_gnn.py
        - uniclothdiff/__init__.py
        - uniclothdiff/assets/__init__.py
        - uniclothdiff/assets/config.py
        - uniclothdiff/assets/garments.py
        - uniclothdiff/assets/mesh_clean.py
        - uniclothdiff/assets/mesh_import.py
        - uniclothdiff/assets/mesh_quality.py
        - uniclothdiff/assets/patches.py
        - uniclothdiff/assets/resample.py
        - uniclothdiff/assets/template.py
        - uniclothdiff/baselines/__init__.py
        - uniclothdiff/baselines/gnn.py
        - uniclothdiff/cli.py
        - uniclothdiff/cli_options.py
        - uniclothdiff/config.py
        - uniclothdiff/data/__init__.py
        - uniclothdiff/data/cases.py
        - uniclothdiff/data/config.py
        - uniclothdiff/data/datasets.py
        - uniclothdiff/data/episodes.py
        - uniclothdiff/data/npz.py
        - uniclothdiff/data/observations.py
        - uniclothdiff/data/perceived.py
        - uniclothdiff/evaluation/__init__.py
        - uniclothdiff/evaluation/config.py
        - uniclothdiff/kinds/__init__.py
        - uniclothdiff/kinds/config.py
        - uniclothdiff/kinds/gnn.py
        - uniclothdiff/kinds/perceived.py
        - uniclothdiff/models/__init__.py
        - uniclothdiff/models/config.py
        - uniclothdiff/models/decoder.py
        - uniclothdiff/models/diffusion.py
        - uniclothdiff/models/embeddings.py
        - uniclothdiff/models/point_encoder.py
        - uniclothdiff/models/predictors.py
        - uniclothdiff/models/rollouts.py
        - uniclothdiff/models/shape.py
        - uniclothdiff/models/tokenizer.py
        - uniclothdiff/perception/__init__.py
        - uniclothdiff/perception/config.py
        - uniclothdiff/planning/__init__.py
        - uniclothdiff/planning/config.py
        - uniclothdiff/registry.py
        - uniclothdiff/section.py
        - uniclothdiff/seeds.py
        - uniclothdiff/serve/__init__.py
        - uniclothdiff/serve/config.py
        - uniclothdiff/sim/__init__.py
        - uniclothdiff/sim/config.py
        - uniclothdiff/train
        - data/assets/${item}.npz
        - data/simulate/${item}
        - data/fuse/${item}
        - models/dpm/${item}-diffusion
      params:
        - seed
        - train_subset
        - gnn
        - dynamics_prior
        - ddm.future
        - ddm.perceived_share
        - dpm.track_steps
        - evaluate.horizon
        - simulate.embodiment
        - simulate.hand_radius_m
      outs:
        - models/gnn/${item}
        - reports/live/train_gnn-${item}:
            cache: false
        - reports/metrics/train_gnn-${item}.json:
            cache: false

  train_template_fit:
    foreach: ${garments}
    do:
      cmd: >-
        python stages/train_template_fit.py --garment ${item} --data data/fuse --out models/template_fit
        --metrics reports/metrics/train_template_fit-${item}.json --live reports/live/train_template_fit-${item}
        --timing reports/timings/train_template_fit-${item}.json
      deps:
        - stages/_run.py
        - stages/train_template_fit.py
        - uniclothdiff/__init__.py
        - uniclothdiff/assets/__init__.py
        - uniclothdiff/assets/config.py
        - uniclothdiff/assets/garments.py
        - uniclothdiff/assets/mesh_clean.py
        - uniclothdiff/assets/mesh_import.py
        - uniclothdiff/assets/mesh_quality.py
        - uniclothdiff/assets/patches.py
        - uniclothdiff/assets/resample.py
        - uniclothdiff/assets/template.py
        - uniclothdiff/baselines/__init__.py
        - uniclothdiff/baselines/template_fit.py
        - uniclothdiff/cli.py
        - uniclothdiff/cli_options.py
        - uniclothdiff/config.py
        - uniclothdiff/data/__init__.py
        - uniclothdiff/data/cases.py
        - uniclothdiff/data/config.py
        - uniclothdiff/data/datasets.py
        - uniclothdiff/data/episodes.py
        - uniclothdiff/data/npz.py
        - uniclothdiff/data/observations.py
        - uniclothdiff/evaluation/__init__.py
        - uniclothdiff/evaluation/config.py
        - uniclothdiff/kinds/__init__.py
        - uniclothdiff/kinds/config.py
        - uniclothdiff/kinds/template_fit.py
        - uniclothdiff/models/__init__.py
        - uniclothdiff/models/config.py
        - uniclothdiff/models/embeddings.py
        - uniclothdiff/models/point_encoder.py
        - uniclothdiff/models/shape.py
        - uniclothdiff/models/tokenizer.py
        - uniclothdiff/perception/__init__.py
        - uniclothdiff/perception/config.py
        - uniclothdiff/planning/__init__.py
        - uniclothdiff/planning/config.py
        - uniclothdiff/registry.py
        - uniclothdiff/section.py
        - uniclothdiff/seeds.py
        - uniclothdiff/serve/__init__.py
        - uniclothdiff/serve/config.py
        - uniclothdiff/sim/__init__.py
        - uniclothdiff/sim/config.py
        - uniclothdiff/train
        - data/assets/${item}.npz
        - data/fuse/${item}
      params:
        - seed
        - train_subset
        - template_fit
      outs:
        - models/template_fit/${item}
        - reports/live/train_template_fit-${item}:
            cache: false
        - reports/metrics/train_template_fit-${item}.json:
            cache: false

  evaluate:
    foreach: ${garments}
    do:
      cmd: >-
        python stages/evaluate.py --garment ${item} --metrics reports/metrics --plots reports/plots
        --timing reports/timings/evaluate-${item}.json
      deps:
        - stages/_run.py
        - stages/evaluate.py
        - uniclothdiff/__init__.py
        - uniclothdiff/assets/__init__.py
        - uniclothdiff/assets/config.py
        - uniclothdiff/assets/garments.py
        - uniclothdiff/assets/mesh_clean.py
        - uniclothdiff/assets/mesh_import.py
        - uniclothdiff/assets/mesh_quality.py
        - uniclothdiff/assets/patches.py
        - uniclothdiff/assets/resample.py
        - uniclothdiff/assets/template.py
        - uniclothdiff/baselines
        - uniclothdiff/cli.py
        - uniclothdiff/cli_options.py
        - uniclothdiff/config.py
        - uniclothdiff/data/__init__.py
        - uniclothdiff/data/cases.py
        - uniclothdiff/data/config.py
        - uniclothdiff/data/datasets.py
        - uniclothdiff/data/episodes.py
        - uniclothdiff/data/npz.py
        - uniclothdiff/data/observations.py
        - uniclothdiff/data/perceived.py
        - uniclothdiff/evaluation
        - uniclothdiff/kinds
        - uniclothdiff/metrics.py
        - uniclothdiff/models
        - uniclothdiff/perception/__init__.py
        - uniclothdiff/perception/config.py
        - uniclothdiff/planning/__init__.py
        - uniclothdiff/planning/config.py
        - uniclothdiff/registry.py
        - uniclothdiff/section.py
        - uniclothdiff/seeds.py
        - uniclothdiff/serve/__init__.py
        - uniclothdiff/serve/config.py
        - uniclothdiff/sim/__init__.py
        - uniclothdiff/sim/broad_phase.py
        - uniclothdiff/sim/cloth.py
        - uniclothdiff/sim/colliders.py
        - uniclothdiff/sim/config.py
        - uniclothdiff/sim/episodes.py
        - uniclothdiff/sim/geometry.py
        - uniclothdiff/sim/intersection.py
        - uniclothdiff/sim/kernels.py
        - uniclothdiff/sim/mesh_operators.py
        - uniclothdiff/sim/rigid.py
        - uniclothdiff/sim/scene.py
        - uniclothdiff/sim/self_collision.py
        - uniclothdiff/sim/strategies.py
        - uniclothdiff/train/__init__.py
        - uniclothdiff/train/checkpoint.py
        - uniclothdiff/train/config.py
        - uniclothdiff/train/saved.py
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
        - ddm.commit
        - dpm.track_steps
      outs:  # the detail metric files (the study's DVC metrics are headline@<garment>'s)
        - reports/metrics/${item}/perception.json:
            cache: false
        - reports/metrics/${item}/dynamics_gt.json:
            cache: false
        - reports/metrics/${item}/dynamics_perceived.json:
            cache: false
        - reports/plots/${item}/dynamics_gt.csv:
            cache: false
        - reports/plots/${item}/dynamics_perceived.csv:
            cache: false
        - reports/plots/${item}/edge_ratios.csv:  # edge-length over rest-length histograms per method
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
        - stages/_run.py
        - stages/plan.py
        - uniclothdiff/__init__.py
        - uniclothdiff/assets/__init__.py
        - uniclothdiff/assets/config.py
        - uniclothdiff/assets/garments.py
        - uniclothdiff/assets/mesh_clean.py
        - uniclothdiff/assets/mesh_import.py
        - uniclothdiff/assets/mesh_quality.py
        - uniclothdiff/assets/patches.py
        - uniclothdiff/assets/resample.py
        - uniclothdiff/assets/template.py
        - uniclothdiff/baselines/__init__.py
        - uniclothdiff/baselines/gnn.py
        - uniclothdiff/baselines/template_fit.py
        - uniclothdiff/cli.py
        - uniclothdiff/cli_options.py
        - uniclothdiff/config.py
        - uniclothdiff/data
        - uniclothdiff/evaluation/__init__.py
        - uniclothdiff/evaluation/config.py
        - uniclothdiff/flows.py
        - uniclothdiff/kinds
        - uniclothdiff/metrics.py
        - uniclothdiff/models
        - uniclothdiff/perception/__init__.py
        - uniclothdiff/perception/cameras.py
        - uniclothdiff/perception/config.py
        - uniclothdiff/perception/exact.py
        - uniclothdiff/perception/fusion.py
        - uniclothdiff/perception/occluders.py
        - uniclothdiff/perception/raycast.py
        - uniclothdiff/perception/sensor.py
        - uniclothdiff/perception/stage.py
        - uniclothdiff/planning
        - uniclothdiff/registry.py
        - uniclothdiff/section.py
        - uniclothdiff/seeds.py
        - uniclothdiff/serve/__init__.py
        - uniclothdiff/serve/config.py
        - uniclothdiff/sim/__init__.py
        - uniclothdiff/sim/broad_phase.py
        - uniclothdiff/sim/cloth.py
        - uniclothdiff/sim/colliders.py
        - uniclothdiff/sim/config.py
        - uniclothdiff/sim/episodes.py
        - uniclothdiff/sim/geometry.py
        - uniclothdiff/sim/intersection.py
        - uniclothdiff/sim/kernels.py
        - uniclothdiff/sim/mesh_operators.py
        - uniclothdiff/sim/rigid.py
        - uniclothdiff/sim/scene.py
        - uniclothdiff/sim/self_collision.py
        - uniclothdiff/sim/strategies.py
        - uniclothdiff/train/__init__.py
        - uniclothdiff/train/checkpoint.py
        - uniclothdiff/train/config.py
        - uniclothdiff/train/saved.py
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
        - dpm.track_steps
      outs:  # the detail metric files (the study's DVC metrics are headline@<garment>'s)
        - reports/metrics/${item}/plan.json:
            cache: false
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
  headline:  # the paper's claims per garment as numbers: the study's DVC metrics (report/summary.py headline)
    foreach: ${garments}
    do:
      cmd: >-
        python stages/headline.py --garment ${item} --reports reports
        --timing reports/timings/headline-${item}.json
      deps:
        - stages/_run.py
        - stages/headline.py
        - uniclothdiff/__init__.py
        - uniclothdiff/assets/__init__.py
        - uniclothdiff/assets/config.py
        - uniclothdiff/assets/garments.py
        - uniclothdiff/assets/mesh_clean.py
        - uniclothdiff/assets/mesh_import.py
        - uniclothdiff/assets/mesh_quality.py
        - uniclothdiff/assets/patches.py
        - uniclothdiff/assets/resample.py
        - uniclothdiff/assets/template.py
        - uniclothdiff/cli.py
        - uniclothdiff/cli_options.py
        - uniclothdiff/config.py
        - uniclothdiff/data/__init__.py
        - uniclothdiff/data/config.py
        - uniclothdiff/data/episodes.py
        - uniclothdiff/data/npz.py
        - uniclothdiff/data/observations.py
        - uniclothdiff/evaluation/__init__.py
        - uniclothdiff/evaluation/config.py
        - uniclothdiff/kinds/__init__.py
        - uniclothdiff/kinds/config.py
        - uniclothdiff/metrics.py
        - uniclothdiff/models/__init__.py
        - uniclothdiff/models/config.py
        - uniclothdiff/perception/__init__.py
        - uniclothdiff/perception/config.py
        - uniclothdiff/planning/__init__.py
        - uniclothdiff/planning/config.py
        - uniclothdiff/registry.py
        - uniclothdiff/report/__init__.py
        - uniclothdiff/report/paper.py
        - uniclothdiff/report/summary.py
        - uniclothdiff/report/tables.py
        - uniclothdiff/section.py
        - uniclothdiff/serve/__init__.py
        - uniclothdiff/serve/config.py
        - uniclothdiff/sim/__init__.py
        - uniclothdiff/sim/config.py
        - uniclothdiff/train/__init__.py
        - uniclothdiff/train/config.py
        - reports/metrics/${item}/perception.json
        - reports/metrics/${item}/dynamics_gt.json
        - reports/metrics/${item}/dynamics_perceived.json
        - reports/metrics/${item}/plan.json
      metrics:
        - reports/metrics/${item}/headline.json:
            cache: false
  deploy:  # the robot-host bundle (DPM, DDM, templates, planner params, manifest) checked in a fresh process
    cmd: >-
      python stages/deploy.py --params params.yaml --models models --assets data/assets --fuse data/fuse
      --out models/bundle --metrics reports/deploy.json --provenance reports/bundle.json
      --timing reports/timings/deploy.json
    deps:
      - stages/_run.py
      - stages/deploy.py
      - uniclothdiff
      - data/assets
      - data/fuse
      - models/dpm
      - models/ddm
    params:
      - seed
      - garments
      - simulate
      - fuse
      - dpm
      - plan
      - ddm
      - deploy
    outs:
      - models/bundle
      - reports/bundle.json:  # the bundle id, code and params hashes (provenance, not a metric)
          cache: false
      - reports/deploy.json:  # the fresh-process check (a detail file: the study's metrics are headline's)
          cache: false
  report:  # the paper's tables and figures from the stages' outputs (no model runs); see reports/README.md
    cmd: >-
      python stages/report.py --params params.yaml --reports reports --data data
      --timing reports/timings/report.json
    deps:
      - stages/_run.py
      - stages/report.py
      - uniclothdiff
      - data/assets
      - data/simulate
      - data/fuse
      - reports/metrics
      - reports/plots
    params:
      - params.yaml:
    outs:
      - reports/tables.md:
          cache: false
      - reports/summary.md:  # the headline claims the README links (report/summary.py)
          cache: false
    plots:  # PNG images: `dvc plots show` / `dvc plots diff` put them side by side
      - reports/figures/results:
          cache: false

# Long-horizon dynamics MSE per step (the paper's Figure 5), one plot per garment of params.yaml and input.
# Columns also hold <method>_cd_mm, <method>_emd_mm and every _ci95 half-width (DVC's templates draw no band;
# reports/figures/results/dynamics_mse.png does). tests/test_dvc_yaml.py checks that every garment of params.yaml
# has every per-garment plot and every model's training curves: add a garment's entries with the garment.
plots:
  - dynamics_gt_cloth:
      title: "cloth: vertex MSE (mm^2) per step, ground-truth input"
      x: step
      y:
        reports/plots/cloth/dynamics_gt.csv: [ddm_mse_mm2, transformer_mse_mm2, gnn_mse_mm2, no_motion_mse_mm2,
              constant_velocity_mse_mm2]
  - dynamics_perceived_cloth:
      title: "cloth: vertex MSE (mm^2) per step, perceived input"
      x: step
      y:
        reports/plots/cloth/dynamics_perceived.csv: [ddm_mse_mm2, transformer_mse_mm2, gnn_mse_mm2, analytical_mse_mm2,
              no_motion_mse_mm2, constant_velocity_mse_mm2]
  - dynamics_gt_tshirt:
      title: "tshirt: vertex MSE (mm^2) per step, ground-truth input"
      x: step
      y:
        reports/plots/tshirt/dynamics_gt.csv: [ddm_mse_mm2, transformer_mse_mm2, gnn_mse_mm2, no_motion_mse_mm2,
              constant_velocity_mse_mm2]
  - dynamics_perceived_tshirt:
      title: "tshirt: vertex MSE (mm^2) per step, perceived input"
      x: step
      y:
        reports/plots/tshirt/dynamics_perceived.csv: [ddm_mse_mm2, transformer_mse_mm2, gnn_mse_mm2, analytical_mse_mm2,
              no_motion_mse_mm2, constant_velocity_mse_mm2]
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
  - train_dpm_train:
      title: 'DPM: training loss per step, every garment and variant'
      x: step
      y:
        reports/live/train_dpm-cloth-diffusion/plots/metrics/train/loss.tsv: loss
        reports/live/train_dpm-cloth-regression/plots/metrics/train/loss.tsv: loss
        reports/live/train_dpm-tshirt-diffusion/plots/metrics/train/loss.tsv: loss
        reports/live/train_dpm-tshirt-regression/plots/metrics/train/loss.tsv: loss
  - train_dpm_val:
      title: 'DPM: validation MSE (m^2) per step, every garment and variant'
      x: step
      y:
        reports/live/train_dpm-cloth-diffusion/plots/metrics/val/mse_m2.tsv: mse_m2
        reports/live/train_dpm-cloth-regression/plots/metrics/val/mse_m2.tsv: mse_m2
        reports/live/train_dpm-tshirt-diffusion/plots/metrics/val/mse_m2.tsv: mse_m2
        reports/live/train_dpm-tshirt-regression/plots/metrics/val/mse_m2.tsv: mse_m2
  - train_ddm_train:
      title: 'DDM: training loss per step, every garment and variant'
      x: step
      y:
        reports/live/train_ddm-cloth-diffusion/plots/metrics/train/loss.tsv: loss
        reports/live/train_ddm-cloth-regression/plots/metrics/train/loss.tsv: loss
        reports/live/train_ddm-tshirt-diffusion/plots/metrics/train/loss.tsv: loss
        reports/live/train_ddm-tshirt-regression/plots/metrics/train/loss.tsv: loss
  - train_ddm_val:
      title: 'DDM: validation MSE (m^2) per step, every garment and variant'
      x: step
      y:
        reports/live/train_ddm-cloth-diffusion/plots/metrics/val/mse_m2.tsv: mse_m2
        reports/live/train_ddm-cloth-regression/plots/metrics/val/mse_m2.tsv: mse_m2
        reports/live/train_ddm-tshirt-diffusion/plots/metrics/val/mse_m2.tsv: mse_m2
        reports/live/train_ddm-tshirt-regression/plots/metrics/val/mse_m2.tsv: mse_m2
  - train_ddm_rollout:
      title: 'DDM: validation by the evaluate protocol (mean of true- and perceived-history rollout MSE, m^2), the checkpoint score'
      x: step
      y:
        reports/live/train_ddm-cloth-diffusion/plots/metrics/val/rollout_mse_m2.tsv: rollout_mse_m2
        reports/live/train_ddm-cloth-regression/plots/metrics/val/rollout_mse_m2.tsv: rollout_mse_m2
        reports/live/train_ddm-tshirt-diffusion/plots/metrics/val/rollout_mse_m2.tsv: rollout_mse_m2
        reports/live/train_ddm-tshirt-regression/plots/metrics/val/rollout_mse_m2.tsv: rollout_mse_m2
  - train_gnn_train:
      title: 'GNN: training loss per step, every garment'
      x: step
      y:
        reports/live/train_gnn-cloth/plots/metrics/train/loss.tsv: loss
        reports/live/train_gnn-tshirt/plots/metrics/train/loss.tsv: loss
  - train_gnn_val:
      title: 'GNN: validation MSE (m^2) per step, every garment'
      x: step
      y:
        reports/live/train_gnn-cloth/plots/metrics/val/mse_m2.tsv: mse_m2
        reports/live/train_gnn-tshirt/plots/metrics/val/mse_m2.tsv: mse_m2
  - train_gnn_rollout:
      title: 'GNN: validation by the evaluate protocol (mean of true- and perceived-history rollout MSE, m^2), the checkpoint score'
      x: step
      y:
        reports/live/train_gnn-cloth/plots/metrics/val/rollout_mse_m2.tsv: rollout_mse_m2
        reports/live/train_gnn-tshirt/plots/metrics/val/rollout_mse_m2.tsv: rollout_mse_m2
  - train_template_fit_train:
      title: 'template fit: training loss per step, every garment'
      x: step
      y:
        reports/live/train_template_fit-cloth/plots/metrics/train/loss.tsv: loss
        reports/live/train_template_fit-tshirt/plots/metrics/train/loss.tsv: loss
  - train_template_fit_val:
      title: 'template fit: validation MSE (m^2) per step, every garment'
      x: step
      y:
        reports/live/train_template_fit-cloth/plots/metrics/val/mse_m2.tsv: mse_m2
        reports/live/train_template_fit-tshirt/plots/metrics/val/mse_m2.tsv: mse_m2

# The planner bundle as a registry artifact: the robot host fetches a tagged version without a clone,
# `dvc artifacts get REPO bundle --rev v1.0.0` (the tag bundle@v1.0.0), see docs/deploy.md.
artifacts:
  bundle:
    path: models/bundle
    type: model
    desc: DPM + DDM of every garment, templates, planner params and a manifest with every sha256 (deploy stage)
    labels:
      - planner
      - robot-host

# The study's DAG. Each stage names exactly the params, code and data it reads.
stages:
  assets:
    cmd: python stages/assets.py --params params.yaml --out data/assets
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

  simulate:
    foreach: ${garments}
    do:
      cmd: python stages/simulate.py --garment ${item} --assets data/assets --out data/simulate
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

  fuse:
    foreach: ${garments}
    do:
      cmd: >-
        python stages/fuse.py --garment ${item} --assets data/assets --simulate data/simulate
        --out data/fuse --figure reports/figures/fuse_${item}.png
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

  train_dpm:
    matrix:
      garment: ${garments}
      variant: [diffusion, regression]
    cmd: >-
      python stages/train_dpm.py --garment ${item.garment} --variant ${item.variant}
      --data data/fuse --out models/dpm
      --metrics reports/metrics/train_dpm-${item.garment}-${item.variant}.json
      --live reports/live/train_dpm-${item.garment}-${item.variant}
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
    plots:
      - reports/live/train_ddm-${item.garment}-${item.variant}/plots:
          cache: false

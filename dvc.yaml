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
        - uniclothdiff/data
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
        - uniclothdiff/data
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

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

# The paper's scale (UniClothDiff, CoRL 2025). Run the study at this scale with
#   cp params/paper.yaml params.yaml && dvc repro        (or: dvc exp run after copying)
# on a machine with many cores and, for training, GPUs. Sections follow params.yaml.
seed: 0
garments: [cloth, tshirt, longsleeve]
compute:
  workers: 64
  dask_address: null   # e.g. tcp://scheduler:8786 to fan simulation out over a Dask cluster
  retries: 2
assets:
  n_patches: 128
  density_kg_m3: 1000.0
  thickness_m: 0.001
  specs:
    cloth: {kind: square, resolution: 50, side_m: 0.3}
    tshirt: {kind: tshirt, resolution: 25, body_width_m: 0.4, body_length_m: 0.5,
             sleeve_length_m: 0.12, sleeve_width_m: 0.14, neck_width_m: 0.12, layer_gap_m: 0.012}
    longsleeve: {kind: longsleeve, resolution: 25, body_width_m: 0.4, body_length_m: 0.55,
                 sleeve_length_m: 0.45, sleeve_width_m: 0.1, neck_width_m: 0.12, layer_gap_m: 0.012}
simulate:
  dt_s: 0.02
  substeps: 5
  pd_iterations: 6
  stretch_stiffness: 1000.0
  bend_stiffness: 0.001
  damping: 0.01
  gravity_m_s2: -9.81
  friction: 0.5
  collision_margin_m: 0.001
  collision_radius_m: 0.008
  self_collision: true
  embodiment: gripper
  hand_radius_m: 0.02
  episodes: 20000        # x ~25 steps: the paper's 500K transitions
  steps_min: 15
  steps_max: 35
  action_min_m: 0.02
  action_max_m: 0.05
  strategy_mix: {directional: 0.4, lift_relocate: 0.3, pair_fold: 0.3}
  obstacle_probability: 0.25
  test_fraction: 0.2
  perception_states: 20000
  drop_height_m: [0.1, 0.3]
  settle_s: 1.0
  episodes_per_shard: 256
  max_strain: 0.35
  max_attempts: 8
  table_half_size_m: [0.6, 0.4]

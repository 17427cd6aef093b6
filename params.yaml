# Every knob of the study, one section per stage. Validated by uniclothdiff/config.py.
seed: 0
garments: [cloth, tshirt]
train_subset: 1.0       # share of the training data every model trains on (the data-scaling study: scripts/scaling)
compute:
  workers: 2
  dask_address: null   # e.g. tcp://scheduler:8786 to fan simulation out over a Dask cluster
  retries: 2
assets:
  n_patches: 32
  density_kg_m3: 1000.0
  thickness_m: 0.001
  specs:
    cloth: {kind: square, resolution: 25, side_m: 0.3}
    tshirt: {kind: tshirt, resolution: 13, body_width_m: 0.4, body_length_m: 0.5,
             sleeve_length_m: 0.12, sleeve_width_m: 0.14, neck_width_m: 0.12, layer_gap_m: 0.012}
    longsleeve: {kind: longsleeve, resolution: 13, body_width_m: 0.4, body_length_m: 0.55,
                 sleeve_length_m: 0.45, sleeve_width_m: 0.1, neck_width_m: 0.12, layer_gap_m: 0.012}
simulate:
  dt_s: 0.02
  substeps: 5
  pd_iterations: 6         # fewest local/global iterations per step
  pd_max_iterations: 12    # most, until contact converges (pd_tolerance_m)
  pd_tolerance_m: 0.0005
  stretch_stiffness: 1000.0
  bend_stiffness: 0.001
  damping: 0.01
  gravity_m_s2: -9.81
  friction: 0.5            # cloth on rigid bodies (table, obstacles)
  self_friction: 0.5       # cloth on cloth (layers, folds)
  collision_margin_m: 0.001
  collision_thickness_m: 0.004   # distance layers keep (vertex-triangle, edge-edge); see docs/architecture.md
  max_stretch: 0.05        # strain limit on every triangle
  warm_start: false        # true: contact forces carried across steps (not Markov in positions)
  self_collision: true
  max_subdivisions: 3      # a step beyond 2x the strain limit or into a body is redone as two halves
  embodiment: gripper
  hand_radius_m: 0.02
  episodes: 48
  steps_min: 10
  steps_max: 15
  action_min_m: 0.02
  action_max_m: 0.05
  strategy_mix: {directional: 0.4, lift_relocate: 0.3, pair_fold: 0.3}
  yaw_range_deg: 30.0     # initial yaw within +-30 deg (180: any; a square's vertex order is then ambiguous)
  obstacle_probability: 0.25
  test_fraction: 0.2
  perception_states: 128   # settled drops for the DPM (the T-shirt's take ~4 s each on one core)
  drop_height_m: [0.1, 0.3]
  settle_s: 1.0
  rest_speed_m_s: 0.02     # settling ends once every vertex is slower than this for 0.1 s
  episodes_per_shard: 16
  max_strain: 0.10         # reject a state with an edge stretched beyond this
  max_attempts: 8
  table_half_size_m: [0.6, 0.4]
fuse:
  camera: d435            # d435 (640x480) or l515 (1024x768)
  image_scale: 0.5        # render at half resolution (speed); 1.0 = the sensor's own
  cameras: 4              # views per observation; 1 = the paper's real robots
  distance_m: [0.6, 1.0]
  elevation_deg: [35.0, 80.0]
  azimuth_deg: [0.0, 360.0]
  noise_base_m: 0.001     # depth noise sigma(z) = base + quad * z^2
  noise_quad_per_m: 0.0025
  edge_threshold_m: 0.02
  edge_dropout: 0.8
  grazing_deg: 78.0
  quantisation_m: 0.0
  calibration_rotation_deg: 1.5
  calibration_translation_m: 0.005
  dropout: [0.1, 0.2]
  jitter_m: 0.002
  voxel_m: 0.004
  points: 2048            # the paper: 10000
  occlusion: {self: 0.4, external: 0.3, combined: 0.3}
  dynamics_first_frames: 3
  manipulation_frames: {cloth: 2, tshirt: 0}   # per garment, frames inside each training episode the perception models also train on (0 for the T-shirt: decisions.md#manipulation-frames-per-garment)
  observations_per_shard: 64
  workspace_min_m: [-0.6, -0.4, -0.02]
  workspace_max_m: [0.6, 0.4, 0.8]
training: &train          # the training keys every model shares; each model's section merges them
                          # (<<: *train) and may override any (docs/architecture.md)
  grad_accum: 1
  lr: 0.001
  weight_decay: 0.01
  warmup_steps: 40
  min_lr_ratio: 0.1
  clip_norm: 1.0
  ema_decay: 0.995
  precision: auto
  checkpoint_every: 100
  log_every: 10
  val_fraction: 0.1
dpm:                      # Diffusion Perception Model (and its regression ablation)
  <<: *train
  net: {preset: cpu, overrides: {}}   # presets: tiny, cpu, small, paper
  diffusion: {steps: 1000, schedule: linear, sample_steps: 10, eta: 1.0,   # the diffusion variant's recipe
              prediction: x0, weighting: uniform}   # eps | x0 | v; uniform | min_snr (x0: val MSE 2325 vs eps 5465 mm2)
  regression: {loss: mse}   # the regression variant's (mse or l1)
  shape: {edge_weight: 0.0}   # both variants: weight of the edge-strain term (models/shape.py); 1 costs 22-85% validation MSE (docs/decisions.md#dpm-shape)
  track_steps: 2           # DDIM steps of a frame's estimate tracked from the frame before's (0: each alone; decisions.md#tracked-estimates)
  augment: {rotate_z: true, jitter_m: 0.002, resample: true}   # training split only; rotate_z turns within
                            # +-min(yaw_range_deg, 180/k - yaw_range_deg) for a k-fold symmetric template
  steps: 450               # the 30-minute budget (600 in the ablations: validation 5-10% lower at 600)
  batch_size: 16
ddm:                      # Diffusion Dynamics Model (and its regression ablation)
  <<: *train
  net: {preset: cpu, overrides: {}}   # presets: tiny, cpu, small, paper
  diffusion: {steps: 1000, schedule: linear, sample_steps: 10, eta: 1.0,   # the diffusion variant's recipe
              prediction: x0, weighting: uniform}   # eps | x0 | v; uniform | min_snr (measured: docs/decisions.md)
  regression: {loss: mse}   # the regression variant's (mse or l1)
  history: 3
  history_noise_m: 0.0      # training noise on the history positions (against rollout drift)
  perceived_share: 1.0      # every dynamics model: share of training histories with the DPM's errors
  future: 5
  commit: 5
  steps: 250
  batch_size: 8
dynamics_prior:           # what every dynamics model (DDM, Transformer, GNN) is told; docs/architecture.md
  velocity: true          # each vertex's last per-step displacement
  vertex_action: true     # the action on the grasped vertices of each future frame
  height: true            # absolute height above the table (positions centred in x-y only)
  pin_grasp: true         # grasped vertices follow the action exactly (the simulator's grasp is hard)
  residual_velocity: true # predict the change from the last per-step displacement (0 = constant velocity)
gnn:                      # particle-GNN dynamics baseline (AdaptiGraph-style); same data and budget as the DDM
  <<: *train
  particles: 100
  radius_m: 0.08
  topk: 5
  hidden: 150
  message_steps: 3
  history: 3
  steps: 250
  batch_size: 8
template_fit:             # template-fit perception baseline (TRTM-style); same data and budget as the DPM
  <<: *train
  hidden: 128
  layers: 4
  groups: 64
  group_size: 32
  steps: 450               # the DPM's budget
  batch_size: 16
evaluate:
  horizon: {cloth: 15, tshirt: 35, longsleeve: 35}   # the paper's; capped by the shortest held-out episode
  emd_points: 512         # exact EMD on this many vertices (the same indices in both sets)
  max_items: 0            # 0: every held-out item
  samples: 4              # samples per diffusion prediction: the first is scored, all give mean and spread
  projection_sweeps: 64   # rows "<method>, projected": the estimate's triangles strain-limited to 1 -/+
                          # simulate.max_stretch (the simulator's STRAIN_SWEEPS); 0: no such rows
plan:                     # closed-loop MPC trials in the simulator (sized for the default study's time budget;
                          # params/paper.yaml has the paper's planner: 5 iterations x 16 samples)
  tasks:
    cloth: [fold_corner, pull, rotate]
    tshirt: [sleeves_in, pull, rotate]
  occlusions: [self, external, combined]
  trials: 3               # seeded trials per task, occlusion types in turn (Table 2): one per cell here
  fold_task: {cloth: fold_corner, tshirt: sleeves_in}
  variant_trials: 1       # fold trials per system variant (Table 3), also hand and uncertainty-aware runs
  method: cem             # cem | mppi
  iterations: 2           # CEM rounds per replan (3 before the 30-minute rebalance of 2026-12-20)
  samples: 8
  horizon: 5
  elites: 3
  init_std_m: 0.02
  mppi_lambda: 0.001
  tau: 0.01               # grasp softmax temperature (m; the paper's 1.0 is in unstated units)
  regrasp_m: 0.02         # keep the held vertex until its estimate is this close to its goal
  top_k: 10
  cost_mse: 1.0
  cost_chamfer: 1.0
  cost_smoothness: 0.1
  uncertainty_weight: 1.0 # spread cost of the uncertainty-aware run (0: skip that run)
  uncertainty_samples: 4
  sample_steps: 3         # DDIM steps of the DDM inside the planner (5 before the 30-minute rebalance)
  step_budget_factor: 1.5
  stall_replans: 3        # a trial ends as a stall after this many replans in a row chose the hold
  success_emd_mm: 45.0
  thresholds_mm: [10.0, 20.0, 30.0, 45.0, 60.0, 80.0]
  emd_points: 256
deploy:                   # the robot-host bundle (models/bundle) and `uniclothdiff serve`
  max_points: 200000      # points per cloud in a request (422 above: the schema's maxItems)
  min_points: 64          # fewest points (rows) of a cloud in a request (422 below)
  max_body_bytes: 33554432  # 32 MiB request body (413 above)
  max_pending: 32         # requests waiting for the engine (429 above)
  max_history: 8          # previous observations a plan request may carry
  workspace_min_m: [-1.0, -1.0, -0.3]    # robot base frame, z up; every cloud and mesh must lie inside
  workspace_max_m: [1.0, 1.0, 1.0]       # (catches millimetres and camera frames; cloth may hang off the table)
  floor_m: 0.0            # table surface height in the base frame: the grasped point stays above it
  max_iterations: 10      # caps of a request's planner budget (defaults: plan.iterations / samples / horizon)
  max_samples: 32
  max_horizon: 10
  uncertainty_samples: 8  # samples of the spread returned when a request asks for uncertainty
  scale_range: [0.8, 1.25]  # scale + ICP alignment of an estimate to its cloud
  icp_max_distance_m: 0.02
  icp_iterations: 30
  icp_max_rotation_deg: 30.0

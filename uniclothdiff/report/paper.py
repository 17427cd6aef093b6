"""The paper's published numbers, for the columns next to ours (UniClothDiff, CoRL 2025).

Values are copied as printed, with the paper's per-column scale (e.g. MSE "x 10^-1"). The paper
does not state the units behind those scales, so they are shown as published and never converted
or compared numerically with ours (ours are in mm^2 and mm). Each entry is (mean, 95% CI).
"""
from __future__ import annotations

# Table 1: state estimation. Simulation MSE, CD, EMD; real world CD, EMD; every column x 10^-1.
# Table 1 baselines this study does not run, and why (the report's Table 1 says so in their rows).
NOT_REPRODUCED = {
    "garmentnets": "needs its CLOTH3D-trained checkpoint and a GPU (canonical-space volumetric network)",
    "medor": "needs its CLOTH3D-trained checkpoint and a GPU (test-time mesh optimisation)",
}
TABLE1_SCALE = "x10^-1"
TABLE1 = {
    "cloth": {
        "template_fit": {"mse": (5.07, 0.22), "cd": (2.67, 0.61), "emd": (1.65, 0.71),
                         "real_cd": (1.85, 0.15), "real_emd": (0.86, 0.23)},
        "transformer": {"mse": (5.44, 0.41), "cd": (2.17, 0.19), "emd": (1.61, 0.45),
                        "real_cd": (1.72, 0.22), "real_emd": (0.78, 0.33)},
        "dpm": {"mse": (2.32, 0.21), "cd": (1.95, 0.25), "emd": (1.48, 0.47),
                "real_cd": (1.13, 0.25), "real_emd": (0.54, 0.49)},
    },
    "tshirt": {
        "garmentnets": {"mse": (18.6, 1.35), "cd": (6.23, 0.79), "emd": (2.79, 0.64),
                        "real_cd": (7.18, 0.51), "real_emd": (2.86, 0.46)},
        "medor": {"mse": (21.0, 1.54), "cd": (6.87, 0.95), "emd": (2.24, 0.29),
                  "real_cd": (5.01, 0.48), "real_emd": (2.49, 0.32)},
        "template_fit": {"mse": (6.30, 0.45), "cd": (5.15, 0.96), "emd": (2.15, 0.29),
                         "real_cd": (3.18, 0.44), "real_emd": (1.99, 0.29)},
        "transformer": {"mse": (9.12, 0.57), "cd": (5.56, 0.63), "emd": (1.99, 0.62),
                        "real_cd": (2.34, 0.37), "real_emd": (1.91, 0.33)},
        "dpm": {"mse": (2.76, 0.19), "cd": (3.22, 0.41), "emd": (1.95, 0.56),
                "real_cd": (2.17, 0.28), "real_emd": (1.88, 0.61)},
    },
}

# Table 2: real-world manipulation, successes out of 10 per occlusion type (self, external, combined).
TABLE2 = {
    "cloth": {"gnn": (6, 4, 3), "ddm": (9, 8, 6)},
    "tshirt": {"gnn": (1, 2, 2), "ddm": (9, 7, 6)},
    "longsleeve": {"gnn": (2, 2, 0), "ddm": (7, 6, 4)},
}
TABLE2_TRIALS = 10

# Table 3: success out of 10 of each dynamics + perception variant.
TABLE3_TRIALS = 10
TABLE3 = {"cloth": {"ddm+dpm": 9, "transformer+dpm": 3, "gnn+dpm": 6, "ddm+transformer": 5,
                    "transformer+transformer": 2, "gnn+transformer": 5},
          "tshirt": {"ddm+dpm": 8, "transformer+dpm": 5, "gnn+dpm": 1, "ddm+transformer": 3,
                     "transformer+transformer": 1, "gnn+transformer": 0}}

# Tables 4 and 5: dynamics from ground-truth and perceived input. MSE x 10^-3, CD and EMD x 10^-2.
DYNAMICS_SCALE = {"mse": "x10^-3", "cd": "x10^-2", "emd": "x10^-2"}
TABLE4 = {
    "cloth": {"gnn": {"mse": (0.75, 0.23), "cd": (3.89, 0.80), "emd": (6.13, 2.96)},
              "transformer": {"mse": (0.61, 0.23), "cd": (1.85, 0.33), "emd": (5.47, 1.50)},
              "ddm": {"mse": (0.05, 0.04), "cd": (0.63, 0.28), "emd": (3.47, 0.60)}},
    "tshirt": {"gnn": {"mse": (6.36, 1.45), "cd": (8.57, 1.06), "emd": (7.89, 1.79)},
               "transformer": {"mse": (3.22, 0.30), "cd": (2.80, 0.23), "emd": (7.57, 0.52)},
               "ddm": {"mse": (0.35, 0.13), "cd": (0.73, 0.07), "emd": (2.84, 0.47)}},
}
TABLE5 = {
    "cloth": {"gnn": {"mse": (2.17, 1.44), "cd": (5.02, 0.90), "emd": (7.31, 4.65)},
              "transformer": {"mse": (1.30, 0.65), "cd": (2.27, 0.46), "emd": (7.06, 2.08)},
              "ddm": {"mse": (0.66, 0.45), "cd": (2.12, 0.54), "emd": (5.51, 1.03)}},
    "tshirt": {"gnn": {"mse": (6.36, 1.30), "cd": (8.88, 1.12), "emd": (8.29, 1.94)},
               "transformer": {"mse": (4.18, 0.73), "cd": (4.26, 0.51), "emd": (7.93, 0.70)},
               "ddm": {"mse": (0.55, 0.27), "cd": (1.49, 0.13), "emd": (3.22, 0.47)}},
}

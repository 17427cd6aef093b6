"""Training data for the models: DPM pairs (fused cloud -> mesh) and DDM windows (history + actions ->
future displacements), normalised by statistics computed from the training split only.

Splits are by episode (or perception state): simulate marks the held-out test items; the last
`val_fraction` of the remaining ones validate.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .episodes import read_episodes
from .npz import read_manifest
from .observations import read_observations


def split_train_val(indices: list[int], val_fraction: float, train_subset: float = 1.0) -> tuple[set[int], set[int]]:
    """Training and validation item indices (validation: the last share of the sorted indices).

    train_subset keeps the first share (at least one) of the training indices; the validation indices
    do not depend on it, and a smaller subset is a prefix of a larger one (items are drawn independently
    per index, so a prefix is a random subset)."""
    idx = sorted(set(indices))
    n_val = int(np.ceil(val_fraction * len(idx))) if val_fraction > 0 and len(idx) > 1 else 0
    n_val = min(n_val, len(idx) - 1)
    train = idx[: len(idx) - n_val]
    return set(train[: max(1, int(np.ceil(train_subset * len(train))))]), set(idx[len(idx) - n_val:])


@dataclass(frozen=True)
class PerceptionStats:
    """Positions are (x - centroid of the observed points) / pos_scale (m)."""

    pos_scale: float

    def as_tensors(self) -> dict[str, torch.Tensor]:
        return {"pos_scale": torch.tensor([self.pos_scale], dtype=torch.float32)}

    @staticmethod
    def from_tensors(t) -> "PerceptionStats":
        return PerceptionStats(float(t["pos_scale"][0]))


def z_symmetry_order(vertices: np.ndarray, tol: float = 1e-4) -> int:
    """The largest k in (4, 3, 2) such that a turn by 360/k degrees about z (about the centroid) maps
    the rest vertices onto themselves (a square: 4); 1 if none does (a T-shirt)."""
    v = np.asarray(vertices, np.float64)
    v = v - v.mean(axis=0)
    scale = np.abs(v).max() or 1.0
    for k in (4, 3, 2):
        turned = v @ rotation_z(2 * np.pi / k).T
        nearest = np.sqrt(((turned[:, None] - v[None]) ** 2).sum(-1)).min(axis=1)
        if nearest.max() < tol * scale:
            return k
    return 1


def rotation_z(angle) -> np.ndarray:
    """(3, 3) rotation about z by angle (rad)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def augment_rotation_deg(vertices: np.ndarray, yaw_range_deg: float) -> float:
    """Half-range of the training rotation about z for a template and the simulator's yaw range.

    The target is template-ordered: a cloth with k-fold symmetry (a square: 4) turned by 360/k looks
    the same but numbers its vertices differently, so a cloud pins its vertex order only while the
    yaw stays inside +-180/k. Held-out yaws lie in +-yaw_range_deg; a turn of up to
    180/k - yaw_range_deg keeps every augmented pair unambiguous, and no turn beyond yaw_range_deg is
    drawn (held-out clouds never show more than twice the range). Square at +-30: 15; T-shirt: 30.
    """
    return float(np.clip(180.0 / z_symmetry_order(vertices) - yaw_range_deg, 0.0, yaw_range_deg))


@dataclass(frozen=True)
class PerceptionAugment:
    """Training-time changes of DPM pairs (params: dpm.augment), drawn from the step's generator.

    rotate_deg: cloud and mesh turn together about z through the cloud centroid by an angle uniform
    in +-rotate_deg (a consistent pair: the mapping is equivariant); jitter_m: Gaussian noise (m) on
    the points; resample: the N points are drawn with replacement from the stored cloud. Both pairs
    are then re-centred on the new cloud's centroid, as inference centres them.
    """

    rotate_deg: float
    jitter_m: float
    resample: bool

    @staticmethod
    def none() -> "PerceptionAugment":
        """No change (validation, test, and models trained without augmentation)."""
        return PerceptionAugment(0.0, 0.0, False)

    def __bool__(self):
        return bool(self.rotate_deg or self.jitter_m or self.resample)

    def __call__(self, batch: dict, pos_scale: float, generator=None) -> dict:
        """A batch of normalised pairs {points (B, N, 3), target (B, V, 3)} -> an augmented copy."""
        points, target = batch["points"], batch["target"]
        b, n, _ = points.shape
        kw = dict(generator=generator, device=points.device)
        if self.resample:
            idx = torch.randint(n, (b, n), **kw)
            points = points.gather(1, idx[..., None].expand(b, n, 3))
        if self.jitter_m:
            points = points + torch.randn(points.shape, **kw, dtype=points.dtype) * (self.jitter_m / pos_scale)
        centre = points.mean(dim=1, keepdim=True)
        points, target = points - centre, target - centre
        if self.rotate_deg:
            angle = (torch.rand(b, **kw, dtype=points.dtype) * 2 - 1) * np.deg2rad(self.rotate_deg)
            c, s, zero, one = angle.cos(), angle.sin(), torch.zeros_like(angle), torch.ones_like(angle)
            rot = torch.stack([c, -s, zero, s, c, zero, zero, zero, one], dim=-1).reshape(b, 3, 3)
            points, target = points @ rot.transpose(1, 2), target @ rot.transpose(1, 2)
        return {**batch, "points": points, "target": target}


class PerceptionPairs(torch.utils.data.Dataset):
    """(normalised fused cloud, normalised template-ordered ground-truth mesh) pairs.

    augment: what the training loss applies to each batch (augment_batch); the train split's only.
    """

    def __init__(self, observations, stats: PerceptionStats | None = None, augment: PerceptionAugment | None = None):
        obs = [o for o in observations if o.positions is not None]
        if not obs:
            raise ValueError("no observations with ground truth for the DPM")
        self.points = np.stack([o.points for o in obs]).astype(np.float32)
        self.positions = np.stack([o.positions for o in obs]).astype(np.float32)
        self.centre = self.points.mean(axis=1, keepdims=True)
        self.stats = stats or PerceptionStats(float(np.std(self.positions - self.centre)) or 1.0)
        self.augment = augment or PerceptionAugment.none()

    def __len__(self):
        return len(self.points)

    def __getitem__(self, i):
        s = self.stats.pos_scale
        return {"points": torch.from_numpy((self.points[i] - self.centre[i]) / s),
                "target": torch.from_numpy((self.positions[i] - self.centre[i]) / s)}

    def augment_batch(self, batch: dict, generator=None) -> dict:
        """A collated batch of this dataset's items, augmented (unchanged without augmentation)."""
        return self.augment(batch, self.stats.pos_scale, generator) if self.augment else batch


def perception_splits(fuse_dir, val_fraction: float, augment: PerceptionAugment, train_subset: float = 1.0):
    """Train / validation / test DPM datasets of a fuse output (stats from train only; the training
    split alone augments; train_subset: split_train_val).

    Perception states split by their index; mid-manipulation frames (source "manipulation", fused inside
    training episodes) by their episode's index, as the dynamics models split those episodes
    (dynamics_splits, with the same val_fraction and train_subset: the schema holds the models' val_fraction
    equal), so that no frame of a dynamics validation episode trains the DPM. The test split is the
    held-out perception states."""
    obs = list(read_observations(fuse_dir))
    states = [o for o in obs if o.source == "perception"]
    moving = [o for o in obs if o.source == "manipulation" and o.split == "train"]
    train_idx, val_idx = split_train_val([o.index for o in states if o.split == "train"], val_fraction, train_subset)
    # Split on every training episode (the fuse manifest's list), not on those whose frames were fused: a
    # dropped observation must not move the boundary between the dynamics models' training and validation.
    episodes = read_manifest(fuse_dir, verify=False).get("train_episodes") if moving else []
    if moving and episodes is None:
        raise ValueError(f"{fuse_dir}/manifest.json lists no train_episodes (a fuse output from before "
                         f"fuse.manipulation_frames: rerun the fuse stage)")
    ep_train, ep_val = split_train_val(episodes, val_fraction, train_subset)
    train = PerceptionPairs([o for o in states if o.split == "train" and o.index in train_idx]
                            + [o for o in moving if o.index in ep_train], augment=augment)
    pick = lambda keep: PerceptionPairs(keep, train.stats) if keep else None  # noqa: E731
    return (train, pick([o for o in states if o.split == "train" and o.index in val_idx]
                        + [o for o in moving if o.index in ep_val]),
            pick([o for o in states if o.split == "test"]))


@dataclass(frozen=True)
class DynamicsStats:
    """Per-axis statistics of per-step displacements and actions, and the position scale (m).

    target_lo / target_hi: the per-axis range of the normalised displacements in the training split
    (the diffusion sampler clips its x0 estimate to it); None where unknown.
    """

    disp_mean: np.ndarray
    disp_std: np.ndarray
    action_std: np.ndarray
    pos_scale: float
    target_lo: np.ndarray | None = None
    target_hi: np.ndarray | None = None

    def as_tensors(self) -> dict[str, torch.Tensor]:
        out = {"disp_mean": torch.tensor(self.disp_mean, dtype=torch.float32),
               "disp_std": torch.tensor(self.disp_std, dtype=torch.float32),
               "action_std": torch.tensor(self.action_std, dtype=torch.float32),
               "pos_scale": torch.tensor([self.pos_scale], dtype=torch.float32)}
        if self.target_lo is not None:
            out.update(target_lo=torch.tensor(self.target_lo, dtype=torch.float32),
                       target_hi=torch.tensor(self.target_hi, dtype=torch.float32))
        return out

    @staticmethod
    def from_tensors(t) -> "DynamicsStats":
        rng = (t["target_lo"].numpy(), t["target_hi"].numpy()) if "target_lo" in t else (None, None)
        return DynamicsStats(t["disp_mean"].numpy(), t["disp_std"].numpy(), t["action_std"].numpy(),
                             float(t["pos_scale"][0]), *rng)


@dataclass(frozen=True)
class DynamicsPrior:
    """What every dynamics model (the DDM, its regression ablation, the GNN) is told beyond the
    history positions, the grasp mask and the action tokens (params: dynamics_prior).

    velocity: each vertex's last per-step displacement; vertex_action: the action written on the
    grasped vertices of each future frame; height: positions keep their height above the table
    (centred in x-y only; off: centred in 3-D); pin_grasp: grasped vertices follow the action exactly
    (the simulator's grasp is a hard constraint); residual_velocity: the model predicts each step's
    displacement as the last observed one plus a learned change (zero output = constant velocity).
    """

    velocity: bool
    vertex_action: bool
    height: bool
    pin_grasp: bool
    residual_velocity: bool

    @staticmethod
    def from_section(section) -> "DynamicsPrior":
        """From the validated params section (config: DynamicsPriorParams) or a saved model's copy of it."""
        return DynamicsPrior(**(section if isinstance(section, dict) else section.model_dump()))


def history_centre(last_frame, height: bool):
    """The point a window's positions are taken relative to: the last frame's centroid, with z = 0
    (the table) when heights stay absolute. numpy (V, 3) -> (3,) or torch (B, V, 3) -> (B, 1, 1, 3)."""
    if isinstance(last_frame, np.ndarray):
        c = last_frame.mean(axis=0)
        if height:
            c[2] = 0.0
        return c
    c = last_frame.mean(dim=1)
    if height:
        c = torch.cat([c[:, :2], c.new_zeros(len(c), 1)], dim=1)
    return c[:, None, None]


def grasp_mask(positions: np.ndarray, vertex: int, hand_radius_m: float = 0.0) -> np.ndarray:
    """(V,) float32: 1 on the grasped vertex (and, for a hand, every vertex within its radius)."""
    mask = np.zeros(len(positions), dtype=np.float32)
    if vertex >= 0:
        if hand_radius_m > 0:
            mask[np.linalg.norm(positions - positions[vertex], axis=1) <= hand_radius_m] = 1.0
        mask[vertex] = 1.0
    return mask


class DynamicsWindows(torch.utils.data.Dataset):
    """Every window of H history frames and F future steps inside the given episodes."""

    def __init__(self, episodes, history: int, future: int, stats: DynamicsStats | None = None,
                 hand_radius_m: float = 0.0, *, prior: DynamicsPrior):
        self.history, self.future, self.hand_radius_m, self.prior = history, future, hand_radius_m, prior
        self.episodes = [e for e in episodes if e.n_steps >= history - 1 + future]
        if not self.episodes:
            raise ValueError(f"no episode is long enough for {history} history frames and {future} future steps")
        self.windows = [(k, s) for k, e in enumerate(self.episodes) for s in range(e.n_steps - (history - 1 + future) + 1)]
        self.stats = stats or self._stats()
        self.augment = None  # what the training loss applies to each batch (augment_batch): use_perceived

    def use_perceived(self, errors) -> None:
        """Train on perceived histories (data.perceived.PerceivedErrors, applied per batch by augment_batch);
        the clip range of the statistics widens to the targets they add."""
        self.augment = errors if errors else None
        if self.augment:
            self.stats = errors.widened(self.stats)

    def augment_batch(self, batch: dict, generator=None) -> dict:
        """A collated batch of this dataset's windows, with perceived histories if use_perceived said so."""
        return self.augment(batch, self.stats, generator) if self.augment else batch

    def _stats(self) -> DynamicsStats:
        """Displacement and action statistics of these episodes; the clip range (target_lo / target_hi)
        leaves out the vertices the prior pins to the action (their targets are known, never sampled)."""
        disp = np.concatenate([np.diff(e.positions, axis=0).reshape(-1, 3) for e in self.episodes])
        acts = np.concatenate([e.actions for e in self.episodes])
        rel = np.concatenate([(e.positions - e.positions.mean(axis=1, keepdims=True)).reshape(-1, 3)
                              for e in self.episodes])
        mean, std = disp.mean(0), np.maximum(disp.std(0), 1e-6)
        norm = (disp - mean) / std
        if self.prior.pin_grasp:
            free = np.concatenate([1.0 - np.stack([grasp_mask(e.positions[t], int(e.grasp[t]), self.hand_radius_m)
                                                   for t in range(e.n_steps)]).reshape(-1) for e in self.episodes])
            norm = norm[free > 0] if (free > 0).any() else norm
        return DynamicsStats(mean, std, np.maximum(acts.std(0), 1e-6), float(rel.std()) or 1.0,
                             norm.min(0), norm.max(0))

    def raw(self, i):
        """Window i in metres: history (H,V,3), future displacements (F,V,3), actions (F,3), and the
        grasped vertex of each future step (F,) (-1: released)."""
        k, s = self.windows[i]
        e, H, F = self.episodes[k], self.history, self.future
        hist = e.positions[s:s + H]
        fut = e.positions[s + H - 1:s + H + F]
        return (hist, np.diff(fut, axis=0), e.actions[s + H - 1:s + H - 1 + F],
                np.asarray(e.grasp[s + H - 1:s + H - 1 + F], dtype=np.int64))

    def __len__(self):
        return len(self.windows)

    def __getitem__(self, i):
        hist, disp, acts, grasp = self.raw(i)
        return normalise_window(hist, acts, grasp, self.stats, self.hand_radius_m, disp, self.prior.height)


def grasp_masks(positions: np.ndarray, grasp, hand_radius_m: float = 0.0) -> np.ndarray:
    """(F, V) float32: the grasp mask of each future step, on the positions where the window starts."""
    return np.stack([grasp_mask(positions, int(g), hand_radius_m) for g in np.asarray(grasp).reshape(-1)])


def normalise_window(hist, actions, grasp, stats: DynamicsStats, hand_radius_m=0.0, disp=None,
                     height: bool = True) -> dict:
    """Model inputs of one window (and its target when disp is given); grasp is the vertex of each future step."""
    centre = history_centre(hist[-1], height)
    item = {"history": torch.from_numpy(((hist - centre) / stats.pos_scale).astype(np.float32)),
            "grasp_mask": torch.from_numpy(grasp_masks(hist[-1], grasp, hand_radius_m)),
            "actions": torch.from_numpy((np.asarray(actions) / stats.action_std).astype(np.float32))}
    if disp is not None:
        item["target"] = torch.from_numpy(((disp - stats.disp_mean) / stats.disp_std).astype(np.float32))
    return item


def dynamics_splits(sim_dir, history: int, future: int, val_fraction: float, hand_radius_m: float,
                    windows, prior: DynamicsPrior, val_future: int | None = None, train_subset: float = 1.0):
    """Train / validation / test window datasets of a simulate output (stats from train only).

    windows is the training dataset class (DynamicsWindows, or a subclass with other item tensors);
    validation and test windows are DynamicsWindows of val_future steps (default: future), so that
    models trained on different window lengths validate on the same ones. train_subset: split_train_val.
    """
    eps = list(read_episodes(sim_dir))
    train_idx, val_idx = split_train_val([e.index for e in eps if e.split == "train"], val_fraction, train_subset)
    train = windows([e for e in eps if e.index in train_idx and e.split == "train"], history, future,
                    hand_radius_m=hand_radius_m, prior=prior)

    def pick(keep):
        try:
            return DynamicsWindows(keep, history, val_future or future, train.stats, hand_radius_m,
                                   prior=prior) if keep else None
        except ValueError:
            return None

    return (train, pick([e for e in eps if e.index in val_idx and e.split == "train"]),
            pick([e for e in eps if e.split == "test"]))

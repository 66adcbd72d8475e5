"""A compact U-Net that segments the surface under study from RGB + depth (SPEC §2 stage 1b).

The report segments with HRNet fine-tuned on real scenes (90.2 % IoU). Here
the labels come free from the renderer: a dataset of :mod:`.dataset` holds
for every surface its label image and the label of the patch under study,
so the target is ``label == target_label`` (the patch) against everything
else (ground, other patches, sky). No weights are downloaded, ever: the net
is trained from scratch by :func:`train_segnet` on our own renders.

Input (what the robot's D435 gives): RGB (uint8) and the noisy depth image
(0 = invalid), resized to ``input_size`` (default 128×72 — W×H —, area
interpolation for RGB, nearest for depth), as 7 channels: RGB/255, depth/5 m
(clipped to [0, 2]), the valid-depth mask, and the normalised row and column
coordinates (CoordConv: the patch ahead lies low and central). Output: one
logit per input pixel, bilinearly upsampled to the full image and thresholded
at 0 (p = 0.5) by :func:`segment`.

Architecture: 3-level U-Net, channels 8-16-32 with a 32-channel bottleneck
(``base_channels`` = 8), two 3×3 conv + BatchNorm + ReLU per block, max-pool
down, transposed-conv up, skip connections; 5.9·10⁴ parameters. Loss:
binary cross-entropy + soft Dice (per image). Adam, lr 3e-3, cosine decay,
batch 32, horizontal-flip and brightness augmentation, seeded
(``torch.Generator``, ``torch.manual_seed``). Every 8th surface of the
training set is held out.

Measured (``train_segnet("out/perception/calib", ...)``, 525 training
renders of the seed-1 set, defaults, 2 shared CPU cores): 218 s; IoU at full
resolution on the 75 held-out renders 0.918 (mean over images), on the 600
renders of the seed-2 evaluation set 0.902 (mean; pooled 0.947, p10 0.78 —
the smallest, farthest patches are the hardest). The resolution bounds it
little: the ground-truth masks down- and upsampled at 96×64 keep a mean IoU
of 0.99. At 96×64 and 40 epochs it scored 0.888 on the evaluation set.

Weights file: ``torch.save({"state_dict": ..., "meta": {...}})`` written
whole; it loads with ``torch.load(..., weights_only=True)`` (tensors and
plain Python values only).
"""

from __future__ import annotations

import abc
import functools
import math
import os
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from modrob_drake._io import atomic_path

__all__ = ["SegNet", "DEFAULT_WEIGHTS", "DEFAULT_INPUT_SIZE", "prepare_input", "train_segnet",
           "load_segnet", "segment", "iou", "FORMAT"]

FORMAT = "modrob_drake.segnet/1"
#: (width, height) the images are resized to.
DEFAULT_INPUT_SIZE = (128, 72)
#: Where the CLI writes / the evaluation looks for the weights by default.
DEFAULT_WEIGHTS = Path("out/perception/segnet.pt")
IN_CHANNELS = 7
DEPTH_SCALE_M = 5.0


def _torch():
    from modrob_drake._learn import import_torch

    return import_torch("the segmentation net (train-seg, --mask net)")


@functools.lru_cache(maxsize=1)
def _net_class():
    torch = _torch()
    nn = torch.nn

    def block(cin: int, cout: int) -> Any:
        return nn.Sequential(
            nn.Conv2d(cin, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True),
            nn.Conv2d(cout, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))

    class _SegNet(nn.Module):
        def __init__(self, base: int = 16) -> None:
            super().__init__()
            c1, c2, c3 = base, 2 * base, 4 * base
            self.enc1, self.enc2, self.enc3 = block(IN_CHANNELS, c1), block(c1, c2), block(c2, c3)
            self.pool = nn.MaxPool2d(2)
            self.mid = block(c3, c3)
            self.up3 = nn.ConvTranspose2d(c3, c3, 2, stride=2)
            self.dec3 = block(2 * c3, c2)
            self.up2 = nn.ConvTranspose2d(c2, c2, 2, stride=2)
            self.dec2 = block(2 * c2, c1)
            self.up1 = nn.ConvTranspose2d(c1, c1, 2, stride=2)
            self.dec1 = block(2 * c1, c1)
            self.head = nn.Conv2d(c1, 1, 1)
            self.meta: dict[str, Any] = {}

        def forward(self, x):
            e1 = self.enc1(x)
            e2 = self.enc2(self.pool(e1))
            e3 = self.enc3(self.pool(e2))
            m = self.mid(self.pool(e3))
            d3 = self.dec3(torch.cat((self.up3(m), e3), 1))
            d2 = self.dec2(torch.cat((self.up2(d3), e2), 1))
            d1 = self.dec1(torch.cat((self.up1(d2), e1), 1))
            return self.head(d1)

    SegNet.register(_SegNet)
    return _SegNet


class SegNet(abc.ABC):
    """The segmentation network type: a ``torch.nn.Module`` (built lazily, so
    importing this module does not import torch) with a ``meta`` dict;
    ``isinstance(x, SegNet)`` is true for the nets of this module."""


def _new_net(base: int = 16) -> Any:
    return _net_class()(base)


def _check_size(size: Sequence[int]) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in size)
    except (TypeError, ValueError):
        raise ValueError(f"input_size: {size!r} must be (width, height)") from None
    if w < 16 or h < 16 or w % 8 or h % 8:
        raise ValueError(f"input_size: {size!r} must be ≥ 16 and divisible by 8 (3 poolings)")
    return w, h


def prepare_input(rgb: np.ndarray, depth: np.ndarray,
                  input_size: Sequence[int] = DEFAULT_INPUT_SIZE) -> np.ndarray:
    """The (7, h, w) float32 network input of one image (module docstring)."""
    import cv2

    w, h = _check_size(input_size)
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] < 3:
        raise ValueError(f"rgb: expected an (H, W, 3|4) image, got shape {rgb.shape}")
    rgb = rgb[:, :, :3]
    z = np.asarray(depth, dtype=np.float32)
    if z.ndim == 3:
        z = z[:, :, 0]
    if z.shape != rgb.shape[:2]:
        raise ValueError(f"depth: shape {z.shape} does not match rgb {rgb.shape[:2]}")
    valid = np.isfinite(z) & (z > 0)
    z = np.where(valid, z, 0.0).astype(np.float32)
    c = cv2.resize(rgb.astype(np.uint8), (w, h), interpolation=cv2.INTER_AREA)
    zs = cv2.resize(z, (w, h), interpolation=cv2.INTER_NEAREST)
    vs = cv2.resize(valid.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST)
    rows = np.broadcast_to(np.linspace(-1, 1, h, dtype=np.float32)[:, None], (h, w))
    cols = np.broadcast_to(np.linspace(-1, 1, w, dtype=np.float32)[None, :], (h, w))
    x = np.concatenate((np.moveaxis(c, 2, 0).astype(np.float32) / 255.0,
                        np.clip(zs / DEPTH_SCALE_M, 0.0, 2.0)[None],
                        vs.astype(np.float32)[None], rows[None], cols[None]), axis=0)
    return np.ascontiguousarray(x, dtype=np.float32)


def _target(label: np.ndarray, target_label: int, input_size: Sequence[int]) -> np.ndarray:
    import cv2

    w, h = input_size
    m = (np.asarray(label) == target_label).astype(np.uint8)
    return cv2.resize(m, (w, h), interpolation=cv2.INTER_NEAREST).astype(np.float32)


def iou(pred: np.ndarray, truth: np.ndarray) -> float:
    """Intersection over union of two bool masks (1.0 when both are empty)."""
    p, t = np.asarray(pred, dtype=bool), np.asarray(truth, dtype=bool)
    union = int(np.sum(p | t))
    return 1.0 if union == 0 else float(np.sum(p & t)) / union


def _logits_full(net: Any, x: np.ndarray, full_hw: tuple[int, int]):
    torch = _torch()
    with torch.no_grad():
        logit = net(torch.from_numpy(x))
        return torch.nn.functional.interpolate(logit, size=full_hw, mode="bilinear",
                                               align_corners=False)[:, 0].numpy()


def segment(model: Any, rgb: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """Foreground mask (H, W) bool of the surface under study (SPEC §2 stage
    1b): the net's logits upsampled bilinearly to the image and thresholded
    at 0."""
    if not isinstance(model, SegNet):
        raise ValueError(f"model: expected a segmentation net from load_segnet/train_segnet, "
                         f"got {type(model).__name__}")
    size = tuple(model.meta.get("input_size", DEFAULT_INPUT_SIZE))
    model.eval()
    x = prepare_input(rgb, depth, size)[None]
    H, W = np.asarray(rgb).shape[:2]
    return _logits_full(model, x, (H, W))[0] > 0.0


def _load_arrays(files: Sequence[Path], input_size, noisy: bool):
    from modrob_drake.perception.samples import load_sample

    X, Y, full = [], [], []
    for f in files:
        s = load_sample(f)
        depth = s["depth_noisy"] if noisy else s["depth"]
        X.append(prepare_input(s["rgb"], depth, input_size))
        Y.append(_target(s["label"], s["target_label"], input_size))
        full.append((s["rgb"], depth, s["label"] == s["target_label"]))
    return np.stack(X), np.stack(Y)[:, None], full


def evaluate_segnet(model: Any, data_dir: str | os.PathLike, *, noisy: bool = True,
                    files: Sequence[Path] | None = None) -> dict[str, float]:
    """IoU of the net on the renders of a dataset, at full resolution:
    ``mean``, ``median``, ``p10`` over the images and ``pooled`` (summed
    intersections over summed unions)."""
    from modrob_drake.perception.samples import list_samples, load_sample

    files = list_samples(data_dir) if files is None else files
    ious, inter, union = [], 0, 0
    for f in files:
        s = load_sample(f)
        m = segment(model, s["rgb"], s["depth_noisy"] if noisy else s["depth"])
        t = s["label"] == s["target_label"]
        ious.append(iou(m, t))
        inter += int(np.sum(m & t))
        union += int(np.sum(m | t))
    a = np.array(ious)
    return {"mean": float(a.mean()), "median": float(np.median(a)),
            "p10": float(np.percentile(a, 10)), "pooled": inter / max(union, 1),
            "n_images": int(a.size)}


def train_segnet(data_dir: str | os.PathLike, out: str | os.PathLike | None, *,
                 epochs: int = 50, seed: int = 0, progress: bool = True,
                 batch_size: int = 32, lr: float = 3e-3,
                 input_size: Sequence[int] = DEFAULT_INPUT_SIZE, val_every: int = 8,
                 base_channels: int = 8, noisy: bool = True,
                 max_surfaces: int | None = None) -> Any:
    """Train the U-Net on the renders of a dataset (SPEC §2 stage 1b).

    Every ``val_every``-th surface of ``data_dir`` (in manifest order) is
    held out; the rest train. After training the held-out IoU (full
    resolution, :func:`evaluate_segnet`) and that of an all-background
    predictor (0 unless a target is empty) are stored in the net's ``meta``
    with the settings, the dataset seed and the training time; the weights
    and meta are written to ``out`` (unless None) as one file, whole.
    Returns the trained net (eval mode).
    """
    torch = _torch()
    from modrob_drake.perception.samples import list_samples, load_manifest

    for name, v, lo in (("epochs", epochs, 1), ("batch_size", batch_size, 1),
                        ("val_every", val_every, 2), ("base_channels", base_channels, 4)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
            raise ValueError(f"{name}: {v!r} must be an int ≥ {lo}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed: {seed!r} must be an int ≥ 0")
    if not (isinstance(lr, (int, float)) and math.isfinite(lr) and lr > 0):
        raise ValueError(f"lr: {lr!r} must be a finite number > 0")
    size = _check_size(input_size)
    man = load_manifest(data_dir)
    files = list_samples(data_dir)
    if max_surfaces is not None:
        files = files[:int(max_surfaces)]
    val_files = [f for i, f in enumerate(files) if i % val_every == val_every - 1]
    train_files = [f for i, f in enumerate(files) if i % val_every != val_every - 1]
    if not train_files or not val_files:
        raise ValueError(f"data_dir: {len(files)} surfaces are too few for a train/held-out "
                         f"split with val_every = {val_every}")
    t0 = time.perf_counter()
    X, Y, _ = _load_arrays(train_files, size, noisy)
    torch.manual_seed(int(seed))
    gen = torch.Generator().manual_seed(int(seed))
    net = _new_net(int(base_channels))
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    steps_per_epoch = max(1, math.ceil(len(X) / batch_size))
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=epochs * steps_per_epoch)
    Xt, Yt = torch.from_numpy(X), torch.from_numpy(Y)
    bce = torch.nn.BCEWithLogitsLoss()
    from .._progress import progress_bar

    losses = []
    net.train()
    for _ep in progress_bar(range(int(epochs)), desc="segnet", enabled=progress):
        perm = torch.randperm(len(Xt), generator=gen)
        ep_loss = 0.0
        for k in range(steps_per_epoch):
            idx = perm[k * batch_size:(k + 1) * batch_size]
            xb, yb = Xt[idx].clone(), Yt[idx]
            flip = torch.rand(len(idx), generator=gen) < 0.5
            if flip.any():      # mirror image and target; the column channel flips sign
                xb[flip] = torch.flip(xb[flip], dims=(3,))
                xb[flip, 6] = -xb[flip, 6]
                yb = yb.clone()
                yb[flip] = torch.flip(yb[flip], dims=(3,))
            gain = 0.8 + 0.4 * torch.rand((len(idx), 1, 1, 1), generator=gen)
            xb[:, :3] = torch.clamp(xb[:, :3] * gain, 0.0, 1.0)
            logit = net(xb)
            p = torch.sigmoid(logit)
            dice = 1.0 - (2.0 * (p * yb).sum((1, 2, 3)) + 1.0) / (p.sum((1, 2, 3))
                                                                + yb.sum((1, 2, 3)) + 1.0)
            loss = bce(logit, yb) + dice.mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            ep_loss += float(loss.detach()) * len(idx)
        losses.append(ep_loss / len(Xt))
    net.eval()
    train_s = time.perf_counter() - t0
    held = evaluate_segnet(net, data_dir, noisy=noisy, files=val_files)
    from modrob_drake.perception.samples import load_sample
    bg = float(np.mean([iou(np.zeros_like(s["label"], dtype=bool),
                            s["label"] == s["target_label"])
                        for s in (load_sample(f) for f in val_files)]))
    net.meta = {"format": FORMAT, "input_size": list(size), "base_channels": int(base_channels),
                "epochs": int(epochs), "seed": int(seed), "batch_size": int(batch_size),
                "lr": float(lr), "noisy": bool(noisy), "dataset_seed": int(man["seed"]),
                "dataset": str(Path(data_dir).name), "n_train": len(train_files),
                "n_heldout": len(val_files), "heldout_iou": held,
                "background_iou": bg, "train_s": train_s,
                "final_loss": losses[-1], "losses": [float(v) for v in losses]}
    if out is not None:
        save_segnet(net, out)
    return net


def save_segnet(net: Any, out: str | os.PathLike) -> Path:
    """Write the net's weights and ``meta`` to ``out`` whole (loads with
    ``weights_only=True``)."""
    torch = _torch()
    out = Path(out)
    with atomic_path(out) as tmp:
        torch.save({"state_dict": net.state_dict(), "meta": dict(net.meta)}, tmp)
    return out


def load_segnet(path: str | os.PathLike) -> Any:
    """Load a net written by :func:`train_segnet` (``torch.load(...,
    weights_only=True)``); ValueError if the file is missing or not ours."""
    torch = _torch()
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"segnet weights: file {str(path)!r} does not exist (train one with "
                         "`modrob perception train-seg`)")
    from modrob_drake._io import load_weights_file

    blob = load_weights_file(path, "modrob weights file (segnet)")
    meta = blob.get("meta", {}) if isinstance(blob.get("meta"), dict) else {}
    if meta.get("format") != FORMAT:
        raise ValueError(f"segnet weights: {str(path)!r} is not a {FORMAT} file")
    net = _new_net(int(meta.get("base_channels", 16)))
    net.load_state_dict(blob["state_dict"])
    net.meta = dict(meta)
    net.eval()
    return net

"""Training the IK network (SPEC §3, report Fig. 4): MSE, Adam, 5-fold CV picks the epochs.

Procedure (:func:`fit_ik`):

1. normalise (see :mod:`modrob_drake.kinematics.model`);
2. k-fold cross-validation (default 5 folds of a seeded permutation): for
   each fold train a fresh network for ``epochs_max`` epochs and record the
   validation MAE of the joint angles (degrees, mean over samples and
   joints) after every epoch;
3. the chosen epoch count is the one of the lowest *mean* validation MAE
   over the folds (report: 79 / 89 / 78 epochs for 1 / 2 / 3 modules);
4. retrain one network on all samples for that many epochs; its MAE on the
   training samples is the report's "training MAE".

Training targets (``train_ik(targets=...)``): ``"canonical"`` (default) —
each sample's canonical IK solution
(:mod:`~modrob_drake.kinematics.branches`), so that ``p → q`` is a function
where IK has several solutions; ``"drawn"`` — the report's baseline, the
drawn tuples themselves (for 3 modules the network then averages the elbow
branches: ≈ 13 mm end-point MAE; kept so that Table 3 can be compared).
For 1 and 2 modules the two are the same data.

Adam with an exponentially decaying learning rate (see ``lr_decay``);
mini-batches of ``batch_size`` (default 32, fewer for tiny sets; the report
gives none) from a seeded ``torch.Generator``; weight initialisation and dropout from
``torch.manual_seed`` (fold ``i`` uses ``seed + i``, the final fit
``seed + folds``). Same seed, same thread count → same weights.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from modrob_drake._io import atomic_path
from modrob_drake.formation import Formation

from .fk import as_formation
from .model import ACTIVATIONS, IkMlp, Normalization, default_architecture, save_model_file
from .branches import TARGETS, canonical_solutions
from .samples import DEDUP_DECIMALS, IkSamples, generate_samples, load_samples

__all__ = ["FitResult", "TrainReport", "fit_ik", "train_ik", "write_learning_curve"]


def _check_pos_int(name: str, value, lo: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < lo:
        raise ValueError(f"{name} must be an integer >= {lo}; got {value!r}")
    return int(value)


def _check_pos_float(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) \
            or not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a finite number > 0; got {value!r}")
    return float(value)


@dataclass
class FitResult:
    """Outcome of :func:`fit_ik`: the final network and the figures of its training."""

    model: IkMlp
    normalization: Normalization
    cv_val_mae_deg: np.ndarray  # (folds, epochs_max)
    cv_train_loss: np.ndarray  # (folds, epochs_max), normalised MSE
    chosen_epochs: int
    training_mae_deg: float
    final_train_loss: list[float]
    cv_time_s: float
    final_time_s: float
    batch_size: int

    @property
    def cv_mean_val_mae_deg(self) -> np.ndarray:
        """Mean over folds of the validation MAE per epoch (degrees)."""
        return self.cv_val_mae_deg.mean(axis=0)


def _mae_deg(model: IkMlp, x: torch.Tensor, q: np.ndarray, norm: Normalization) -> float:
    model.eval()
    with torch.no_grad():
        y = model(x).numpy().astype(float)
    model.train()
    return float(np.degrees(np.abs(norm.q_out(y) - q)).mean())


def _train_epochs(model: IkMlp, x: torch.Tensor, y: torch.Tensor, epochs: int, batch_size: int,
                  lr: float, gen: torch.Generator, on_epoch=None, lr_decay: float = 1.0
                  ) -> list[float]:
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.ExponentialLR(opt, gamma=lr_decay)
    loss_fn = nn.MSELoss()
    n = x.shape[0]
    losses = []
    model.train()
    for epoch in range(epochs):
        perm = torch.randperm(n, generator=gen)
        total = 0.0
        for start in range(0, n, batch_size):
            idx = perm[start:start + batch_size]
            opt.zero_grad(set_to_none=True)
            loss = loss_fn(model(x[idx]), y[idx])
            loss.backward()
            opt.step()
            total += float(loss.detach()) * idx.shape[0]
        losses.append(total / n)
        sched.step()
        if on_epoch is not None:
            on_epoch(epoch)
    return losses


def fit_ik(samples: IkSamples, *, hidden: tuple[int, ...] | None = None,
           dropout: float | None = None, activation: str = "relu", epochs_max: int = 200,
           batch_size: int | None = None, lr: float = 1e-3, lr_decay: float = 0.98,
           folds: int = 5,
           seed: int = 0, progress: bool = False) -> FitResult:
    """Train the IK MLP on ``samples`` with k-fold CV for the epoch count (SPEC §3, report Fig. 4).

    Args:
        samples: the training samples (``p`` → ``q``).
        hidden, dropout: layer sizes and dropout; default
            :func:`~modrob_drake.kinematics.model.default_architecture` of
            the chain's module count.
        activation: ``"relu"`` (default), ``"tanh"`` or ``"silu"``.
        epochs_max: epochs of every CV run (the candidates are 1..epochs_max).
        batch_size: Adam mini-batch size; ``None`` (default): 32, or fewer
            so that an epoch has at least 10 steps, ``max(1, min(32, N //
            10))`` — the report gives none; the de-duplicated 1-module set has
            about 21 samples, where 32 would make an epoch a single step.
        lr: Adam's (initial) learning rate.
        lr_decay: the learning rate is multiplied by this after every epoch
            (``ExponentialLR``; 1 = constant). Not in the report: with a
            constant rate the epoch-to-epoch noise of the MAE (a factor of
            2–4 late in training) makes the CV-chosen epoch count say
            nothing about the retrained network; the same schedule in the CV
            runs and the final run keeps the chosen count meaningful.
        folds: number of CV folds (>= 2; every fold needs at least one sample).
        seed: seed of the fold split, initialisation, dropout and batches.
        progress: show a tqdm progress bar.
    """
    if not isinstance(samples, IkSamples):
        raise ValueError(f"samples must be IkSamples; got {type(samples).__name__}")
    epochs_max = _check_pos_int("epochs_max", epochs_max)
    lr = _check_pos_float("lr", lr)
    lr_decay = _check_pos_float("lr_decay", lr_decay)
    if lr_decay > 1.0:
        raise ValueError(f"lr_decay must be in (0, 1]; got {lr_decay!r}")
    folds = _check_pos_int("folds", folds, 2)
    seed = _check_pos_int("seed", seed, 0)
    if activation not in ACTIVATIONS:
        raise ValueError(f"activation must be one of {sorted(ACTIVATIONS)}; got {activation!r}")
    N = len(samples)
    if N < folds:
        raise ValueError(f"samples: {N} samples cannot be split into folds={folds}; "
                         f"need at least {folds}")
    batch_size = max(1, min(32, N // 10)) if batch_size is None \
        else _check_pos_int("batch_size", batch_size)
    n = len(samples.joint_names)
    d_hidden, d_dropout = default_architecture(_num_modules(samples))
    hidden = d_hidden if hidden is None else tuple(int(h) for h in hidden)
    dropout = d_dropout if dropout is None else float(dropout)

    from .._progress import progress_bar

    norm = Normalization.fit(samples.p, samples.lower, samples.upper)
    x_all = torch.as_tensor(norm.p_in(samples.p), dtype=torch.float32)
    y_all = torch.as_tensor(norm.q_in(samples.q), dtype=torch.float32)
    rng = np.random.default_rng(seed)
    split = np.array_split(rng.permutation(N), folds)

    val_mae = np.empty((folds, epochs_max))
    train_loss = np.empty((folds, epochs_max))
    bar = progress_bar(total=folds * epochs_max, desc=f"{samples.formation} CV", enabled=progress,
                       leave=False)
    t0 = time.perf_counter()
    for i, val_idx in enumerate(split):
        tr_idx = np.concatenate([split[j] for j in range(folds) if j != i])
        torch.manual_seed(seed + i)
        model = IkMlp(n, hidden, dropout, activation)
        gen = torch.Generator().manual_seed(seed + i)
        x_val = x_all[val_idx]
        q_val = samples.q[val_idx]

        def on_epoch(epoch: int, i=i, model=model, x_val=x_val, q_val=q_val) -> None:
            val_mae[i, epoch] = _mae_deg(model, x_val, q_val, norm)
            bar.update(1)

        train_loss[i] = _train_epochs(model, x_all[tr_idx], y_all[tr_idx], epochs_max,
                                      batch_size, lr, gen, on_epoch, lr_decay)
    bar.close()
    cv_time = time.perf_counter() - t0
    chosen = int(np.argmin(val_mae.mean(axis=0))) + 1

    t1 = time.perf_counter()
    torch.manual_seed(seed + folds)
    model = IkMlp(n, hidden, dropout, activation)
    gen = torch.Generator().manual_seed(seed + folds)
    bar = progress_bar(total=chosen, desc=f"{samples.formation} final", enabled=progress,
                       leave=False)
    final_loss = _train_epochs(model, x_all, y_all, chosen, batch_size, lr, gen,
                               lambda _e: bar.update(1), lr_decay)
    bar.close()
    final_time = time.perf_counter() - t1
    model.eval()
    train_mae = _mae_deg(model, x_all, samples.q, norm)
    model.eval()
    return FitResult(model=model, normalization=norm, cv_val_mae_deg=val_mae,
                     cv_train_loss=train_loss, chosen_epochs=chosen, training_mae_deg=train_mae,
                     final_train_loss=final_loss, cv_time_s=cv_time, final_time_s=final_time,
                     batch_size=batch_size)


def _num_modules(samples: IkSamples) -> int:
    """Module count from the joint names ``m<i>_joint`` / ``m<i>_joint2``."""
    return len({name.split("_", 1)[0] for name in samples.joint_names})


def write_learning_curve(path: str | os.PathLike, fit: FitResult, title: str = "") -> Path:
    """PNG of the CV curve: per-fold and mean validation MAE per epoch, the chosen epoch."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    epochs = np.arange(1, fit.cv_val_mae_deg.shape[1] + 1)
    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=120)
    for i, curve in enumerate(fit.cv_val_mae_deg):
        ax.plot(epochs, curve, lw=0.6, alpha=0.5, label="fold validation" if i == 0 else None)
    mean = fit.cv_mean_val_mae_deg
    std = fit.cv_val_mae_deg.std(axis=0)
    ax.plot(epochs, mean, color="k", lw=1.6, label="mean validation")
    ax.fill_between(epochs, mean - std, mean + std, color="k", alpha=0.12)
    ax.axvline(fit.chosen_epochs, color="tab:red", ls="--",
               label=f"chosen: {fit.chosen_epochs} epochs")
    ax.set_yscale("log")
    ax.set_xlabel("epoch")
    ax.set_ylabel("joint-angle MAE [deg]")
    ax.set_title(title or "5-fold cross-validation")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return Path(path)


@dataclass
class TrainReport:
    """What :func:`train_ik` wrote and measured."""

    path: Path
    formation: str
    num_samples: int
    chosen_epochs: int
    training_mae_deg: float
    cv_min_mean_val_mae_deg: float
    training_time_s: float
    learning_curve_png: Path | None = None
    meta: dict[str, Any] = field(default_factory=dict)


def train_ik(formation_name: Formation | str, *, samples: int = 5000, seed: int = 0,
             out: str | os.PathLike, epochs_max: int = 200, progress: bool = True,
             learning_curve_png: str | os.PathLike | None = None,
             hidden: tuple[int, ...] | None = None, dropout: float | None = None,
             activation: str = "relu", batch_size: int | None = None, lr: float = 1e-3,
             lr_decay: float = 0.98, folds: int = 5,
             fk_method: str = "dh", dedup_decimals: int | None = DEDUP_DECIMALS,
             samples_path: str | os.PathLike | None = None,
             num_threads: int | None = None, targets: str = "canonical") -> TrainReport:
    """Sample, train (5-fold CV + retrain) and save the learned IK of one chain (SPEC §3).

    Args:
        formation_name: chain preset (``"manipulator-3"``) or a chain Formation.
        samples: joint tuples drawn (report: 5000); after de-duplication
            fewer remain (with 0.1 m modules: 21 / 835 / 3976 for 1 / 2 / 3
            manipulator modules at the report's 0.01 m rounding, seed 0 —
            ``len(generate_samples(name, children=False)[name])``).
        seed: seed of the tuples and of the training.
        out: weights file to write (``.pt``).
        epochs_max: longest CV run.
        progress: tqdm progress bars.
        learning_curve_png: also write the CV learning curve there.
        hidden, dropout, activation, batch_size, lr, lr_decay, folds: see
            :func:`fit_ik`.
        fk_method: FK used to make the samples (``"dh"`` or ``"drake"``).
        dedup_decimals: SPEC §3's rounding for de-duplication, ``None`` = off.
        samples_path: train on this sample file (from ``make_samples``, e.g.
            the child samples of a parent formation) instead of drawing.
        num_threads: ``torch.set_num_threads`` for the run (restored after);
            ``None`` keeps the current setting.
        targets: ``"canonical"`` (default: canonical IK solution per sample,
            single-valued) or ``"drawn"`` (the report's baseline); a sample
            file of drawn tuples is canonicalised on load when
            ``targets="canonical"``.

    Returns a :class:`TrainReport`; the file holds the weights and the
    metadata (see :mod:`modrob_drake.kinematics.model`).
    """
    f = as_formation(formation_name)
    seed = _check_pos_int("seed", seed, 0)
    if targets not in TARGETS:
        raise ValueError(f"targets must be one of {TARGETS}; got {targets!r}")
    if num_threads is not None:
        num_threads = _check_pos_int("num_threads", num_threads)
    out = Path(out)
    t0 = time.perf_counter()
    if samples_path is not None:
        data = load_samples(samples_path, f)
        if targets == "canonical" and data.targets != "canonical":
            data = dataclasses.replace(data, q=canonical_solutions(f, data.p, data.q),
                                       targets="canonical")
        elif targets == "drawn" and data.targets != "drawn":
            raise ValueError(f"{samples_path}: holds canonical targets; the drawn tuples "
                             "(targets='drawn') are not in it")
    else:
        samples = _check_pos_int("samples", samples)
        data = generate_samples(f, tuples=samples, seed=seed, method=fk_method,
                                dedup_decimals=dedup_decimals, children=False,
                                targets=targets)[f.name]
    t_samples = time.perf_counter() - t0
    old_threads = torch.get_num_threads()
    if num_threads is not None:
        torch.set_num_threads(num_threads)
    try:
        fit = fit_ik(data, hidden=hidden, dropout=dropout, activation=activation,
                     epochs_max=epochs_max, batch_size=batch_size, lr=lr, lr_decay=lr_decay,
                     folds=folds, seed=seed, progress=progress)
    finally:
        if num_threads is not None:
            torch.set_num_threads(old_threads)
    hidden_used = [m.out_features for m in fit.model.net if isinstance(m, nn.Linear)][:-1]
    dropout_used = next((float(m.p) for m in fit.model.net if isinstance(m, nn.Dropout)), 0.0)
    training_time = fit.cv_time_s + fit.final_time_s
    meta: dict[str, Any] = {
        "formation": f.name,
        "joint_names": list(f.joint_names),
        "joint_axes": list(f.joint_axes),
        "module_size": float(f.module.size),
        "lower": data.lower.tolist(),
        "upper": data.upper.tolist(),
        "normalization": fit.normalization.to_dict(),
        "angle_representation": "direct (each angle mapped from [lower, upper] onto [-1, 1])",
        "hidden": hidden_used,
        "dropout": dropout_used,
        "activation": activation,
        "training": {
            "num_samples": len(data),
            "targets": data.targets,
            "tuples_drawn": data.tuples_drawn,
            "samples_parent": data.parent,
            "seed": seed,
            "fk_method": data.fk_method,
            "dedup_decimals": data.dedup_decimals,
            "epochs_max": epochs_max,
            "batch_size": fit.batch_size,
            "lr": lr,
            "lr_decay_per_epoch": lr_decay,
            "folds": folds,
            "loss": "MSE of the normalised angles",
            "optimizer": "Adam",
            "cv_mean_val_mae_deg": fit.cv_mean_val_mae_deg.tolist(),
            "cv_std_val_mae_deg": fit.cv_val_mae_deg.std(axis=0).tolist(),
            "chosen_epochs": fit.chosen_epochs,
            "training_mae_deg": fit.training_mae_deg,
            "final_train_loss": fit.final_train_loss,
            "sampling_time_s": t_samples,
            "cv_time_s": fit.cv_time_s,
            "final_time_s": fit.final_time_s,
            "training_time_s": training_time,
            "torch_threads": torch.get_num_threads() if num_threads is None else num_threads,
            "torch_version": str(torch.__version__),
        },
    }
    save_model_file(out, fit.model, meta)
    png = None
    if learning_curve_png is not None:
        png = write_learning_curve(
            learning_curve_png, fit,
            title=f"{f.name}: {len(data)} samples, {len(hidden_used)}×{hidden_used[0]}")
    return TrainReport(path=out, formation=f.name, num_samples=len(data),
                       chosen_epochs=fit.chosen_epochs, training_mae_deg=fit.training_mae_deg,
                       cv_min_mean_val_mae_deg=float(fit.cv_mean_val_mae_deg.min()),
                       training_time_s=training_time, learning_curve_png=png, meta=meta)

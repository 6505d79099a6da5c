"""``slahmr train-prior``: the open motion prior, initial-state GMM and pose GMM, trained on mocap clip stores.

The motion prior is the HuMoR CVAE (:mod:`slahmr.priors.humor`) trained with HuMoR's recipe
(``configs/train_humor.cfg`` of the official code) adapted to a small data set:

* data: every transition ``x_t -> x_{t+1}`` of the training clips in the aligned frame of
  ``x_t`` (:func:`slahmr.priors.humor.transition_pairs`, exact heading numerics), windows of 10
  consecutive transitions, batches of 200 windows; an epoch cuts every clip into disjoint windows
  from a random offset;
* loss: the HuMoR terms — mean squared error of every state component (trans, trans_vel, root
  and body rotation *matrices*, root_orient_vel, joints, joints_vel; weight 1 each), contact BCE
  (0.01), contact velocity ``sigmoid(c) |v_joint|^2`` (0.01), the body model's joints of the
  predicted rotations against the true joints and against the regressed joints (HuMoR's
  ``smpl_joint_loss`` and ``smpl_joint_consistency_loss``, 1 each; the mesh-vertex loss is not
  used: skinning costs ~700x the joints on CPU), and KL(q || p) with weight 4e-4 annealed
  linearly from 0;
* schedule, as fractions of the epochs (HuMoR: 200 epochs): KL annealing over the first 25 %
  (0-50), scheduled sampling from 5 % to 10 % (10-20: the probability of a true input falls
  linearly from 1 to 0, then every step feeds on the model's own detached, re-canonicalised
  prediction), learning rate halved at 25 %, 40 % and 70 % (50, 80, 140);
* the validation loss is the same objective on the held-out clips (autoregressive once scheduled
  sampling is over), evaluated with a fixed generator; the checkpoint with the lowest
  autoregressive validation loss after scheduled sampling is kept (HuMoR's ``best_model.pth``).

The initial-state GMM (12 full-covariance components over the 138-d init features of every
training frame in its own aligned frame, HuMoR's ``train_state_prior.py``) and the pose GMM
(:func:`slahmr.priors.pose.fit_pose_gmm` on every training pose) are fitted on the same split.
"""

from __future__ import annotations

import copy
import json
import logging
import math
import os
import re
import shlex
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from .. import InputError, __version__
from .._util import progress
from ..body.kinematics import forward_kinematics
from ..body.skeleton import CONTACT_JOINTS, NUM_JOINTS, SMPL_PARENTS
from ..config import JSON_OPTION, parse_params_arg, step_params
from ..geometry import angle_between, rotmat_to_rotvec
from .data import (
    Clip,
    ClipSet,
    Transitions,
    build_transitions,
    canonical_windows,
    data_digest,
    init_state_samples,
    load_clip_sets,
    mirror_clip,
    split_clips,
)
from .gmm import fit_gmm, save_gmm
from .humor import NUM_CONTACTS, OUTPUT_DIM, OUTPUT_LAYOUT, HumorModel, apply_delta, canonical_step, save_humor, transition_pairs
from .pose import fit_pose_gmm
from .resolve import OPEN_FILES, TRAINING_RECORD
from .state import PACKED, STATE_LAYOUT, cat_states, unpack_state

log = logging.getLogger(__name__)

FILES = {**OPEN_FILES, "curve": "training_curve.png", "record": TRAINING_RECORD}
REGRESSION_TERMS = tuple(k for k, _ in STATE_LAYOUT)  # trans ... joints_vel
LOSS_TERMS = REGRESSION_TERMS + ("contacts", "contacts_vel", "body_joints", "body_consistency", "kl")
_SLICE = {k: slice(int(PACKED[f"start_{k}"]), int(PACKED[f"start_{k}"]) + n) for k, n in STATE_LAYOUT}


# ---------------------------------------------------------------------------------------------
# schedule


def schedule(epoch: int, p: Mapping[str, Any]) -> dict[str, float]:
    """KL weight factor, probability of a true input, and learning-rate factor at ``epoch`` (0-based).

    ``p`` holds ``epochs`` and the fractions ``kl_anneal`` [start, end], ``sched_sampling``
    [start, end], ``lr_milestones`` with factor ``lr_decay`` (HuMoR's epochs divided by 200).
    """
    E = p["epochs"]
    a0, a1 = (round(f * E) for f in p["kl_anneal"])
    kl = 1.0 if a1 <= a0 else min(1.0, max(0.0, (epoch - a0) / (a1 - a0)))
    s0, s1 = (round(f * E) for f in p["sched_sampling"])
    if epoch < s0:
        p_gt = 1.0
    elif epoch < s1:
        p_gt = 1.0 - (epoch - s0) / (s1 - s0)
    else:
        p_gt = 0.0
    lr = p["lr_decay"] ** sum(epoch >= round(f * E) for f in p["lr_milestones"])
    return {"kl": kl, "p_gt": p_gt, "lr": lr}


# ---------------------------------------------------------------------------------------------
# training in standardised coordinates (folded back into the plain architecture)


def delta_targets(x_prev: Tensor, x_next: Tensor) -> Tensor:
    """The decoder outputs that map ``x_prev`` exactly onto ``x_next``: (N, 339) x 2 -> (N, 216).

    Rotations as the axis-angle of ``R_next R_prev^T`` (left-multiplied residuals), everything
    else ``x_next - x_prev``; contact logits 0.
    """
    N = x_prev.shape[0]
    parts = []
    for k, n in OUTPUT_LAYOUT:
        if k == "contacts":
            parts.append(x_prev.new_zeros(N, n))
        elif k in ("root_orient", "pose_body"):
            Rp = x_prev[:, _SLICE[k]].reshape(N, -1, 3, 3)
            Rn = x_next[:, _SLICE[k]].reshape(N, -1, 3, 3)
            parts.append(rotmat_to_rotvec(Rn @ Rp.transpose(-1, -2)).reshape(N, n))
        else:
            parts.append(x_next[:, _SLICE[k]] - x_prev[:, _SLICE[k]])
    return torch.cat(parts, -1)


def _mean_std(x: Tensor, floor: float) -> tuple[Tensor, Tensor]:
    """Per-column mean and standard deviation, the latter at least ``floor`` (values that barely
    vary, e.g. the zeros of the canonical frame, are not blown up)."""
    return x.mean(0), x.std(0).clamp_min(floor)


class StandardizedHumor(HumorModel):
    """A HuMoR model whose networks see standardised inputs and produce standardised outputs.

    The same functions as :class:`~slahmr.priors.humor.HumorModel`, reparameterised: the first
    Linear of the encoder, prior and decoder receives ``(x - mean) / std`` per state value (the
    statistics of the training transitions; standard deviations of at least 0.01), and
    the decoder's last Linear produces ``(delta - mean) / std`` of the state change. Training in
    these coordinates is far better conditioned (state values range from ~0.01 m to ~1 m/s), so a
    CPU budget of a few thousand steps gets where the plain parameterisation needs tens of
    thousands; :meth:`fold` turns it into a plain :class:`HumorModel` with the statistics folded
    into those Linear layers (the same function to rounding; no normalisation at inference).
    """

    def __init__(self, stats: Mapping[str, Tensor], **arch: Any):
        super().__init__(**arch)
        for k in ("prev_mean", "prev_std", "next_mean", "next_std", "delta_mean", "delta_std"):
            self.register_buffer(k, stats[k].float().clone())

    @classmethod
    def from_transitions(cls, data: Transitions, **arch: Any) -> StandardizedHumor:
        # inputs: at most x100 (folding multiplies first-layer weights by 1/std: float32 rounding)
        pm, ps = _mean_std(data.prev, 0.01)
        nm, ns = _mean_std(data.next, 0.01)
        dm, ds = _mean_std(delta_targets(data.prev.double(), data.next.double()).float(), 1e-4)
        c = slice(OUTPUT_DIM - NUM_CONTACTS, OUTPUT_DIM)
        dm[c], ds[c] = 0.0, 1.0
        return cls({"prev_mean": pm, "prev_std": ps, "next_mean": nm, "next_std": ns, "delta_mean": dm, "delta_std": ds}, **arch)

    def _std(self, x: Tensor, which: str) -> Tensor:
        return (x - getattr(self, f"{which}_mean")) / getattr(self, f"{which}_std")

    def posterior(self, x_prev: Tensor, x_t: Tensor) -> tuple[Tensor, Tensor]:
        return self._gaussian(self.encoder(torch.cat([self._std(x_prev, "prev"), self._std(x_t, "next")], -1)))

    def prior(self, x_prev: Tensor) -> tuple[Tensor, Tensor]:
        return self._gaussian(self.prior_net(self._std(x_prev, "prev")))

    def decode_packed(self, x_prev: Tensor, z: Tensor) -> tuple[Tensor, Tensor]:
        out = self.decoder(torch.cat([self._std(x_prev, "prev"), z], -1), skip=z)
        return apply_delta(x_prev, out * self.delta_std + self.delta_mean)

    def fold(self) -> HumorModel:
        """The plain model computing the same functions (statistics folded into the first/last Linears), same dtype."""
        state = {k: v.detach().clone() for k, v in self.state_dict().items() if not k.endswith(("_mean", "_std"))}
        dt = state["encoder.net.0.weight"].dtype
        f64 = lambda v: v.detach().double()  # noqa: E731  (folded in double, stored in the model's dtype)
        L = self.latent_size
        ones, zeros = torch.ones(L, dtype=torch.float64), torch.zeros(L, dtype=torch.float64)
        pm, ps, nm, ns = f64(self.prev_mean), f64(self.prev_std), f64(self.next_mean), f64(self.next_std)
        folds = {
            "encoder.net.0": (torch.cat([pm, nm]), torch.cat([ps, ns])),
            "prior_net.net.0": (pm, ps),
            "decoder.net.0": (torch.cat([pm, zeros]), torch.cat([ps, ones])),
        }
        for name, (m, sd) in folds.items():
            W, b = f64(state[f"{name}.weight"]), f64(state[f"{name}.bias"])
            Wf = W / sd
            state[f"{name}.weight"], state[f"{name}.bias"] = Wf.to(dt), (b - Wf @ m).to(dt)
        last = f"decoder.net.{len(self.decoder.net) - 1}"
        W, b = f64(state[f"{last}.weight"]), f64(state[f"{last}.bias"])
        dm, ds = f64(self.delta_mean), f64(self.delta_std)
        state[f"{last}.weight"], state[f"{last}.bias"] = (W * ds[:, None]).to(dt), (b * ds + dm).to(dt)
        plain = HumorModel(**self.arch).to(dt)
        plain.load_state_dict(state)
        return plain.train(self.training)


# ---------------------------------------------------------------------------------------------
# loss


def body_joints(x: Tensor, rest: Tensor) -> Tensor:
    """Joints of the body model posed by the rotations of packed states: (N, 339), rest (N, 22, 3) -> (N, 22, 3).

    Forward kinematics of the rest joints with the root and body rotation matrices, plus trans:
    the body models' joints fast path (``BodyModel.joints``), without axis-angle conversions.
    """
    N = x.shape[0]
    R = torch.cat([x[:, _SLICE["root_orient"]].reshape(N, 1, 3, 3), x[:, _SLICE["pose_body"]].reshape(N, NUM_JOINTS - 1, 3, 3)], 1)
    return forward_kinematics(R, rest, SMPL_PARENTS)[1] + x[:, None, _SLICE["trans"]]


def kl_normal(qm: Tensor, qv: Tensor, pm: Tensor, pv: Tensor) -> Tensor:
    """KL(N(qm, qv) || N(pm, pv)) summed over the last dimension. (..., L) -> (...)."""
    return 0.5 * (torch.log(pv) - torch.log(qv) + (qv + (qm - pm) ** 2) / pv - 1).sum(-1)


def transition_loss(
    model: HumorModel,
    x_prev: Tensor,
    x_next: Tensor,
    contacts: Tensor,
    rest: Tensor,
    weights: Mapping[str, float],
    kl_factor: float,
    generator: torch.Generator | None,
) -> tuple[Tensor, dict[str, Tensor], Tensor]:
    """HuMoR's training loss of single transitions, z sampled from the posterior.

    Args:
        x_prev, x_next (N, 339): packed states, both in the aligned frame of the true ``x_prev``
            (``x_prev`` may be the model's own canonical prediction during scheduled sampling);
        contacts (N, 9) labels of ``x_next``; rest (N, 22, 3) rest joints;
        weights: per :data:`LOSS_TERMS`; kl_factor: annealing factor of the KL weight;
        generator: for the reparameterisation noise (``None`` draws from torch's global one).
    Returns:
        ``(loss, terms (detached means), prediction (N, 339))``.
    """
    qm, qv = model.posterior(x_prev, x_next)
    pm, pv = model.prior(x_prev)
    z = qm + torch.sqrt(qv) * torch.randn(qm.shape, generator=generator, dtype=qm.dtype)
    y, logits = model.decode_packed(x_prev, z)
    t: dict[str, Tensor] = {k: ((y[:, s] - x_next[:, s]) ** 2).mean() for k, s in _SLICE.items()}
    t["contacts"] = F.binary_cross_entropy_with_logits(logits, contacts)
    vel = y[:, _SLICE["joints_vel"]].reshape(-1, NUM_JOINTS, 3)[:, list(CONTACT_JOINTS)]
    t["contacts_vel"] = (torch.sigmoid(logits) * (vel * vel).sum(-1)).mean()
    if weights["body_joints"] > 0 or weights["body_consistency"] > 0:
        bj = body_joints(y, rest)
        t["body_joints"] = ((bj - x_next[:, _SLICE["joints"]].reshape(bj.shape)) ** 2).mean()
        t["body_consistency"] = ((bj - y[:, _SLICE["joints"]].reshape(bj.shape)) ** 2).mean()
    t["kl"] = kl_normal(qm, qv, pm, pv).mean()
    loss = sum(weights[k] * (kl_factor if k == "kl" else 1.0) * v for k, v in t.items())
    return loss, {k: v.detach() for k, v in t.items()}, y


def window_loss(
    model: HumorModel,
    data: Transitions,
    idx: Tensor,
    p_gt: float,
    weights: Mapping[str, float],
    kl_factor: float,
    generator: torch.Generator | None,
) -> tuple[Tensor, dict[str, Tensor]]:
    """Loss of windows of consecutive transitions with scheduled sampling.

    Args:
        idx (B, W): rows of ``data``, consecutive within each window.
        p_gt: probability that a step's input is the true state (1: all transitions in one
            batched call; < 1: the W steps in sequence, each input either the true state or the
            model's previous prediction, detached and re-expressed in its own aligned frame —
            HuMoR's ``detach_sched_samp``; the coin is drawn per window and step). The target is
            always the true next state in the true previous state's frame.
    Returns:
        ``(loss, terms)`` averaged over all B x W transitions.
    """
    B, W = idx.shape
    xp, xn, cn, rest = data.prev[idx], data.next[idx], data.contacts[idx], data.rest[idx]
    if p_gt >= 1.0:
        flat = lambda v: v.reshape(B * W, *v.shape[2:])  # noqa: E731
        loss, terms, _ = transition_loss(model, flat(xp), flat(xn), flat(cn), flat(rest), weights, kl_factor, generator)
        return loss, terms
    j0 = _SLICE["joints"].start
    t2j = -xp[:, 0, j0 : j0 + 2]
    inp = xp[:, 0]
    total: Tensor = xp.new_zeros(())
    acc: dict[str, Tensor] = {}
    for t in range(W):
        loss, terms, y = transition_loss(model, inp, xn[:, t], cn[:, t], rest[:, t], weights, kl_factor, generator)
        total = total + loss / W
        for k, v in terms.items():
            acc[k] = acc.get(k, 0.0) + v / W
        if t + 1 < W:
            own = canonical_step(y.detach(), t2j, model.exact_heading)[0]
            if p_gt > 0.0:
                use_gt = torch.rand(B, generator=generator) < p_gt
                inp = torch.where(use_gt[:, None], xp[:, t + 1], own)
            else:
                inp = own
    return total, acc


def balanced_weights(data: Transitions, weights: Mapping[str, float], reference: str = "joints_vel") -> dict[str, float]:
    """Loss weights with every regression term measured in units of its typical change per frame.

    Each state term's weight is multiplied by ``msd(reference) / msd(term)``, ``msd`` the mean
    squared one-frame change of the term in the training transitions (``x_next - x_prev``); the
    body-model joint terms take the factor of ``joints``. With HuMoR's unit weights the joint
    and root *velocities* (m/s, rad/s) dominate the loss by two orders of magnitude, and a short
    training never gets the positions right; balanced, an error of one typical per-frame change
    costs the same in every term. Contacts and KL keep their weights.
    """
    msd = {k: float(((data.next[:, s] - data.prev[:, s]) ** 2).mean()) for k, s in _SLICE.items()}
    f = {k: msd[reference] / max(v, 1e-12) for k, v in msd.items()}
    f["body_joints"] = f["body_consistency"] = f["joints"]
    return {k: w * f.get(k, 1.0) for k, w in weights.items()}


def dataset_loss(model: HumorModel, data: Transitions, p: Mapping[str, Any], p_gt: float, seed: int) -> dict[str, float]:
    """The objective over all windows of ``data`` (full KL weight), with a fixed generator: comparable across epochs."""
    gen = torch.Generator().manual_seed(seed)
    starts = data.windows(p["window"])
    if len(starts) == 0:
        raise InputError(f"no clip of the validation split has {p['window'] + 1} frames")
    sums, n = {}, 0
    with torch.no_grad():
        for b in range(0, len(starts), p["batch_size"]):
            idx = torch.as_tensor(starts[b : b + p["batch_size"]])[:, None] + torch.arange(p["window"])
            loss, terms = window_loss(model, data, idx, p_gt, p["loss_weights"], 1.0, gen)
            n += _accumulate(sums, loss, terms, len(idx))
    return {k: v / n for k, v in sums.items()}


def _accumulate(sums: dict[str, float], loss: Tensor, terms: Mapping[str, Tensor], m: int) -> int:
    """Add a batch's loss and terms, weighted by its ``m`` windows, to running sums; returns ``m``."""
    for k, v in {"loss": loss, **terms}.items():
        sums[k] = sums.get(k, 0.0) + float(v.detach()) * m
    return m


# ---------------------------------------------------------------------------------------------
# training


def train_motion_prior(
    train: Transitions,
    val: Transitions,
    p: Mapping[str, Any],
    seed: int = 0,
    on_epoch: Callable[[dict[str, Any]], None] | None = None,
) -> tuple[HumorModel, list[dict[str, Any]], dict[str, Any]]:
    """Train the HuMoR CVAE (recipe in the module docstring).

    Args:
        train, val: :class:`~slahmr.priors.data.Transitions` of the two splits.
        p: the ``steps.train_prior`` parameters (``epochs``, ``batch_size``, ``window``, ``lr``,
            ``optimizer``, schedule fractions, ``loss_weights``, ``width`` ...).
        seed: seeds the initial weights, the windows, the noise and the coins.
        on_epoch: called with each epoch's record (e.g. to log it).
    Returns:
        ``(model (eval mode), history (one record per epoch), selection {"epoch", "val_loss"})``.
    """
    torch.manual_seed(seed)
    arch = {"latent_size": p["latent_size"], "width": p["width"], "depth": p["depth"], "decoder_depth": p["decoder_depth"], "exact_heading": True}
    model = StandardizedHumor.from_transitions(train, **arch) if p["standardize"] else HumorModel(**arch)
    gen = torch.Generator().manual_seed(seed)
    rng = np.random.default_rng(seed)
    if p["balance_terms"]:
        p = {**p, "loss_weights": balanced_weights(train, p["loss_weights"])}
        log.info("balanced loss weights: %s", {k: round(v, 3) for k, v in p["loss_weights"].items()})
    opt_cls = {"adam": torch.optim.Adam, "adamax": torch.optim.Adamax}[p["optimizer"]]
    opt = opt_cls(model.parameters(), lr=p["lr"])
    W, B = p["window"], p["batch_size"]
    if len(train.windows(W)) == 0:
        raise InputError(f"no training clip has {W + 1} frames (window of {W} transitions)")
    ss_end = round(p["sched_sampling"][1] * p["epochs"])
    history: list[dict[str, Any]] = []
    best: dict[str, Any] = {"epoch": None, "val_loss": math.inf, "state": None}
    t_start = time.perf_counter()
    for epoch in progress(range(p["epochs"]), "train-prior", total=p["epochs"], unit="epoch"):
        sch = schedule(epoch, p)
        for g in opt.param_groups:
            g["lr"] = p["lr"] * sch["lr"]
        model.train()
        starts = train.windows(W, rng)
        starts = starts[rng.permutation(len(starts))]
        sums, n = {}, 0
        for b in range(0, len(starts), B):
            idx = torch.as_tensor(starts[b : b + B])[:, None] + torch.arange(W)
            loss, terms = window_loss(model, train, idx, sch["p_gt"], p["loss_weights"], sch["kl"], gen)
            if not torch.isfinite(loss):
                raise FloatingPointError(f"train-prior: non-finite loss at epoch {epoch} ({ {k: float(v) for k, v in terms.items()} })")
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            n += _accumulate(sums, loss, terms, len(idx))
        rec: dict[str, Any] = {"epoch": epoch, **sch, "lr": p["lr"] * sch["lr"], "batches": math.ceil(n / B), "train": {k: v / n for k, v in sums.items()}}
        if (epoch + 1) % p["val_every"] == 0 or epoch + 1 == p["epochs"]:
            model.eval()
            rec["val_tf"] = dataset_loss(model, val, p, 1.0, seed + 1)
            rec["val_ar"] = dataset_loss(model, val, p, 0.0, seed + 1)
            if epoch + 1 >= ss_end and rec["val_ar"]["loss"] < best["val_loss"]:
                best = {"epoch": epoch, "val_loss": rec["val_ar"]["loss"], "state": copy.deepcopy(model.state_dict())}
        rec["seconds"] = time.perf_counter() - t_start
        history.append(rec)
        if on_epoch is not None:
            on_epoch(rec)
    if p["select"] == "best" and best["state"] is not None:
        model.load_state_dict(best["state"])
        chosen = {"rule": "lowest autoregressive validation loss after scheduled sampling", "epoch": best["epoch"], "val_loss": best["val_loss"]}
    else:
        chosen = {"rule": "last epoch", "epoch": p["epochs"] - 1, "val_loss": history[-1].get("val_ar", {}).get("loss")}
    if isinstance(model, StandardizedHumor):
        model = model.fold()
    chosen["loss_weights"] = dict(p["loss_weights"])
    return model.eval(), history, chosen


# ---------------------------------------------------------------------------------------------
# evaluation


def evaluate_motion_prior(model: HumorModel, clips: Sequence[Clip], horizons: Sequence[int] = (10, 30), stride: int = 10) -> dict[str, float]:
    """Accuracy of a motion prior on (held-out) clips, in mm and degrees.

    * ``one_step_*``: every transition decoded with the posterior mean (the reconstruction that
      initialises stage 3): mean joint error of the regressed joints, trans error, root and
      mean body-joint rotation errors, contact accuracy;
    * ``rollout_post_<h>_mm``: from windows every ``stride`` frames, the autoregressive rollout
      with the posterior-mean latents of the true motion; mean joint error at step ``h``
      (joints in the frame of the window's first state);
    * ``rollout_prior_<h>_mm``: the same with prior-mean latents (a deterministic forecast);
    * ``const_vel_<h>_mm``: the reference of extrapolating the first state's joint velocities.
    """
    H = max(horizons)
    out: dict[str, float] = {}
    with torch.no_grad():
        sums: dict[str, float] = {}
        n = 0
        for c in clips:
            xp, xn = transition_pairs(c.states.map(lambda v, _: v[None].float()), model.exact_heading)
            xp, xn = xp[0], xn[0]
            qm, _ = model.posterior(xp, xn)
            y, logits = model.decode_packed(xp, qm)
            P, T = unpack_state(y), unpack_state(xn)
            m = len(xp)
            sums["joints_mm"] = sums.get("joints_mm", 0.0) + 1000 * float((P.joints - T.joints).norm(dim=-1).mean()) * m
            sums["trans_mm"] = sums.get("trans_mm", 0.0) + 1000 * float((P.trans - T.trans).norm(dim=-1).mean()) * m
            sums["root_orient_deg"] = sums.get("root_orient_deg", 0.0) + math.degrees(float(angle_between(P.root_orient, T.root_orient).mean())) * m
            sums["pose_body_deg"] = sums.get("pose_body_deg", 0.0) + math.degrees(float(angle_between(P.pose_body, T.pose_body).mean())) * m
            acc = ((logits > 0) == (c.contacts[1:] > 0.5)).float().mean()
            sums["contacts_acc"] = sums.get("contacts_acc", 0.0) + float(acc) * m
            n += m
        out.update({f"one_step_{k}": v / n for k, v in sums.items()})
        wins = [canonical_windows(c, H, stride, model.exact_heading)[0] for c in clips]
        wins = [w for w in wins if w.batch_shape[0] > 0]
        if not wins:
            raise InputError(f"no validation clip has {H + 1} frames for the rollout errors")
        seq = cat_states([w.map(lambda v, _: v.float()) for w in wins], 0)  # (M, H + 1)
        x0 = seq.index(slice(None), 0)
        gt = seq.joints[:, 1:]
        post = model.roll_out(x0, model.infer(seq).post_mean).states.joints
        prior = model.roll_out_prior(x0, H)[0].states.joints
        steps = torch.arange(1, H + 1, dtype=gt.dtype)[None, :, None, None] / 30.0
        const = x0.joints[:, None] + steps * x0.joints_vel[:, None]
        err = lambda a: 1000 * (a - gt).norm(dim=-1).mean((0, 2))  # noqa: E731  (H,) per step
        for name, pred in (("rollout_post", post), ("rollout_prior", prior), ("const_vel", const)):
            e = err(pred)
            for h in horizons:
                out[f"{name}_{h}_mm"] = float(e[h - 1])
        out["rollout_windows"] = int(seq.batch_shape[0])
    return out


# ---------------------------------------------------------------------------------------------
# the GMMs


def fit_init_prior(train: Sequence[Clip], val: Sequence[Clip], p: Mapping[str, Any], seed: int) -> tuple[Any, dict[str, Any]]:
    """The initial-state GMM on every training frame (canonical), and its mean log-likelihood on both splits."""
    Xt, Xv = init_state_samples(train), init_state_samples(val)
    gmm, info = fit_gmm(Xt, p["init_gmm_components"], reg_covar=p["init_gmm_reg_covar"], seed=seed)
    with torch.no_grad():
        ll_t = float(gmm.log_prob(torch.as_tensor(Xt)).mean())
        ll_v = float(gmm.log_prob(torch.as_tensor(Xv)).mean())
    return gmm, {**info, "samples": int(len(Xt)), "train_mean_log_likelihood": ll_t, "val_mean_log_likelihood": ll_v}


def energy_stats(prior, poses: np.ndarray) -> dict[str, float]:
    """Distribution of a pose prior's energy over poses (N, 21, 3): mean and percentiles."""
    with torch.no_grad():
        e = prior.pose_energy(torch.as_tensor(poses, dtype=torch.float64)).numpy()
    q = np.percentile(e, [5, 25, 50, 75, 95, 99])
    return {"mean": float(e.mean()), **{f"p{k}": float(v) for k, v in zip((5, 25, 50, 75, 95, 99), q)}, "n": int(len(e))}


def fit_pose_prior(train: Sequence[Clip], val: Sequence[Clip], p: Mapping[str, Any], seed: int, meta: Mapping[str, Any]):
    """The stage-2 pose GMM on every training pose; energy statistics on both splits."""
    Pt = np.concatenate([c.pose_body for c in train])
    Pv = np.concatenate([c.pose_body for c in val])
    prior = fit_pose_gmm(Pt, n_components=p["pose_gmm_components"], reg_covar=p["pose_gmm_reg_covar"], seed=seed, meta=meta)
    return prior, {"train_energy": energy_stats(prior, Pt), "val_energy": energy_stats(prior, Pv)}


# ---------------------------------------------------------------------------------------------
# the whole command


def licence_record(clip_set: ClipSet, clips: Sequence[Clip]) -> dict[str, Any]:
    """Licence fields of files derived from ``clips``: every source set's terms, and whether any is non-commercial."""
    used = sorted({c.source_set for c in clips})
    sets = {k: clip_set.licences[k] for k in used}
    return {
        "licence": "; ".join(f"{k}: {v['licence']}" for k, v in sets.items()),
        "non_commercial": any(re.search(r"BY-NC|NonCommercial|non-commercial", v["licence"], re.IGNORECASE) for v in sets.values()),
        "attribution": "\n".join(v["attribution"] for v in sets.values() if v["attribution"]),
        "source_sets": {k: {"licence": v["licence"], "clips": sum(c.source_set == k for c in clips)} for k, v in sets.items()},
    }


def train_priors(
    stores: Sequence[str | Path],
    out_dir: str | Path,
    params: Mapping[str, Any],
    seed: int = 0,
    command: str | None = None,
    on_epoch: Callable[[dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Train and write the three open priors, the training curve and the training record.

    Args:
        stores: clip stores (``slahmr mocap import``); params: validated ``steps.train_prior``;
        seed: for every random choice; command: the command line recorded in the metadata.
    Returns:
        the training record (also written to ``training.json``): metadata, metrics, history.
    """
    out = Path(out_dir)
    t0 = time.perf_counter()
    load0 = os.getloadavg()
    cs = load_clip_sets(stores, min_frames=2)
    train_names, val_names = split_clips(cs.names(), params["validation"])
    by_name = {c.name: c for c in cs.clips}
    train, val = [by_name[n] for n in train_names], [by_name[n] for n in val_names]
    if params.get("mirror"):
        train = train + [mirror_clip(c, cs.fps) for c in train]
    log.info("train-prior: %d training clips (%d frames), %d validation clips (%d frames)", len(train), sum(c.frames for c in train), len(val), sum(c.frames for c in val))
    lic = licence_record(cs, cs.clips)
    common = {
        "skeleton": cs.body_model,
        "body_backends": [cs.body_model],
        "body": cs.body,
        "fps": cs.fps,
        **lic,
        "source": "slahmr train-prior on retargeted motion capture (" + ", ".join(lic["source_sets"]) + ")",
        "training_command": command,
        "seed": seed,
        "data_digest": data_digest(cs.clips),
        "stores": cs.stores,
        "split": {"rule": list(params["validation"]), "train": train_names, "validation": val_names,
                  "train_frames": sum(c.frames for c in train), "validation_frames": sum(c.frames for c in val),
                  "mirrored_training_clips": bool(params.get("mirror"))},
        "slahmr_version": __version__,
    }  # fmt: skip
    tr = build_transitions(train, exact_heading=True)
    va = build_transitions(val, exact_heading=True)
    model, history, chosen = train_motion_prior(tr, va, params, seed, on_epoch)
    t_motion = time.perf_counter() - t0
    metrics = evaluate_motion_prior(model, val)
    motion_meta = {**common, "recipe": _recipe(params), "selected": chosen, "validation_metrics": metrics, "train_seconds": round(t_motion, 1)}
    save_humor(out / FILES["motion"], model, motion_meta)
    gmm, init_info = fit_init_prior(train, val, params, seed)
    save_gmm(out / FILES["init_gmm"], gmm, {**common, "format": "slahmr-init-gmm", "feature": "joints 66, joints_vel 66, trans_vel 3, root_orient_vel 3 in the aligned frame", "fit": init_info})
    pose_prior, pose_info = fit_pose_prior(train, val, params, seed, meta={})
    pose_prior.save(out / FILES["pose"], {**common, **pose_info})
    record = {
        **common,
        "files": {k: FILES[k] for k in ("motion", "init_gmm", "pose")},
        "architecture": model.arch,
        "parameters": int(sum(p.numel() for p in model.parameters())),
        "params": dict(params),
        "selected": chosen,
        "validation_metrics": metrics,
        "init_gmm": init_info,
        "pose_gmm": pose_info,
        "seconds": {"motion_prior": round(t_motion, 1), "total": round(time.perf_counter() - t0, 1)},
        "load_average": {"start": [round(x, 2) for x in load0], "end": [round(x, 2) for x in os.getloadavg()]},
        "torch_threads": torch.get_num_threads(),
        "history": history,
    }
    plot_training_curve(history, out / FILES["curve"], title=f"HuMoR width {model.width}, depth {model.depth}/{model.decoder_depth}, seed {seed}")
    _write_json(out / FILES["record"], record)
    return record


def _recipe(p: Mapping[str, Any]) -> dict[str, Any]:
    keys = ("epochs", "mirror", "batch_size", "window", "lr", "optimizer", "lr_milestones", "lr_decay", "kl_anneal", "sched_sampling", "loss_weights", "balance_terms", "select", "standardize")
    return {k: p[k] for k in keys}


def _write_json(path: Path, obj: Any) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(obj, indent=1, sort_keys=True, default=_jsonable) + "\n")
    tmp.replace(path)
    return path


def _jsonable(o: Any) -> Any:
    if hasattr(o, "tolist"):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def plot_training_curve(history: Sequence[Mapping[str, Any]], path: str | Path, title: str = "") -> Path:
    """PNG of the training and validation losses per epoch (log scale) and the phases of the schedule."""
    import matplotlib  # lazy: matplotlib (Agg) only when the curve is drawn

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # lazy: matplotlib (Agg) only when the curve is drawn

    ep = [h["epoch"] + 1 for h in history]
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    ax[0].plot(ep, [h["train"]["loss"] for h in history], label="train (current schedule)")
    ve = [h for h in history if "val_tf" in h]
    ax[0].plot([h["epoch"] + 1 for h in ve], [h["val_tf"]["loss"] for h in ve], label="validation, teacher forcing")
    ax[0].plot([h["epoch"] + 1 for h in ve], [h["val_ar"]["loss"] for h in ve], label="validation, autoregressive")
    ax[0].set_yscale("log")
    ax[0].set_xlabel("epoch")
    ax[0].set_ylabel("loss")
    ss = [h["epoch"] + 1 for h in history if 0.0 < h["p_gt"] < 1.0]
    for a in ax:
        if ss:
            a.axvspan(min(ss) - 0.5, max(ss) + 0.5, color="0.9", label="scheduled sampling")
    ax[0].legend(fontsize=8)
    for k, lab in (("joints", "joints"), ("joints_vel", "joint velocities"), ("kl", "KL")):
        ax[1].plot([h["epoch"] + 1 for h in ve], [h["val_ar"][k] for h in ve], label=f"validation AR: {lab}")
    ax[1].set_yscale("log")
    ax[1].set_xlabel("epoch")
    ax[1].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=90)
    plt.close(fig)
    tmp.replace(path)
    return path


# ---------------------------------------------------------------------------------------------
# CLI


def add_arguments(p) -> None:
    p.add_argument("stores", nargs="+", metavar="stores... out",
                   help="clip stores written by `slahmr mocap import` (.h5), then the output folder "
                        "(motion_prior.pt, init_state_gmm.npz, pose_gmm.npz, training_curve.png, training.json)")
    p.add_argument("--out", help="the output folder given as an option instead (the spelling the shipped priors' training_command records)")
    p.add_argument("--params", help=f"steps.train_prior parameters: {JSON_OPTION}")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--threads", type=int, default=1, help="torch threads (1 is fastest on 2 cores, docs/benchmarks.md)")


def run(args) -> int:
    if args.out is None:  # the last positional is the output folder (not a positional of its own: the older --out spelling still works)
        if len(args.stores) < 2:
            raise InputError("slahmr train-prior: expected one or more clip stores, then the output folder")
        args.stores, args.out = args.stores[:-1], args.stores[-1]
    torch.set_num_threads(max(1, args.threads))
    params = step_params("train_prior", parse_params_arg(args.params))
    words = [*args.stores, args.out] + (["--params", args.params] if args.params else []) + ["--seed", str(args.seed), "--threads", str(args.threads)]
    command = "slahmr train-prior " + " ".join(shlex.quote(str(w)) for w in words)

    def report(rec: dict[str, Any]) -> None:
        v = f" val_tf={rec['val_tf']['loss']:.4g} val_ar={rec['val_ar']['loss']:.4g}" if "val_tf" in rec else ""
        log.info("epoch %d: p_gt=%.2f kl=%.2f loss=%.4g%s (%.0f s)", rec["epoch"] + 1, rec["p_gt"], rec["kl"], rec["train"]["loss"], v, rec["seconds"])

    rec = train_priors(args.stores, args.out, params, seed=args.seed, command=command, on_epoch=report)
    m = rec["validation_metrics"]
    print(
        f"wrote {args.out}: epochs={params['epochs']} selected_epoch={rec['selected']['epoch'] + 1} seconds={rec['seconds']['total']} "
        f"one_step_joints_mm={m['one_step_joints_mm']:.1f} rollout_post_30_mm={m['rollout_post_30_mm']:.1f} "
        f"rollout_prior_30_mm={m['rollout_prior_30_mm']:.1f} init_gmm_val_ll={rec['init_gmm']['val_mean_log_likelihood']:.1f} "
        f"pose_energy_val_median={rec['pose_gmm']['val_energy']['p50']:.1f}"
    )
    return 0

"""Speed of the priors on CPU: HuMoR rollout forward+backward (stage 3's inner loop), latent inference,
initial-state GMM, VPoser and pose GMM.

    PYTHONPATH=$PWD/src python bench/priors.py [--people 4] [--frames 100] [--widths 1024,512,256] [--repeats 3]

Prints ``name=value`` lines (seconds; best of ``--repeats``). Weights are random (speed does not
depend on them); nothing is downloaded.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from slahmr.geometry import rotvec_to_rotmat
from slahmr.priors.gmm import GaussianMixture
from slahmr.priors.humor import HumorModel, motion_prior_nll, roll_out_reference
from slahmr.priors.pose import VPoserPrior, fit_pose_gmm
from slahmr.priors.state import MotionState, canonicalize, cat_states, init_state_features
from slahmr.priors.vposer import VPoserV1


def best(fn, repeats):
    return best_of({"f": fn}, repeats)["f"]


def best_of(fns: dict, repeats: int) -> dict:
    """Best time of each function, the calls interleaved (this shared VM's speed drifts by 2x)."""
    for fn in fns.values():
        fn()  # warm-up
    times = {k: [] for k in fns}
    for _ in range(repeats):
        for k, fn in fns.items():
            t = time.perf_counter()
            fn()
            times[k].append(time.perf_counter() - t)
    return {k: min(v) for k, v in times.items()}


def first_state(B, gen):
    trans = torch.randn(B, 3, generator=gen) * 0.1 + torch.tensor([0.0, 0.0, 0.9])
    s = MotionState(
        trans=trans,
        trans_vel=torch.randn(B, 3, generator=gen) * 0.1,
        root_orient=rotvec_to_rotmat(torch.randn(B, 3, generator=gen)),
        root_orient_vel=torch.randn(B, 3, generator=gen) * 0.1,
        pose_body=rotvec_to_rotmat(0.2 * torch.randn(B, 21, 3, generator=gen)),
        joints=trans[:, None] + 0.3 * torch.randn(B, 22, 3, generator=gen),
        joints_vel=0.1 * torch.randn(B, 22, 3, generator=gen),
    )
    return canonicalize(s)[0]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--people", type=int, default=4)
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--widths", default="1024,512,256")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's choice)")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    gen = torch.Generator().manual_seed(0)
    B, T = args.people, args.frames
    print(f"threads={torch.get_num_threads()}")
    print(f"people={B}")
    print(f"frames={T}")
    x0 = first_state(B, gen)
    base = None
    for width in [int(w) for w in args.widths.split(",")]:
        model = HumorModel(width=width).eval()
        for p in model.parameters():
            p.requires_grad_(False)
        # small random weights keep a 100-step rollout finite
        with torch.no_grad():
            for p in model.parameters():
                if p.dim() == 2:
                    p.mul_(0.3)
        z = (0.1 * torch.randn(B, T - 1, 48, generator=gen)).requires_grad_(True)
        x = x0.map(lambda v, _: v.clone().requires_grad_(True))

        def fwd(model=model, x=x, z=z):
            with torch.no_grad():
                model.roll_out(x, z)

        def fwd_bwd(rollout=model.roll_out, x=x, z=z):
            r = rollout(x, z)
            loss = motion_prior_nll(z, r.prior_mean, r.prior_var).sum() + r.states.joints.square().sum() + r.contact_logits.sum()
            loss.backward()

        with torch.no_grad():
            seq = cat_states([x0.index(slice(None), None), model.roll_out(x0, z.detach()).states], 1)

        def infer(model=model, seq=seq):
            with torch.no_grad():
                model.infer(seq)

        t = best_of({"fast": fwd_bwd, "ref": lambda model=model: fwd_bwd(lambda a, b: roll_out_reference(model, a, b))}, args.repeats)
        t_fb, t_ref = t["fast"], t["ref"]
        base = base or t_fb
        n = sum(p.numel() for p in model.parameters())
        print(f"humor_w{width}_params={n}")
        print(f"humor_w{width}_rollout_forward_s={best(fwd, args.repeats):.4f}")
        print(f"humor_w{width}_rollout_fwd_bwd_s={t_fb:.4f}")
        print(f"humor_w{width}_reference_rollout_fwd_bwd_s={t_ref:.4f}")
        print(f"humor_w{width}_speedup_vs_reference={t_ref / t_fb:.2f}")
        print(f"humor_w{width}_speedup_vs_first_width={base / t_fb:.2f}")
        print(f"humor_w{width}_infer_s={best(infer, args.repeats):.4f}")

    rng = np.random.default_rng(0)
    A = rng.normal(size=(12, 138, 138)) / np.sqrt(138)
    gmm = GaussianMixture(np.full(12, 1 / 12), rng.normal(size=(12, 138)), A @ A.transpose(0, 2, 1) + 0.1 * np.eye(138))
    feats = init_state_features(x0).clone().requires_grad_(True)
    print(f"init_gmm_nll_fwd_bwd_s={best(lambda: gmm.neg_log_prob(feats).sum().backward(), args.repeats):.5f}")

    poses = torch.randn(B * T, 21, 3, generator=gen) * 0.3
    vp = VPoserPrior(VPoserV1().eval())
    for p in vp.parameters():
        p.requires_grad_(False)
    zp = vp.encode(poses).detach().requires_grad_(True)
    print(f"vposer_decode_energy_fwd_bwd_{B * T}_s={best(lambda: (vp.decode(zp).sum() + vp.energy(zp).sum()).backward(), args.repeats):.5f}")
    print(f"vposer_reencode_{B * T}_s={best(lambda: vp.pose_energy(poses).sum(), args.repeats):.5f}")
    pg = fit_pose_gmm(rng.normal(size=(2000, 21, 3)) * 0.3, n_components=8, max_iter=20)
    u = pg.encode(poses).detach().requires_grad_(True)
    print(f"pose_gmm8_decode_energy_fwd_bwd_{B * T}_s={best(lambda: (pg.decode(u).sum() + pg.energy(u).sum()).backward(), args.repeats):.5f}")


if __name__ == "__main__":
    main()

"""Skills: PINN vs data-only network vs physics-only, side by side, measured in one run.

For each learned skill: validation error (relative L2 on held-out fine-simulator rollouts) at 5..250 training
rollouts (the data-efficiency curve, also saved as a PNG), error just outside the training range, inference
throughput next to one fine-simulator rollout, and, for skills with latent parameters, how well and how fast the
latent is recovered from one observed rollout.

    python benchmarks/skills.py [--sizes 5 10 25 50 100 250] [--png benchmarks/skills.png]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import torch

from phyplan.core import get_registry
from phyplan.pinn import NetworkSkill, relative_l2, train_skill, validation_data
from phyplan.pinn.train import sample_inputs


def throughput(skill: NetworkSkill) -> tuple[float, float]:
    """Median seconds of one batch-1 query, and queries per second at batch 10 000."""
    gen = torch.Generator().manual_seed(0)
    one, big = sample_inputs(skill, 1, gen), sample_inputs(skill, 10_000, gen)
    with torch.inference_mode():
        for _ in range(20):
            skill.forward(one)
        single = []
        for _ in range(300):
            t0 = time.perf_counter()
            skill.forward(one)
            single.append(time.perf_counter() - t0)
        batched = []
        for _ in range(20):
            t0 = time.perf_counter()
            skill.forward(big)
            batched.append(time.perf_counter() - t0)
    return statistics.median(single), 10_000 / statistics.median(batched)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[5, 10, 25, 50, 100, 250])
    ap.add_argument("--skill", action="append", help="only these skills")
    ap.add_argument("--png", default="benchmarks/skills.png")
    args = ap.parse_args()
    reg = get_registry()
    classes = [
        c
        for c in (reg.load("skill", i) for i in (args.skill or reg.ids("skill")))
        if isinstance(c, type) and issubclass(c, NetworkSkill)
    ]

    curves: dict[str, dict[str, list[float]]] = {}
    rows = []
    print(f"relative L2 on held-out rollouts, by training rollouts ({' '.join(map(str, args.sizes))})")
    for cls in classes:
        validation, extrapolation = validation_data(cls)
        t0 = time.perf_counter()
        data = cls.generate(max(args.sizes), 0)
        sim_ms = (time.perf_counter() - t0) / max(args.sizes) * 1e3
        curves[cls.id] = {}
        for variant in cls.variants:
            errs, extra, secs = [], float("nan"), 0.0
            for n in args.sizes if variant != "physics" else args.sizes[-1:]:
                skill = train_skill(cls, variant, data=data.first(n))
                errs.append(relative_l2(skill, validation))
                secs += skill.training["seconds"]
            extra = relative_l2(skill, extrapolation)
            curves[cls.id][variant] = errs
            cells = " ".join(f"{e:9.2e}" for e in errs) if variant != "physics" else f"{errs[0]:9.2e} (no data)"
            print(f"  {cls.id:<7} {variant:<8} {cells}   extrapolation {extra:8.2e}   train {secs:6.1f} s")
        single, rate = throughput(cls())
        rows.append((cls.id, single * 1e6, rate, sim_ms))
        pinn, nn = curves[cls.id]["pinn"], curves[cls.id]["nn"]
        le = all(p <= q for p, q in zip(pinn, nn, strict=True))
        four = [(n, pinn[i], nn[args.sizes.index(4 * n)]) for i, n in enumerate(args.sizes) if 4 * n in args.sizes]
        print(
            f"  {cls.id:<7} pinn <= nn at every size: {le}; pinn(N) <= nn(>=4N): "
            + ", ".join(f"N={n}: {p <= q}" for n, p, q in four)
        )

    print("\ninference (shipped pinn weights) vs one fine-simulator rollout of the same motion")
    print(f"{'skill':<8} {'batch 1 µs':>11} {'batch 10k /s':>13} {'fine rollout ms':>16}")
    for sid, single, rate, sim_ms in rows:
        print(f"{sid:<8} {single:>11.0f} {rate:>13.3g} {sim_ms:>16.2f}")

    for cls in classes:
        if not cls.latents:
            continue
        skill = cls()
        observed = cls.generate(20, 4242)
        errors, times = [], []
        for i in range(observed.rollouts):
            keep = observed.rollout == i
            x, y = observed.x[keep], observed.y[keep]
            truth = {n: float(x[0, cls.inputs.index(n)]) for n in cls.latents}
            t0 = time.perf_counter()
            est = skill.estimate_latents(x, {cls.outputs[0]: y[:, 0]})
            times.append(time.perf_counter() - t0)
            errors += [abs(est[n] - truth[n]) / truth[n] for n in cls.latents]
        print(
            f"\n{cls.id}: latent {list(cls.latents)} from one observed rollout ({cls.outputs[0]} at "
            f"{int(keep.sum())} times), over {observed.rollouts} rollouts: median error "
            f"{statistics.median(errors):.2%}, worst {max(errors):.2%}, "
            f"median time {statistics.median(times) * 1e3:.0f} ms"
        )

    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("\n(matplotlib is not installed: no plot)")
        return
    fig, axes = plt.subplots(1, len(curves), figsize=(4 * len(curves), 3.4), squeeze=False)
    for ax, (sid, by_variant) in zip(axes[0], curves.items(), strict=True):
        for variant, errs in by_variant.items():
            if variant == "physics":
                ax.axhline(errs[0], ls=":", color="gray", label="physics only")
            else:
                ax.plot(args.sizes, errs, marker="o", label=variant)
        ax.set(xscale="log", yscale="log", title=sid, xlabel="training rollouts")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("relative L2 (held out)")
    axes[0][0].legend()
    fig.tight_layout()
    Path(args.png).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.png, dpi=110)
    print(f"\nplot: {args.png}")


if __name__ == "__main__":
    main()

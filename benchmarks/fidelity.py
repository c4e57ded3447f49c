"""Fidelity: how far the coarse (skill-composed) model lands from the fine simulator, and which skill it is off in.

Per task, ``--actions`` random in-bounds actions, each in its own seeded context (so the hidden latents vary too),
run through the fine simulator (pybullet) and the coarse simulator given the TRUE latents. The first table is the
landing error |coarse − fine| in the ground plane (median, p90, worst, in cm). The second follows the chain: after
each skill, the coarse state against the fine simulator's state at the same event, read off the fine tracks:

* swing — the bob's speed as it strikes (the step before the piece first moves);
* hit — the piece's speed just after the strike (its largest horizontal speed over the next 20 ms);
* slide — where the piece stops, or where and how fast it leaves its support's edge (once its centre has dropped
  0.5 mm, traced back along its flight to the edge);
* throw (before a bounce) — where it strikes the wedge, and its speed there (the step before vz jumps up);
* bounce — its velocity leaving the wedge (the step after);
* throw (last) — the landing point.

Position errors in cm, speed errors in m/s (|coarse speed − fine speed|). "hop" is the fraction of rollouts whose
piece rose more than 5 mm above its starting height while it slid (a puck should slide, not fly).

    python benchmarks/fidelity.py [--actions 200] [--seed 0] [--tasks launch slide bounce bridge] [--skills pinn]
"""

from __future__ import annotations

import argparse

import numpy as np
from phyplan.taskfile.task import load_task

from phyplan.compose.world import PieceBatch, World
from phyplan.core import make_simulator
from phyplan.core.types import Outcome

TASKS = ("launch", "slide", "bounce", "bridge")


def coarse_states(sim, task, contexts, actions) -> list[list[dict]]:
    """Per skill of the chain, the coarse batch's state after it (one World per context: latents differ)."""
    per_skill: list[list[dict]] = [[] for _ in task.spec.skill_ids]
    for ctx, a in zip(contexts, actions, strict=True):
        world = World(task, ctx, a[None])
        batch = PieceBatch.start(world)
        for i, sid in enumerate(task.spec.skill_ids):
            rows = np.nonzero(~batch.done)[0]
            if len(rows):
                sim.skill(sid).compose(world, batch, rows)
            per_skill[i].append(
                {
                    "position": batch.position[0].copy(),
                    "velocity": batch.velocity[0].copy(),
                    "striker": float(np.linalg.norm(batch.striker[0])),
                    "done": bool(batch.done[0]),
                }
            )
    return per_skill


def _first_move(o: Outcome) -> int | None:
    moving = np.nonzero(np.linalg.norm(o.piece.velocities[:, :2], axis=1) > 1e-3)[0]
    return int(moving[0]) if len(moving) else None


def fine_event(skill: str, position: int, chain: list[str], o: Outcome, coarse: dict) -> dict | None:
    """The fine simulator's state at the event that ends ``chain[position]``; None where the track shows none."""
    tr, dt = o.piece, o.piece.times[1] - o.piece.times[0] if len(o.piece.times) > 1 else 1.0
    if skill == "swing":
        k, bob = _first_move(o), next(iter(o.tracks.values()), None)
        if k is None or bob is None or k < 1:
            return None
        return {"speed": float(np.linalg.norm(bob.velocities[k - 1]))}
    if skill == "hit":
        k = _first_move(o)
        if k is None:
            return None
        window = tr.velocities[k : k + max(2, round(0.02 / dt))]
        return {"speed": float(np.linalg.norm(window[:, :2], axis=1).max())}
    if skill == "slide":
        k0 = _first_move(o) or 0
        z0 = tr.positions[0, 2]
        off = np.nonzero(tr.positions[k0:, 2] < z0 - 5e-4)[0]
        if len(off) == 0 or coarse["done"]:  # it stopped on the table (or the model says so)
            return {"position": np.array(o.landing), "speed": 0.0 if len(off) == 0 else None}
        k = k0 + int(off[0])  # falling: back along its flight to where it left the edge
        fall = np.sqrt(2 * (z0 - tr.positions[k, 2]) / 9.8)
        edge = tr.positions[k, :2] - tr.velocities[k, :2] * fall
        return {"position": edge, "speed": float(np.linalg.norm(tr.velocities[k, :2]))}
    if skill == "throw" and position + 1 < len(chain) and chain[position + 1] == "bounce":
        jump = np.nonzero(np.diff(tr.velocities[:, 2]) > 0.5)[0]
        if len(jump) == 0:
            return None
        k = int(jump[0])
        return {"position": tr.positions[k], "speed": float(np.linalg.norm(tr.velocities[k]))}
    if skill == "bounce":
        jump = np.nonzero(np.diff(tr.velocities[:, 2]) > 0.5)[0]
        if len(jump) == 0:
            return None
        k = min(int(jump[0]) + 2, len(tr.times) - 1)
        return {"speed": float(np.linalg.norm(tr.velocities[k]))}
    return {"position": np.array(o.landing), "speed": None}  # the last throw: the landing


def _coarse_speed(skill: str, state: dict) -> float:
    if skill == "swing":
        return state["striker"]
    v = state["velocity"]
    return float(np.linalg.norm(v[:2] if skill in ("hit", "slide") else v))


def _q(x: list[float]) -> str:
    if not x:
        return f"{'n/a':>6} {'n/a':>6} {'n/a':>6}"
    a = np.asarray(x)
    return f"{np.median(a):6.2f} {np.quantile(a, 0.9):6.2f} {a.max():6.2f}"


def measure(name: str, n: int, seed: int, skills: str, fine) -> dict:
    """Fine and coarse rollouts of ``n`` random actions; the landing errors and the per-skill table rows."""
    task = load_task(name)
    contexts = task.contexts(seed, n)
    actions = task.action_space.sample(np.random.default_rng([seed, 7]), n)
    outcomes = [fine.rollout(task, c, a)[0] for c, a in zip(contexts, actions, strict=True)]
    coarse = make_simulator("skills", variant=skills)
    landing = np.array([coarse.landings(task, c, a)[0] for c, a in zip(contexts, actions, strict=True)])
    real = np.array([o.landing for o in outcomes])
    err = np.hypot(*(landing[:, :2] - real[:, :2]).T) * 100
    chain = list(task.spec.skill_ids)
    states = coarse_states(coarse, task, contexts, actions)
    rows = []
    for i, sid in enumerate(chain):
        pos_err, spd_err = [], []
        for o, c in zip(outcomes, states[i], strict=True):
            f = fine_event(sid, i, chain, o, c)
            if f is None:
                continue
            if "position" in f:
                pos_err.append(float(np.hypot(*(c["position"][:2] - f["position"][:2]))) * 100)
            if f.get("speed") is not None:
                spd_err.append(abs(_coarse_speed(sid, c) - f["speed"]))
        rows.append((f"{i + 1}. {sid}", pos_err, spd_err))
    hop = []
    if task.spec.object(task.spec.piece).type == "cylinder":
        for o in outcomes:
            tr = o.piece
            on = tr.positions[:, 2] > tr.positions[0, 2] - 3e-3  # still on its support's level
            hop.append(bool((tr.positions[on, 2] - tr.positions[0, 2]).max() > 5e-3))
    coarse.close()
    return {"task": name, "err": err, "rows": rows, "hop": hop, "n": n}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--actions", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tasks", nargs="+", default=list(TASKS))
    ap.add_argument("--skills", default="pinn", help="the learned skills' variant (pinn or nn)")
    args = ap.parse_args()
    import torch

    torch.set_num_threads(1)  # small batches on a shared machine: threads only contend
    fine = make_simulator("pybullet")
    results = [measure(t, args.actions, args.seed, args.skills, fine) for t in args.tasks]
    fine.close()
    print(f"landing error, coarse ({args.skills}, true latents) vs fine, cm over {args.actions} random actions")
    print(f"{'task':<8} {'median':>6} {'p90':>6} {'worst':>6} {'hop':>5}")
    for r in results:
        hop = f"{np.mean(r['hop']):5.0%}" if r["hop"] else "  n/a"
        print(f"{r['task']:<8} {_q(list(r['err']))} {hop}")
    print("\nper skill: state after it vs the fine simulator's at the same event (median p90 worst)")
    print(f"{'task':<8} {'skill':<10} {'n':>4}  {'position cm':^20}  {'speed m/s':^20}")
    for r in results:
        for label, pos, spd in r["rows"]:
            print(f"{r['task']:<8} {label:<10} {max(len(pos), len(spd)):>4}  {_q(pos)}  {_q(spd)}")


if __name__ == "__main__":
    main()

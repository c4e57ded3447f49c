"""Generalisation of skill-chain composition: task files a user could write, checked and planned.

Generates a family of task-file variants from the built-in tasks (lengths, heights, masses, inclines, frictions, goal
regions, gravity, restitution and mass latents) and new compositions (direct throws, throws onto ledges, pucks pushed
across tables, two pendulums, two wedges), writes them under ``--dir``, and for each prints:
accepted / refused by ``phyplan check`` (chain analysis and reachability of the goal, with the YAML path and reason),
the share of check's contexts whose goal is out of reach (``unreach``), fidelity (coarse-vs-fine landing error, median
and p90 over random actions), the reach floor (mean regret of the closest fine landing check's search found), and the
regret of PhyPlan and random after 1 and 5 trials (PhyPlan's also over the contexts check found reachable), with the
share of contexts solved within 5 trials. The last lines check the issue's targets; ``--table`` and ``--png`` write
them as markdown and a plot.

    python benchmarks/generalization.py --dir /tmp/variants [--contexts 5] [--fidelity 20] [--only NAME]
        [--check-only] [--table benchmarks/generalization.md] [--png benchmarks/generalization.png]
"""

from __future__ import annotations

import argparse
import copy
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

from phyplan.compose.check import analyse
from phyplan.compose.reach import suggested_within
from phyplan.core.errors import PhyPlanError
from phyplan.run.runner import RunConfig, run
from phyplan.taskfile.task import load_task

Variant = tuple[str, dict]


def builtin(name: str) -> dict:
    return load_task(name).spec.model_dump(mode="json")


def obj(data: dict, name: str) -> dict:
    return next(o for o in data["objects"] if o["name"] == name)


def named(data: dict, name: str) -> dict:
    data = copy.deepcopy(data)
    data["name"] = name
    data.pop("robots", None)
    data.pop("cameras", None)
    return data


def _pendulum_length(base: dict, piece: str, length: float) -> dict:
    """The pendulum lengthened or shortened with its bob's lowest point kept at the piece."""
    p = obj(base, "pendulum")
    p["pivot"][2] = obj(base, piece)["position"][2] + length
    p["length"] = length
    return base


def launch_family() -> list[Variant]:
    out = []
    for length in (0.2, 0.45, 0.7, 1.0):
        out.append(named(_pendulum_length(builtin("launch"), "ball", length), f"launch_len{int(length * 100)}"))
    for mass in (0.2, 1.5):
        d = named(builtin("launch"), f"launch_bob{int(mass * 10)}")
        obj(d, "pendulum")["bob_mass"] = mass
        out.append(d)
    for height in (0.25, 0.6):  # a shorter or taller pillar, the pendulum moved with the ball
        d = named(builtin("launch"), f"launch_pillar{int(height * 100)}")
        pillar, ball = obj(d, "pillar"), obj(d, "ball")
        pillar["size"][2], pillar["position"][2] = height, 0.1 + height / 2
        ball["position"][2] = 0.1 + height + 0.02
        obj(d, "pendulum")["pivot"][2] = ball["position"][2] + 0.3
        out.append(d)
    d = named(builtin("launch"), "launch_far")
    d["context"]["goal"]["polar"]["distance"] = [0.5, 0.9]
    out.append(d)
    d = named(builtin("launch"), "launch_mass_latent")
    obj(d, "ball")["mass"] = 0.005
    d["latents"] = [{"name": "ball_mass", "object": "ball", "property": "mass", "low": 0.001, "high": 0.02}]
    out.append(d)
    for g, tag in ((1.62, "moon"), (3.71, "mars")):
        d = named(builtin("launch"), f"launch_{tag}")
        d["physics"]["gravity"] = g
        d["context"]["goal"]["polar"]["distance"] = [0.4, 1.2] if tag == "mars" else [0.6, 1.8]
        out.append(d)
    return out


def _reach_unknown(d: dict) -> dict:
    """Bounce's goal sampler keeps goals within the 45-degree wedge's reach (``context.goal.within``); a variant
    that changes the reach drops it, as a user who does not know the new reach would: ``check`` then says."""
    d["context"]["goal"].pop("within", None)
    return d


def bounce_family() -> list[Variant]:
    out = []
    for k, incline in ((6, math.pi / 6), (3, math.pi / 3), (5, 5 * math.pi / 18)):
        d = _reach_unknown(named(builtin("bounce"), f"bounce_incline{k}"))
        obj(d, "wedge")["incline"] = incline
        out.append(d)
    for low, high in ((0.3, 0.8), (1.0, 2.0)):
        d = _reach_unknown(named(builtin("bounce"), f"bounce_drop{int(low * 10)}_{int(high * 10)}"))
        d["actions"][1]["low"], d["actions"][1]["high"] = low, high
        obj(d, "ball")["position"][2] = (low + high) / 2
        out.append(d)
    d = _reach_unknown(named(builtin("bounce"), "bounce_restitution_latent"))
    d["latents"] = [{"name": "wedge_e", "object": "wedge", "property": "restitution", "low": 0.7, "high": 1.0}]
    out.append(d)
    d = named(builtin("bounce"), "bounce_near_goals")
    d["context"]["goal"]["regions"] = [{"x": [-0.5, -0.25], "y": [-0.5, -0.25]}, {"x": [0.25, 0.5], "y": [-0.5, -0.25]}]
    out.append(d)
    d = named(builtin("bounce"), "bounce_moon")
    d["physics"]["gravity"] = 1.62
    out.append(d)
    return out


def slide_family() -> list[Variant]:
    out = []
    for low, high in ((0.1, 0.2), (0.35, 0.5)):
        d = named(builtin("slide"), f"slide_mu{int(low * 100)}_{int(high * 100)}")
        d["latents"][0]["low"], d["latents"][0]["high"] = low, high
        out.append(d)
    d = named(builtin("slide"), "slide_near")
    d["context"]["goal"]["polar"]["distance"] = [0.3, 0.8]
    out.append(d)
    d = named(_pendulum_length(builtin("slide"), "puck", 0.5), "slide_len50")
    out.append(d)
    d = named(builtin("slide"), "slide_heavy_puck")
    obj(d, "puck")["mass"] = 0.02
    out.append(d)
    for low, high in ((0.1, 0.25), (0.3, 0.45)):
        d = named(builtin("bridge"), f"bridge_mu{int(low * 100)}_{int(high * 100)}")
        for lat in d["latents"]:
            lat["low"], lat["high"] = low, high
        out.append(d)
    d = named(builtin("bridge"), "bridge_long")
    b = obj(d, "bridge")
    b["size"][0], b["position"][0] = 0.4, -(0.25 + 0.2)
    d["context"]["goal"]["polar"]["distance"] = [0.6, 1.6]
    out.append(d)
    return out


FLOOR = {"name": "floor", "type": "plane", "height": 0.0, "friction": 1.0}


def _task(name: str, objects: list, actions: list, skills: list, goal: dict, landing: list, **extra: object) -> dict:
    return {
        "name": name,
        "objects": [FLOOR, *objects],
        "piece": "ball" if any(o["name"] == "ball" for o in objects) else "puck",
        "goal": "goal",
        "actions": actions,
        "context": {"goal": goal},
        "skills": skills,
        "scoring": {"landing_surfaces": landing},
        **extra,
    }


def _act(name: str, o: str, mode: str, low: float, high: float, **extra: object) -> dict:
    return {"name": name, "object": o, "mode": mode, "low": low, "high": high, "unit": "-", **extra}


BALL = {"name": "ball", "type": "sphere", "radius": 0.02, "mass": 0.03, "friction": 0.0, "restitution": 0.0}
GOAL_BOX = {"name": "goal", "type": "goal", "size": [0.1, 0.1], "z": 0.0, "wall_height": 0.02}


def new_compositions() -> list[Variant]:
    out = []
    for height in (0.3, 1.0, 2.0):  # a ball thrown from a ledge by its initial velocity
        ball = {**BALL, "position": [0, 0, height]}
        acts = [_act("vx", "ball", "vx", 0.3, 2.5), _act("vz", "ball", "vz", -1.0, 2.0)]
        goal = {"regions": [{"x": [0.4, 1.6], "y": [-0.001, 0.001]}]}  # in the plane the actions reach
        out.append(_task(f"throw_h{int(height * 10)}", [ball, GOAL_BOX], acts, ["throw"], goal, ["floor", "goal"]))
    ball = {**BALL, "position": [0, 0, 0.5]}  # aimed in the plane: vx and vy
    acts = [_act("vx", "ball", "vx", -2.0, 2.0), _act("vy", "ball", "vy", -2.0, 2.0)]
    goal = {"polar": {"origin": [0, 0], "angle": [-math.pi, math.pi], "distance": [0.3, 0.6]}}
    out.append(_task("throw_plane", [ball, GOAL_BOX], acts, ["throw"], goal, ["floor", "goal"]))
    # a throw onto a ledge: the goal patch lies on a raised block
    ledge = {"name": "ledge", "type": "box", "size": [1.0, 1.0, 0.3], "position": [1.2, 0, 0.15], "fixed": True}
    goal_patch = {"name": "goal", "type": "goal", "size": [0.1, 0.1], "z": 0.3, "collide": False}
    acts = [_act("vx", "ball", "vx", 1.0, 3.5), _act("vz", "ball", "vz", 0.0, 2.0)]
    out.append(
        _task("throw_ledge", [{**BALL, "position": [0, 0, 0.5]}, ledge, goal_patch], acts, ["throw"],
              {"regions": [{"x": [0.9, 1.6], "y": [-0.001, 0.001]}]}, ["floor", "ledge"])
    )  # fmt: skip
    # a puck pushed across a table (vx, vy), the goal patch on the table; chain [slide, throw]
    table = {"name": "table", "type": "box", "size": [2.0, 2.0, 0.2], "position": [0.8, 0, 0.1], "fixed": True,
             "friction": 0.3}  # fmt: skip
    puck = {"name": "puck", "type": "cylinder", "radius": 0.02, "height": 0.01, "mass": 0.0025,
            "position": [0, 0, 0.205], "friction": 1.0, "inertia": [1, 1, 1]}  # fmt: skip
    patch = {"name": "goal", "type": "goal", "size": [0.1, 0.1], "z": 0.2, "thickness": 0.002, "collide": False}
    acts = [_act("vx", "puck", "vx", 0.5, 3.0), _act("vy", "puck", "vy", -1.0, 1.0)]
    goal = {"regions": [{"x": [0.3, 1.4], "y": [-0.4, 0.4]}]}
    lat = [{"name": "mu", "object": "table", "property": "friction", "low": 0.15, "high": 0.45}]
    out.append(_task("push_puck", [table, puck, patch], acts, ["slide", "throw"], goal, ["floor"], latents=lat))
    # two pendulums at right angles either side of the ball on its pillar: the one released strikes it
    pillar = {"name": "pillar", "type": "box", "size": [0.05, 0.05, 0.3], "position": [0, 0, 0.15], "fixed": True,
              "friction": 0.0, "restitution": 1.0}  # fmt: skip
    light = {**BALL, "mass": 3.35e-5, "position": [0, 0, 0.32], "restitution": 1.0}
    pend = {"type": "pendulum", "length": 0.3, "bob_size": 0.03, "bob_mass": 0.5, "restitution": 1.0}
    pend_x = {**pend, "name": "pend_x", "pivot": [0.035, 0, 0.62]}
    pend_y = {**pend, "name": "pend_y", "pivot": [0, 0.035, 0.62], "yaw": math.pi / 2}
    acts = [_act("theta_y", "pend_y", "release_angle", math.pi / 12, math.pi / 2)]
    goal = {"regions": [{"x": [-0.001, 0.001], "y": [-0.6, -0.25]}]}
    out.append(
        _task("two_pendulums_y", [pillar, light, pend_x, pend_y, GOAL_BOX], acts,
              [{"skill": "swing", "object": "pend_y"}, "hit", "throw"], goal, ["floor", "goal"])
    )  # fmt: skip
    acts = [_act("theta_x", "pend_x", "release_angle", math.pi / 12, math.pi / 2),
            _act("theta_y", "pend_y", "release_angle", 0.0, 0.0001)]  # fmt: skip
    goal = {"regions": [{"x": [-0.6, -0.25], "y": [-0.001, 0.001]}]}
    out.append(
        _task("two_pendulums_x", [pillar, light, pend_x, pend_y, GOAL_BOX], acts, ["swing", "hit", "throw"], goal,
              ["floor", "goal"])
    )  # fmt: skip
    # two wedges side by side; the ball's x picks the one it falls on, the wedges' yaw aims it
    w = {"type": "wedge", "size": [0.2, 0.2], "incline": math.pi / 4, "restitution": 1.0, "friction": 0.0}
    wedges = [{**w, "name": "wedge_a", "position": [-0.2, 0, 0]}, {**w, "name": "wedge_b", "position": [0.2, 0, 0]}]
    ball = {**BALL, "position": [0, 0, 0.8], "restitution": 1.0}
    acts = [_act("x", "ball", "x", -0.25, 0.25), _act("yaw_a", "wedge_a", "yaw", -math.pi, 0),
            _act("yaw_b", "wedge_b", "yaw", 0, math.pi)]  # fmt: skip
    goal = {"regions": [{"x": [-0.9, -0.4], "y": [-0.5, 0.5]}, {"x": [0.4, 0.9], "y": [-0.5, 0.5]}]}
    out.append(_task("two_wedges", [*wedges, ball, GOAL_BOX], acts, ["throw", "bounce", "throw"], goal,
                     ["floor", "goal"]))  # fmt: skip
    # a ball dropped onto a wedge from a height the throw skill's 1 s does not cover
    wedge = {**w, "name": "wedge", "size": [0.3, 0.3], "position": [0, 0, 0]}
    acts = [_act("psi", "wedge", "yaw", -math.pi, math.pi), _act("height", "ball", "z", 2.0, 3.0)]
    goal = {"regions": [{"x": [-1.2, -0.4], "y": [-1.2, -0.4]}, {"x": [0.4, 1.2], "y": [-1.2, -0.4]}]}
    out.append(_task("bounce_high", [wedge, {**ball, "position": [0, 0, 2.5]}, GOAL_BOX], acts,
                     ["throw", "bounce", "throw"], goal, ["floor", "goal"]))  # fmt: skip
    # chains that do not fit their scene: check must refuse them
    d = named(builtin("bounce"), "refused_swing_on_bounce")
    d["skills"] = ["swing", "hit", "throw"]
    out.append(d)
    d = named(builtin("launch"), "refused_hit_first")
    d["skills"] = ["hit", "throw"]
    out.append(d)
    return out


def variants() -> list[Variant]:
    out = launch_family() + bounce_family() + slide_family() + new_compositions()
    return [(d["name"], d) for d in out]


def regret_at(records: list, k: int) -> float:
    return float(np.mean([r.regret for r in records if r.trial == k - 1]))


def solved_within(records: list, k: int) -> float:
    return float(np.mean([r.solved for r in records if r.trial == k - 1]))


def reach_regret(report, contexts: int) -> tuple[float, list[bool]]:
    """From check's reachability search (same seed, so its first contexts are the run's): the mean regret of the
    closest fine-simulator landing it found (a floor no planner is sure to beat), and which contexts it reached."""
    cs = report.reach.contexts[:contexts]
    floor = [min(c.fine_distance, c.coarse_distance if c.coarse_hit else np.inf) / c.init_distance for c in cs]
    return float(np.mean(floor)), [c.reached for c in cs]


def check_variant(path: Path, args: argparse.Namespace) -> tuple[object, dict]:
    """Load and check one variant file: the task (None if refused) and its row."""
    name = path.stem
    try:
        task = load_task(path)
        report = analyse(task, str(path), samples=256, seed=args.seed, fidelity_n=args.fidelity,
                         reach_contexts=max(12, args.contexts))  # fmt: skip
    except PhyPlanError as exc:
        return None, {"name": name, "accepted": False, "path": "schema", "reason": str(exc).splitlines()[-1].strip()}
    if report.errors:
        e = report.errors[0]
        row = {"name": name, "accepted": False, "path": e.path, "reason": e.message}
        if report.reach is not None and (found := suggested_within(task, report.reach)) is not None:
            row["within"] = found[0]  # check's suggested goal band: main() runs the variant with it as `name+within`
        return None, row
    f = report.fidelity or {"median": float("nan"), "p90": float("nan")}
    floor, reached = reach_regret(report, args.contexts)
    row = {"name": name, "accepted": True, "median": f["median"], "p90": f["p90"], "unreach": report.reach.share,
           "reach": floor, "reached": reached, "warnings": len(report.warnings)}  # fmt: skip
    return task, row


def plan_variant(path: Path, row: dict, args: argparse.Namespace) -> None:
    """PhyPlan's and random's regret after 1 and ``--trials`` trials, and the share solved, into ``row``."""
    res: dict[str, list] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for planner in ("phyplan", "random"):
            cfg = RunConfig(str(path), planner, Path(tmp) / planner, contexts=args.contexts, trials=args.trials,
                            seed=args.seed, log=False, simulator="pybullet")  # fmt: skip
            res[planner] = run(cfg)
    last = [r for r in res["phyplan"] if r.trial == args.trials - 1]
    ok = [r.regret for r in last if row["reached"][r.context]]
    row.update(
        pp1=regret_at(res["phyplan"], 1), pp5=regret_at(res["phyplan"], args.trials), r1=regret_at(res["random"], 1),
        r5=regret_at(res["random"], args.trials), pps=solved_within(res["phyplan"], args.trials),
        rs=solved_within(res["random"], args.trials), pp5_reached=float(np.mean(ok)) if ok else float("nan"),
    )  # fmt: skip


def meets(row: dict) -> bool:
    return row["pp5"] <= 0.05 and row["median"] <= 0.03 and row["p90"] <= 0.08


def summary(rows: list[dict], trials: int) -> list[str]:
    """The last lines: accepted / refused (with reasons) and the issue's targets over the accepted variants."""
    acc = [r for r in rows if r["accepted"]]
    out = [f"accepted {len(acc)} of {len(rows)}; refused {len(rows) - len(acc)}"]
    out += [f"  refused {r['name']}: {r['path']}: {r['reason']}" for r in rows if not r["accepted"]]
    planned = [r for r in acc if "pp5" in r]
    if not planned:
        return out
    worse = [r["name"] for r in planned if r["pp5"] > r["r5"] + 1e-9]
    good = [r for r in planned if meets(r)]
    out.append(f"PhyPlan worse than random after {trials} trials: {len(worse)} {worse}")
    out.append(
        f"regret@{trials} <= 0.05 and median <= 3 cm and p90 <= 8 cm: {len(good)} of {len(planned)} "
        f"({len(good) / len(planned):.0%}; target >= 90%)"
    )
    for label, test in (
        (f"regret@{trials} <= 0.05", lambda r: r["pp5"] <= 0.05),
        (f"regret@{trials} <= 0.05 over the contexts check found reachable",
         lambda r: not r["pp5_reached"] > 0.05),  # a variant with none reachable is refused or counts as met
        (f"regret@{trials} <= 0.05 above the reach floor (closest fine landing check found)",
         lambda r: r["pp5"] <= r["reach"] + 0.05),
        ("median <= 3 cm", lambda r: r["median"] <= 0.03),
        ("p90 <= 8 cm", lambda r: r["p90"] <= 0.08),
        ("goal out of reach in some of check's contexts (a warning)", lambda r: r["unreach"] > 0),
    ):  # fmt: skip
        out.append(f"  {label}: {sum(map(test, planned))} of {len(planned)}")
    return out


COLUMNS = ("variant", "check", "unreach", "fid med", "p90", "floor", "pp r@1", "pp r@5", "pp r@5 reach", "rnd r@5",
           "pp solv", "rnd solv", "meets")  # fmt: skip


def cells(row: dict) -> list[str]:
    """One variant's row of the table, as text cells (refused rows: the YAML path and the reason)."""
    if not row["accepted"]:
        reason = row["reason"].split(": ")[0] if "out of reach" in row["reason"] else row["reason"]
        return [row["name"], "refused", f"{row['path']}: {reason[:110]}"]
    out = [row["name"], "accepted", f"{row['unreach']:.0%}", f"{100 * row['median']:.1f} cm",
           f"{100 * row['p90']:.1f} cm", f"{row['reach']:.3f}"]  # fmt: skip
    if "pp5" not in row:
        return out
    return [*out, f"{row['pp1']:.3f}", f"{row['pp5']:.3f}", f"{row['pp5_reached']:.3f}", f"{row['r5']:.3f}",
            f"{row['pps']:.0%}", f"{row['rs']:.0%}", "yes" if meets(row) else "no"]  # fmt: skip


def write_table(rows: list[dict], path: Path, command: str, trials: int) -> None:
    """The per-variant results and the summary as markdown."""
    lines = [f"Generated by `{command}`.", "", "| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    for row in rows:
        c = cells(row)
        lines.append("| " + " | ".join(c + [""] * (len(COLUMNS) - len(c))) + " |")
    lines += ["", "```", *summary(rows, trials), "```", ""]
    path.write_text("\n".join(lines))


def write_plot(rows: list[dict], path: Path, trials: int) -> bool:
    """Per accepted variant: regret after ``trials`` trials (PhyPlan, random, the reach floor) and the coarse-vs-fine
    landing error (median, p90), with the targets; False where matplotlib is missing."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    acc = [r for r in rows if r["accepted"] and "pp5" in r]
    y = np.arange(len(acc))

    def floor(v: float) -> float:
        return max(v, 1e-3)  # a log axis: regret 0 is drawn at 0.001

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 0.26 * len(acc) + 1.8), sharey=True)
    ax1.barh(y, [floor(r["reach"]) for r in acc], color="0.85", label="reach floor (closest landing check found)")
    ax1.scatter([floor(r["r5"]) for r in acc], y, marker="x", color="tab:gray", label="random", zorder=3)
    ax1.scatter([floor(r["pp5"]) for r in acc], y, color=["tab:green" if meets(r) else "tab:red" for r in acc],
                label="PhyPlan (green: meets all three targets)", zorder=4)  # fmt: skip
    ax1.axvline(0.05, color="k", lw=0.8, ls="--")
    ax1.set_xscale("log")
    ax1.set_xlim(1e-3, 3)
    ax1.set_xlabel(f"regret after {trials} trials (target <= 0.05)")
    ax1.set_yticks(y, [r["name"] + (" *" if r["unreach"] > 0 else "") for r in acc], fontsize=7)
    ax1.invert_yaxis()
    ax1.legend(fontsize=7, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=2)
    ax2.scatter([100 * r["median"] for r in acc], y, color="tab:blue", label="median (target <= 3 cm)", zorder=3)
    ax2.scatter([100 * r["p90"] for r in acc], y, marker="|", s=80, color="tab:purple", label="p90 (target <= 8 cm)",
                zorder=3)  # fmt: skip
    ax2.axvline(3, color="tab:blue", lw=0.8, ls="--")
    ax2.axvline(8, color="tab:purple", lw=0.8, ls="--")
    ax2.set_xlabel("coarse vs fine landing error (cm)")
    ax2.legend(fontsize=7, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=2)
    fig.suptitle("Generated task variants (* goal out of reach in some contexts)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=150, bbox_inches="tight")
    plt.close(fig)
    return True


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dir", default=None, help="where to write the variants (default: a temporary folder)")
    ap.add_argument("--contexts", type=int, default=5)
    ap.add_argument("--trials", type=int, default=5)
    ap.add_argument("--fidelity", type=int, default=20, help="random actions for the coarse-vs-fine error")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--only", action="append", help="only variants whose name contains this (repeatable)")
    ap.add_argument("--check-only", action="store_true", help="only run check on each variant (no planning)")
    ap.add_argument("--table", default=None, help="write the results as markdown here")
    ap.add_argument("--png", default=None, help="write the plot (PNG) here")
    args = ap.parse_args(argv)
    folder = Path(args.dir or tempfile.mkdtemp(prefix="phyplan-variants-"))
    folder.mkdir(parents=True, exist_ok=True)
    chosen = [(n, d) for n, d in variants() if not args.only or any(s in n for s in args.only)]
    print(f"{len(chosen)} variants in {folder}; {args.contexts} contexts x {args.trials} trials, seed {args.seed}")
    print(" ".join(f"{c:>9}" if i else f"{c:<26}" for i, c in enumerate(COLUMNS)))
    rows = []
    queue = list(chosen)
    while queue:
        name, data = queue.pop(0)
        path = folder / f"{name}.yaml"
        path.write_text(yaml.safe_dump(data, sort_keys=False))
        t0 = time.perf_counter()
        task, row = check_variant(path, args)
        if task is not None and not args.check_only:
            plan_variant(path, row, args)
        # refused as out of reach: the same file with the goal band check suggests, as a user would write it
        if "within" in row and not name.endswith("+within"):
            fixed = copy.deepcopy(data)
            fixed["context"]["goal"]["within"] = row["within"]
            queue.insert(0, (f"{name}+within", fixed))
        rows.append(row)
        c = cells(row)
        note = f"  {row['warnings']} warning(s)" if row.get("warnings") else ""
        print(f"{c[0]:<26} " + " ".join(f"{v:>9}" for v in c[1:]) + f"{note} ({time.perf_counter() - t0:.0f} s)",
              flush=True)  # fmt: skip
    print()
    for line in summary(rows, args.trials):
        print(line)
    command = "python benchmarks/generalization.py " + " ".join(argv if argv is not None else sys.argv[1:])
    if args.table:
        write_table(rows, Path(args.table), command.strip(), args.trials)
        print(f"table: {args.table}")
    if args.png and write_plot(rows, Path(args.png), args.trials):
        print(f"plot: {args.png}")
    return 0 if any(r["accepted"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())

"""Contact phase: does an impact in the fine simulator depend on where within the time step it begins?

For each built-in task with an impact, ``--actions`` actions spread evenly over the impact speed (so the contact
begins at every phase of the 1/240 s step), rolled out in the pybullet fine simulator with the shipped contact model
(``engine.CONTACT_ENGINE`` / ``CONTACT_BODY``) and, with ``--defaults``, with pybullet's own contact settings:

* launch, slide, bridge: the strike ratio, the piece's speed just after the strike over the bob's just before it
  (ideal elastic point impact 2·m_b / (m_b + m_p): 2.000 on Launch, 1.990 on Slide and Bridge);
* bounce: the ball's speed just after leaving the frictionless, e = 1 wedge over its speed just before (ideal 1,
  less the ~0.4% gravity adds in the two steps the measurement spans).

It prints min / median / max and the spread (max − min) of each ratio. ``--setting JSON`` (repeatable) adds a
contact model of its own: pybullet engine parameters (``setPhysicsEngineParameter``) and, prefixed ``body.``,
per-body dynamics (``changeDynamics``) on top of pybullet's defaults, e.g. ``'{"contactERP": 0}'`` or
``'{"body.contactProcessingThreshold": 0}'``.

    python benchmarks/contact_phase.py [--actions 40] [--defaults] [--setting JSON ...]
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from phyplan.plugins.simulators.pybullet import engine
from phyplan.taskfile.task import load_task

#: per task: the action varied (index, low, high) with the others fixed at these values
SWEEPS = {
    "launch": (np.array([0.3, 0.0]), 1, 0.4, 1.5),
    "slide": (np.array([0.3, 0.0]), 1, 0.4, 1.5),
    "bridge": (np.array([0.3, 0.0, 0.3]), 1, 0.4, 1.5),
    "bounce": (np.array([0.3, 0.0]), 1, 0.5, 1.5),
}


def ratios(name: str, n: int) -> np.ndarray:
    """The task's impact ratio over ``n`` actions spread over its impact speed."""
    task = load_task(name)
    base, index, lo, hi = SWEEPS[name]
    eng, ctx, out = engine.Engine(), task.context(0, 0), []
    try:
        for value in np.linspace(lo, hi, n):
            action = base.copy()
            action[index] = value
            o = eng.rollout(task, ctx, action)
            v = o.piece.velocities
            if name == "bounce":
                jump = np.nonzero(np.diff(v[:, 2]) > 0.5)[0]
                if len(jump):
                    k = int(jump[0])
                    out.append(np.linalg.norm(v[k + 2]) / np.linalg.norm(v[k]))
                continue
            moving = np.nonzero(np.linalg.norm(v[:, :2], axis=1) > 1e-3)[0]
            bob = next(iter(o.tracks.values()), None)
            if len(moving) and bob is not None and moving[0] > 0:
                k = int(moving[0])
                out.append(np.linalg.norm(v[k : k + 3, :2], axis=1).max() / np.linalg.norm(bob.velocities[k - 1]))
    finally:
        eng.close()
    return np.array(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--actions", type=int, default=40)
    ap.add_argument("--tasks", nargs="+", default=list(SWEEPS))
    ap.add_argument("--defaults", action="store_true", help="also with pybullet's default contact settings")
    ap.add_argument("--setting", action="append", default=[], help="a contact model to try, as JSON (see above)")
    args = ap.parse_args()
    models = {"shipped": (dict(engine.CONTACT_ENGINE), dict(engine.CONTACT_BODY))}
    if args.defaults:
        models["pybullet default"] = ({}, {})
    for text in args.setting:
        given = json.loads(text)
        if not isinstance(given, dict):
            raise SystemExit(f"--setting {text!r}: expected a JSON object of parameter names and values")
        body = {k.removeprefix("body."): v for k, v in given.items() if k.startswith("body.")}
        models[text] = ({k: v for k, v in given.items() if not k.startswith("body.")}, body)
    print(f"impact ratio over {args.actions} actions per task (strike: piece / bob speed; bounce: out / in speed)")
    width = max(17, *(len(label) for label in models))
    print(f"{'contact model':<{width}} {'task':<7} {'n':>3} {'min':>6} {'median':>6} {'max':>6} {'spread':>6}")
    shipped = models["shipped"]
    try:
        for label, (eng_params, body_params) in models.items():
            engine.CONTACT_ENGINE.clear()
            engine.CONTACT_ENGINE.update(eng_params)
            engine.CONTACT_BODY.clear()
            engine.CONTACT_BODY.update(body_params)
            for name in args.tasks:
                r = ratios(name, args.actions)
                print(
                    f"{label:<{width}} {name:<7} {len(r):>3} {r.min():6.3f} {np.median(r):6.3f} {r.max():6.3f} "
                    f"{r.max() - r.min():6.3f}"
                )
    finally:
        engine.CONTACT_ENGINE.clear()
        engine.CONTACT_ENGINE.update(shipped[0])
        engine.CONTACT_BODY.clear()
        engine.CONTACT_BODY.update(shipped[1])


if __name__ == "__main__":
    main()

"""MuJoCo contact parameters: how the choices in phyplan/plugins/simulators/mujoco/contact.py were measured.

A 2 cm ball (33.5 g) falls onto a plane from 12 heights (impact 1-5.4 m/s); each table row gives the restitution it
measures (rebound over impact normal speed, mean ± sd over the heights) and how deep it sinks at most; a puck slides
to test the friction rule.

    python benchmarks/mujoco_contact.py              # alternatives, the chosen mapping, friction
    python benchmarks/mujoco_contact.py --calibrate  # the damping ratio -> restitution table (contact.BOUNCE)
    python benchmarks/mujoco_contact.py --engines    # the tasks' contacts in both engines, side by side
    python benchmarks/mujoco_contact.py --inelastic  # an inelastic contact's spring at the task step
    python benchmarks/mujoco_contact.py --hop        # a fast slide's hop against the friction's pull on the slip

``--engines`` measures, in the tasks' own scenes and in both fine simulators, the three contacts the tasks turn on:
the strike (the piece's speed three task steps after the bob hits it, over the bob's speed before, and the
vertical speed it gets; an ideal elastic strike of a light piece gives about 2 and 0), the slide (distance over
v²/(2μg) for a puck sent over a table) and the bounce off Bounce's wedge (outgoing over incoming speed, and the
outgoing vertical speed, which the reflection law puts at 0 on a 45° incline).
"""

from __future__ import annotations

import argparse

import mujoco
import numpy as np

from phyplan.plugins.simulators.mujoco.contact import STIFFNESS, substeps

G, RADIUS = 9.8, 0.02
HEIGHTS = np.linspace(0.05, 1.5, 12)


def on_floor(dt: float, z: float, piece: str, pair: str) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """A free ``piece`` (its geom attributes) at height ``z`` over a plane, with their contact ``pair`` attributes."""
    xml = f"""<mujoco><option timestep="{dt!r}" gravity="0 0 -{G}"/><worldbody>
      <geom name="floor" type="plane" size="0 0 1" contype="0" conaffinity="0"/>
      <body pos="0 0 {z!r}"><freejoint/><geom name="piece" {piece} contype="0" conaffinity="0"/></body>
      </worldbody><contact><pair geom1="piece" geom2="floor" condim="1" {pair}/></contact></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    return m, mujoco.MjData(m)


def drop(dt: float, solref: str, height: float, solimp: str = "0.9 0.95 0.001") -> tuple[float, float]:
    """(restitution, deepest sink in mm) of one drop."""
    ball = f'type="sphere" size="{RADIUS}" mass="0.0335"'
    m, d = on_floor(dt, float(height + RADIUS), ball, f'solref="{solref}" solimp="{solimp}"')
    v_in, lowest, before = None, 1.0, 0.0
    for _ in range(int(1.5 / dt)):
        mujoco.mj_step(m, d)
        if d.ncon and v_in is None:
            v_in = -before
        lowest = min(lowest, d.qpos[2])
        if v_in is not None and not d.ncon and d.qvel[2] > 0:
            return d.qvel[2] / v_in, (RADIUS - lowest) * 1e3
        before = d.qvel[2]
    return 0.0, (RADIUS - lowest) * 1e3


def row(label: str, dt: float, solref: str) -> None:
    runs = np.array([drop(dt, solref, h) for h in HEIGHTS])
    e = runs[:, 0]
    print(f"{label:<44} {dt * 1e3:>7.3f} {solref:>22} {e.mean():>7.3f} ± {e.std():.3f} {runs[:, 1].max():>8.1f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calibrate", action="store_true", help="measure the damping ratio -> restitution table")
    ap.add_argument("--engines", action="store_true", help="the tasks' contacts in pybullet and MuJoCo")
    ap.add_argument("--inelastic", action="store_true", help="an inelastic contact's spring at the task step")
    ap.add_argument("--hop", action="store_true", help="a fast slide's hop against the friction's pull on the slip")
    args = ap.parse_args()
    if args.hop:
        hop()
        return
    if args.engines:
        engines()
        return
    if args.inelastic:
        inelastic()
        return
    dt = (1 / 240) / substeps(1 / 240)
    omega = STIFFNESS / dt
    print(f"{'setting':<44} {'dt ms':>7} {'solref':>22} {'restitution':>15} {'sink mm':>8}")
    if args.calibrate:
        for zeta in np.round(np.arange(0.0, 1.01, 0.1), 2):
            row(f"zeta {zeta}", dt, f"{-(omega**2):.6g} {-2 * zeta * omega:.6g}")
        return
    task_dt = 1 / 240
    row("MuJoCo's default contact, task step", task_dt, "0.02 1")
    row("undamped spring k=1e3, task step", task_dt, "-1000 0")
    row("undamped spring k=1e6, task step", task_dt, "-1e6 0")
    row("undamped spring k=1e6, 2 ms", 1 / 480, "-1e6 0")
    row("undamped spring k=1e6, 1/1200 s", 1 / 1200, "-1e6 0")
    row("undamped spring k=1e6, 1/2400 s", 1 / 2400, "-1e6 0")
    from phyplan.plugins.simulators.mujoco.contact import solref

    for e in (1.0, 0.8, 0.6, 0.4, 0.2, 0.0):
        k, b = solref(e, dt)
        row(f"chosen: e = {e} (omega*dt = {STIFFNESS})", dt, f"{k:.6g} {b:.6g}")
    friction()


SLIDE = """<mujoco><option timestep="{dt!r}" gravity="0 0 -9.8"/><worldbody>
  <geom name="table" type="box" size="4 4 0.1" pos="0 0 0.1" friction="{mu_table} 0 0" {pair_off}/>
  <body pos="-2 0 0.205"><freejoint/><inertial pos="0 0 0" mass="0.0025" diaginertia="1 1 1"/>
    <geom name="puck" type="cylinder" size="0.02 0.005" friction="{mu_puck} 0 0" {pair_off}/></body>
  </worldbody>{pairs}</mujoco>"""


def friction() -> None:
    """A puck (μ 0.5) sent at 2 m/s over a table (μ 0.4): MuJoCo's own rule against the pair with the product."""
    from phyplan.plugins.simulators.mujoco.contact import pair_attributes

    dt = (1 / 240) / substeps(1 / 240)

    class Body:
        def __init__(self, friction: float, restitution: float = 0.0):
            self.friction, self.restitution = friction, restitution

    attributes = " ".join(f'{k}="{v}"' for k, v in pair_attributes(Body(0.5), Body(0.4), dt).items())
    print(f"\n{'friction rule':<44} {'distance m':>10} {'v^2/(2 mu g)':>14} {'ratio':>7}")
    for label, pair_off, pairs, mu in (
        ("MuJoCo's own: max(0.5, 0.4)", "", "", 0.5),
        ("pair with the product 0.5 * 0.4 (chosen)", 'contype="0" conaffinity="0"',
         f'<contact><pair geom1="puck" geom2="table" {attributes}/></contact>', 0.2),
    ):  # fmt: skip
        m = mujoco.MjModel.from_xml_string(
            SLIDE.format(dt=dt, mu_table=0.4, mu_puck=0.5, pair_off=pair_off, pairs=pairs)
        )
        d = mujoco.MjData(m)
        d.qvel[0] = 2.0
        mujoco.mj_step(m, d, int(3.0 / dt))
        expected = 2.0**2 / (2 * 0.2 * G)
        print(f"{label:<44} {d.qpos[0] + 2:>10.3f} {expected:>14.3f} {(d.qpos[0] + 2) / expected:>7.3f}  (mu {mu})")


def land(step: float, spring: tuple[float, ...], speed: float) -> tuple[float, float]:
    """(rebound over impact speed, deepest sink in mm) of Slide's puck landing flat on a plane at ``speed``."""
    k, b, margin = spring[:3]
    puck = 'type="cylinder" size="0.02 0.005" mass="0.0025"'
    m, d = on_floor(step, 0.0051, puck, f'solref="{k!r} {b!r}" margin="{margin!r}"')
    d.qvel[2] = -speed
    rebound, lowest = 0.0, 1.0
    for i in range(int(1 / step)):
        mujoco.mj_step(m, d)
        lowest = min(lowest, d.qpos[2] - 0.005)
        rebound = max(rebound, d.qvel[2]) if i > 2 else rebound
    return rebound / speed, max(0.0, -lowest) * 1e3


def inelastic() -> None:
    """An inelastic contact at the task step: the critically damped spring of the elastic mapping against the chosen
    overdamped one (contact.resting), a puck landing at four speeds."""
    from phyplan.plugins.simulators.mujoco.contact import resting, solref

    step, speeds = 1 / 240, (0.05, 0.1, 0.3, 1.0)
    print(f"{'inelastic spring at 1/240 s':<40}" + "".join(f"{f'e, sink mm @ {v} m/s':>22}" for v in speeds))
    omega = STIFFNESS / step
    for label, spring in (
        ("critically damped, omega*dt = 0.45", (*solref(0.0, step), (1 / 9) * G / omega**2)),
        ("chosen: b*dt = 0.9, zeta = 1.5", resting(step, G)),
    ):
        cells = [land(step, spring, v) for v in speeds]
        print(f"{label:<40}" + "".join(f"{f'{e:.3f}, {sink:.2f}':>22}" for e, sink in cells))


def hop(pulls: tuple[float, ...] = (0.5, 0.2, 0.1, 0.05)) -> None:
    """A puck sent over a table (the physics test's slide): how high it rises above where it started (mm) and how far
    it slides over v²/(2μg), for friction pulls on the slip (b·dt of an inelastic pair's ``solreffriction``)."""
    import tempfile
    from pathlib import Path

    from phyplan.core import make_simulator
    from phyplan.plugins.simulators.mujoco import contact
    from phyplan.taskfile.task import load_task
    from tests.test_physics import SLIDE as SLIDE_TASK

    cases = ((0.15, 2.0), (0.3, 1.0), (0.3, 3.0), (0.45, 2.0), (0.45, 4.0))
    print(f"{'friction b*dt':<16}" + "".join(f"{f'mu {mu}, {v0} m/s':>20}" for mu, v0 in cases))
    chosen = contact.FRICTION_DAMPING
    with tempfile.TemporaryDirectory() as folder:
        tasks = []
        for mu, v0 in cases:
            path = Path(folder) / f"slide_{mu}_{v0}.yaml"
            path.write_text(SLIDE_TASK.format(mu=mu, v0=v0))
            tasks.append(load_task(path))
        try:
            for pull in pulls:
                contact.FRICTION_DAMPING = pull
                cells = []
                with make_simulator("mujoco") as sim:
                    for (mu, v0), task in zip(cases, tasks, strict=True):
                        o = sim.rollout(task, task.context(0, 0), [0.0])[0]
                        rise = (o.piece.positions[:, 2].max() - o.piece.positions[0, 2]) * 1e3
                        cells.append(f"{rise:.1f} mm, {(o.landing[0] + 2) / (v0**2 / (2 * mu * G)):.3f}")
                label = f"{pull}" + (" (chosen)" if pull == chosen else "")
                print(f"{label:<16}" + "".join(f"{c:>20}" for c in cells))
        finally:
            contact.FRICTION_DAMPING = chosen


def engines() -> None:
    """The strike, the slide and the bounce of the tasks, in pybullet and MuJoCo side by side."""
    import tempfile
    from pathlib import Path

    from phyplan.core import make_simulator
    from phyplan.taskfile.task import load_task
    from tests.test_physics import SLIDE as SLIDE_TASK  # the puck of the slide-distance check

    sims = [make_simulator("pybullet"), make_simulator("mujoco")]
    print(f"{'strike (phi 0.8)':<22} {'theta':>6}  " + "  ".join(f"{s.id + ' out/in':>15} {'vz m/s':>7}" for s in sims))
    for name in ("launch", "slide", "bridge"):
        task = load_task(name)
        ctx = task.context(0, 0)
        for theta in (0.3, 0.6, 1.0, 1.4):
            cells = []
            for sim in sims:
                o = sim.rollout(task, ctx, [0.8, theta, 0.8][: task.action_space.dim])[0]
                speed = np.linalg.norm(o.piece.velocities, axis=1)
                k = int(np.flatnonzero(speed > 0.05)[0])  # the first task step after the strike
                u = np.linalg.norm(o.tracks["pendulum"].velocities[k - 1])
                cells.append(f"{speed[k + 2] / u:>15.3f} {o.piece.velocities[k + 2, 2]:>+7.3f}")
            print(f"{name:<22} {theta:>6.1f}  " + "  ".join(cells))
    print(f"\n{'slide (mu, v0)':<29}" + "  ".join(f"{s.id + ' d/(v^2/2mu g)':>24}" for s in sims))
    with tempfile.TemporaryDirectory() as folder:
        for mu, v0 in ((0.15, 1.0), (0.3, 2.0), (0.45, 3.0)):
            path = Path(folder) / f"slide_{mu}_{v0}.yaml"
            path.write_text(SLIDE_TASK.format(mu=mu, v0=v0))
            task = load_task(path)
            ideal = v0**2 / (2 * mu * G)
            cells = [(s.rollout(task, task.context(0, 0), [0.0])[0].landing[0] + 2) / ideal for s in sims]
            print(f"{f'{mu}, {v0} m/s':<29}" + "  ".join(f"{c:>24.3f}" for c in cells))
    task = load_task("bounce")
    ctx = task.context(0, 0)
    columns = "  ".join(f"{s.id + ' out/in':>15} {'vz m/s':>7}" for s in sims)
    print(f"\n{'bounce (psi 0.3)':<22} {'height':>6}  {columns}")
    for height in (0.5, 1.0, 1.5):
        cells = []
        for sim in sims:
            track = sim.rollout(task, ctx, [0.3, height])[0].piece
            dt = np.diff(track.times)[:, None]
            jump = np.linalg.norm(np.diff(track.velocities, axis=0) - np.array([0, 0, -G]) * dt, axis=1)
            k = int(np.flatnonzero(jump > 0.05)[0])  # velocities[k]: the last before the impact
            after = track.velocities[k + 6] + np.array([0, 0, G]) * (track.times[k + 6] - track.times[k + 1])
            before = track.velocities[k] + np.array([0, 0, -G]) * (track.times[k + 1] - track.times[k])
            cells.append(f"{np.linalg.norm(after) / np.linalg.norm(before):>15.3f} {after[2]:>+7.3f}")
        print(f"{'bounce':<22} {height:>6.1f}  " + "  ".join(cells))
    for sim in sims:
        sim.close()


if __name__ == "__main__":
    main()

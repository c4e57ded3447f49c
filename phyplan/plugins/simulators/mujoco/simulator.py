"""The MuJoCo fine simulator: the task's scene as MJCF, stepped in MuJoCo until the piece lands.

A scene's model is compiled once for its template (everything but where the bodies stand, see
:class:`~.builders.Scene`) and reused: each rollout sets the bodies' poses and a fresh initial state, so an outcome
depends on (task, context, action) alone and the same inputs give bitwise identical outcomes in any process and any
order. A task step is split into MuJoCo substeps (:func:`~.contact.substeps`), run in MuJoCo's C rollout loop in
chunks; tracks are sampled at the task's step, and a landing contact is found at the substep where it happens.
"""

from __future__ import annotations

from collections import OrderedDict

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from phyplan.core.simulator import Simulator, Studio
from phyplan.core.task import Task
from phyplan.core.types import Context, LandingEvent, Outcome, Track
from phyplan.taskfile.scene import Placed, place

from .builders import Scene, scene
from .contact import substeps

_HINGE = mujoco.mjtJoint.mjJNT_HINGE
_FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS
#: task steps in each chunk of a rollout (a landing ends it within the chunk: what is simulated past it is wasted)
_CHUNK = 16


class Engine:
    """Compiled models by scene template (the latest few), and the rollout loop."""

    def __init__(self, cache: int = 16):
        self._models: OrderedDict[str, tuple[mujoco.MjModel, mujoco.MjData]] = OrderedDict()
        self._size = cache
        self.templates: dict = {}  # scene templates made so far (see builders.scene)

    def model(self, sc: Scene) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """The model of ``sc``'s template with ``sc``'s poses, and a data reset to its initial state."""
        hit = self._models.pop(sc.template, None)
        if hit is None:
            m = mujoco.MjModel.from_xml_string(sc.template)
            hit = (m, mujoco.MjData(m))
        self._models[sc.template] = hit
        while len(self._models) > self._size:
            self._models.popitem(last=False)
        m, d = hit
        for name, (pos, quat) in sc.poses.items():
            body = m.body(name).id
            m.body_pos[body], m.body_quat[body] = pos, quat
        mujoco.mj_resetData(m, d)
        return m, d

    def rollout(self, task: Task, placed: dict[str, Placed]) -> Outcome:
        """Step the scene as ``placed`` puts it until the piece touches a landing surface, comes to rest, or the
        time runs out."""
        spec = task.spec
        phys, scoring = spec.physics, spec.scoring
        sc = scene(task, placed, self.templates)
        m, d = self.model(sc)
        joints = [int(m.body(name).jntadr[0]) for name in sc.movers]
        for name, j in zip(sc.movers, joints, strict=True):  # the initial state
            p, q, v = placed[name], m.jnt_qposadr[j], m.jnt_dofadr[j]
            if m.jnt_type[j] == _HINGE:
                d.qpos[q], d.qvel[v] = p.angle, p.spin
            else:
                d.qpos[q : q + 7] = (*sc.poses[name][0], *sc.poses[name][1])
                d.qvel[v : v + 3] = p.velocity
        mujoco.mj_kinematics(m, d)
        hinges = {j: (d.xanchor[j].copy(), d.xaxis[j].copy(), d.xpos[m.jnt_bodyid[j]] - d.xanchor[j]) for j in joints
                  if m.jnt_type[j] == _HINGE}  # fmt: skip
        state = np.empty(mujoco.mj_stateSize(m, _FULL))
        mujoco.mj_getState(m, d, state, _FULL)

        n_sub = substeps(phys.timestep)
        n_max = round(phys.max_time / phys.timestep)
        need_rest = max(1, int(np.ceil(scoring.rest_time / phys.timestep - 1e-9)))
        v_piece = 1 + m.nq + m.jnt_dofadr[joints[0]]  # in a state: time, qpos, qvel, ...
        states = [state[None]]  # the state after every substep, chunk by chunk
        done = 0
        event, end, surface = LandingEvent.TIMEOUT, n_max * n_sub, None
        while done < n_max * n_sub:
            steps = min(_CHUNK * n_sub, n_max * n_sub - done)
            out, sensed = np.empty((1, steps, len(state))), np.empty((1, steps, m.nsensordata))
            mj_rollout.rollout([m], [d], np.ascontiguousarray(states[-1][-1:]), nstep=steps, skip_checks=True,
                               state=out, sensordata=sensed)  # fmt: skip
            states.append(out[0])
            done += steps
            touched = np.flatnonzero(sensed[0].any(axis=1)) if sensed.shape[-1] else np.empty(0, int)
            # rest: the piece's speed at each task step so far, below the rest speed for rest_time after it moved
            taken = np.concatenate(states)[::n_sub]
            speed = np.linalg.norm(taken[1:, v_piece : v_piece + 3], axis=1)
            rest = None
            if (speed > scoring.rest_speed).any():
                last_fast = np.maximum.accumulate(np.where(speed > scoring.rest_speed, np.arange(len(speed)), -1))
                still = np.flatnonzero((last_fast >= 0) & (np.arange(len(speed)) - last_fast >= need_rest))
                rest = int(still[0]) + 1 if len(still) else None  # a task step (1-based)
            contact = done - steps + int(touched[0]) + 1 if len(touched) else None  # a substep (1-based)
            if contact is not None and (rest is None or -(-contact // n_sub) <= rest):
                event, end = LandingEvent.CONTACT, contact
                surface = sc.surfaces[int(np.argmax(sensed[0, touched[0]] > 0))]
                break
            if rest is not None:
                event, end = LandingEvent.REST, rest * n_sub
                break

        every = np.concatenate(states)[: end + 1]
        rows = np.unique(np.append(np.arange(0, end + 1, n_sub), end))  # task steps, and the landing's substep
        sampled = every[rows]
        times = np.arange(len(rows)) * phys.timestep
        if end % n_sub:  # the landing, between two task steps
            times[-1] = end * m.opt.timestep
        tracks = {}
        for name, j in zip(sc.movers, joints, strict=True):
            if j in hinges:
                anchor, axis, r0 = hinges[j]
                angle = sampled[:, 1 + m.jnt_qposadr[j]] - placed[name].angle
                c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
                r = r0 * c + np.cross(axis, r0) * s + axis * (axis @ r0) * (1 - c)  # Rodrigues
                spin = sampled[:, 1 + m.nq + m.jnt_dofadr[j], None]
                tracks[name] = Track(times, anchor + r, spin * np.cross(axis, r))
            else:
                q, v = 1 + m.jnt_qposadr[j], 1 + m.nq + m.jnt_dofadr[j]
                tracks[name] = Track(times, sampled[:, q : q + 3].copy(), sampled[:, v : v + 3].copy())
        piece = tracks.pop(sc.movers[0])
        return Outcome(
            piece=piece,
            landing=tuple(float(x) for x in piece.positions[-1]),  # type: ignore[arg-type]
            event=event,
            time=float(times[-1]),
            surface=surface,
            tracks=tracks,
        )


class MujocoSimulator(Simulator):
    """The MuJoCo fine simulator (``mujoco`` on PyPI): the same scenes, actions, latents and landing events as the
    pybullet backend, with contact parameters mapped as docs/mujoco.md describes."""

    id = "mujoco"
    fidelity = "fine"

    def __init__(self) -> None:
        self._engine = Engine()

    def _rollout(self, task: Task, context: Context, actions: np.ndarray) -> list[Outcome]:
        return [self._engine.rollout(task, place(task, context, a)) for a in actions]

    def rollout_placed(self, task: Task, placed: dict[str, Placed]) -> Outcome:
        """One rollout of the scene as ``placed`` puts it (latents applied)."""
        return self._engine.rollout(task, placed)

    def mjcf(self, task: Task, context: Context, action: np.ndarray | None = None) -> str:
        """The MJCF of the scene for one action (None: as the task file places it), e.g. to open in MuJoCo's viewer."""
        if action is not None:
            action = task.check_actions(action)[0]
        return scene(task, place(task, context, action, need_latents=action is not None)).xml()

    def studio(self, task: Task) -> Studio:
        """The scene for cameras, drawn by MuJoCo's offscreen renderer (headless through EGL)."""
        from .studio import MujocoStudio

        return MujocoStudio(task)

    def close(self) -> None:
        self._engine = Engine()

"""The MuJoCo fine simulator: the task's scene as MJCF, stepped in MuJoCo until the piece lands.

A scene's model is compiled once for its template (everything but where the bodies stand, see
:class:`~.builders.Scene`) and reused: each rollout sets the bodies' poses and a fresh initial state, so an outcome
depends on (task, context, action) alone and the same inputs give bitwise identical outcomes in any process and any
order.

The rollout runs in MuJoCo's C rollout loop, in chunks, at one of two steps. It takes the task's step (as pybullet
does) while no *watched* pair needs more: watched are the elastic pairs and the piece's pairs with its landing
surfaces, each with a distance and a relative-velocity sensor (an inelastic contact of the piece that is not a
landing, such as a puck sliding on a table, stays at the task step: its spring is stable there). When such a
pair is in contact and moving, or closing fast enough to touch within :data:`REACH` task steps, the rollout splits
task steps into substeps
(:func:`~.contact.substeps`) and the elastic pairs get their stiff springs, so that a bounce is as clean as at
1/1200 s throughout; every other contact, and every contact at the task step, is the critically damped spring of
:func:`~.contact.resting`. A task step that takes a watched pair inside its surface is redone in substeps. Tracks
are sampled at the task's step; a landing contact is found at the substep where it happens. A chunk at the task
step is longer while the piece slows down steadily (sized to reach its rest), so a slide costs fewer C calls.
"""

from __future__ import annotations

import math
from collections import OrderedDict

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from phyplan.core.simulator import Simulator, Studio
from phyplan.core.task import Task
from phyplan.core.types import Context, LandingEvent, Outcome, Track
from phyplan.taskfile.scene import Placed, place

from .builders import Scene, scene
from .contact import gentle, resting, substeps

_HINGE = mujoco.mjtJoint.mjJNT_HINGE
_FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS
#: task steps in each chunk of a rollout, taken in substeps and at the task step (a landing or a change of step ends a
#: chunk early: what is simulated past it is wasted; a chunk is one C call, so a longer one costs less Python)
_FINE, _COARSE = 4, 24
#: the longest chunk at the task step: taken while the piece slows down steadily, sized to reach its rest in one
#: chunk, or at most three times as long as a plain one (a longer one is mostly wasted when the piece falls off an edge)
_LONG = 72
#: how many task steps ahead (at the pair's present relative speed) a watched pair switches the rollout to substeps
REACH = 3
_NONE = np.empty(0, dtype=np.intp)
_any = np.logical_or.reduce  # ndarray.any without its Python wrapper


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a`` × ``b`` for a vector ``a`` and a vector or rows of vectors ``b`` (np.cross costs ~30 µs a call)."""
    x, y, z = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a[1] * z - a[2] * y, a[2] * x - a[0] * z, a[0] * y - a[1] * x], axis=-1)


class Engine:
    """Compiled models by scene template (the latest few), and the rollout loop."""

    def __init__(self, cache: int = 16):
        self._models: OrderedDict[str, tuple] = OrderedDict()
        self._size = cache
        self.templates: dict = {}  # scene templates made so far (see builders.scene)
        self._roll = mj_rollout.Rollout(nthread=0)  # MuJoCo's rollout loop, on this thread

    def model(self, sc: Scene, step: float) -> tuple[mujoco.MjModel, mujoco.MjData, tuple[np.ndarray, ...], dict]:
        """The model of ``sc``'s template with ``sc``'s poses, a data reset to its initial state, its pairs'
        contact parameters at the substep and at the task ``step`` (see :meth:`_at`), and its body ids by name."""
        hit = self._models.pop(sc.template, None)
        if hit is None:
            m = mujoco.MjModel.from_xml_string(sc.template)
            fine = np.hstack([m.pair_solref, m.pair_margin[:, None], m.pair_solreffriction])
            coarse = np.tile(resting(step, -float(m.opt.gravity[2])), (len(fine), 1))
            hit = (m, mujoco.MjData(m), (fine, coarse), {m.body(i).name: i for i in range(m.nbody)})
        self._models[sc.template] = hit
        while len(self._models) > self._size:
            self._models.popitem(last=False)
        m, d, params, ids = hit
        for name, (pos, quat) in sc.poses.items():
            m.body_pos[ids[name]], m.body_quat[ids[name]] = pos, quat
        mujoco.mj_resetData(m, d)
        return m, d, params, ids

    @staticmethod
    def _at(m: mujoco.MjModel, timestep: float, params: np.ndarray) -> None:
        """Set the step and the pairs' contact parameters (solref, margin, solreffriction) for it."""
        m.opt.timestep = timestep
        m.pair_solref[:], m.pair_margin[:], m.pair_solreffriction[:] = params[:, :2], params[:, 2], params[:, 3:]

    @staticmethod
    def _busy(sensed: np.ndarray, n_land: int, bouncy: np.ndarray, slow: float, limit: np.ndarray, reach: float,
              h: float) -> tuple:  # fmt: skip
        """Per sensed row (one every ``h`` s): whether a watched pair needs the substep, and whether such a pair
        is inside its surface.

        A pair needs it when its bodies move relative to each other faster than ``slow`` and it is closing so fast
        that it would touch (or sink deeper) within ``reach`` s (:data:`REACH` task steps), faster than its
        ``limit`` (an elastic (``bouncy``) pair's is ``slow``, an inelastic one's :func:`~.contact.gentle`); or, for
        an elastic pair, when it is in contact: its bounce takes the stiff spring from start to end. The closing
        speed is the distance's change since the row before (the first row: the relative speed). Rows hold the
        landing contact sensors, then a distance and a relative velocity per watched pair."""
        watched = len(bouncy)
        dist = sensed[:, n_land : n_land + watched]
        v = sensed[:, n_land + watched :].reshape(len(sensed), watched, 3)
        speed = np.sqrt(np.einsum("ijk,ijk->ij", v, v))
        closing = np.empty_like(speed)  # the same arithmetic as stacking the first speed on the differences over h
        closing[0] = speed[0]
        np.subtract(dist[:-1], dist[1:], out=closing[1:])
        closing[1:] /= h
        inside = dist < 0
        moving = (speed > slow) & ((bouncy & inside) | ((closing > limit) & (dist < reach * closing)))
        return _any(moving, axis=1), _any(moving & inside, axis=1)

    @staticmethod
    def _to_rest(v: np.ndarray, slow: float, need_rest: int) -> int:
        """The next chunk's length at the task step, after a chunk whose piece velocities were ``v``: if the piece
        slowed down over it, the steps until its speed reaches ``slow`` at that rate and stays there ``need_rest``
        steps (between :data:`_COARSE` and :data:`_LONG`); otherwise :data:`_COARSE`. It only sizes the chunk: a
        step that needs substeps or lands still ends the chunk where it happens."""
        if len(v) < 2:
            return _COARSE
        first, last = math.sqrt(v[0].dot(v[0])), math.sqrt(v[-1].dot(v[-1]))  # as np.linalg.norm, without its checks
        if not last < first or last <= slow:
            return _COARSE
        steps = (last - slow) / ((first - last) / (len(v) - 1)) + need_rest + 1
        return int(min(max(steps, _COARSE), _LONG))

    def rollout(self, task: Task, placed: dict[str, Placed]) -> Outcome:
        """Step the scene as ``placed`` puts it until the piece touches a landing surface, comes to rest, or the
        time runs out."""
        spec = task.spec
        phys, scoring = spec.physics, spec.scoring
        sc = scene(task, placed, self.templates)
        m, d, (fine_at, coarse_at), ids = self.model(sc, spec.physics.timestep)
        joints = [int(m.body_jntadr[ids[name]]) for name in sc.movers]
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

        n_sub, step = substeps(phys.timestep), phys.timestep
        n_max = round(phys.max_time / step)
        need_rest = max(1, int(np.ceil(scoring.rest_time / step - 1e-9)))
        v_piece = 1 + m.nq + m.jnt_dofadr[joints[0]]  # in a state: time, qpos, qvel, ...
        n_land, watched, slow = len(sc.surfaces), np.array(sc.watched, dtype=bool), scoring.rest_speed
        limit, reach = np.where(watched, slow, gentle(step)), REACH * step  # a watched pair's closing speeds
        rows = [state[None]]  # the states at every task step, in chunks
        n_rows = 1
        last_fast = -1  # the last task step at which the piece moved faster than the rest speed
        event, landing, surface = LandingEvent.TIMEOUT, None, None
        fine = False
        if len(watched):  # does the initial state need the substep?
            mujoco.mj_forward(m, d)
            fine = bool(self._busy(d.sensordata[None], n_land, watched, slow, limit, reach, step)[0][0])
        mode = None  # the step the model is set for (True: the substep)
        coarse = _COARSE  # the next chunk's length at the task step
        while n_rows <= n_max:
            done = n_rows - 1
            k = min(_FINE if fine else coarse, n_max - done)
            n = k * n_sub if fine else k
            # one step more than the chunk: its sensors say which step the chunk's last state needs
            if mode is not fine:
                self._at(m, step / n_sub if fine else step, fine_at if fine else coarse_at)
                mode = fine
            out, sensed = np.empty((1, n + 1, len(state))), np.empty((1, n + 1, m.nsensordata))
            self._roll.rollout([m], [d], np.ascontiguousarray(rows[-1][-1:]), nstep=n + 1, skip_checks=True,
                               state=out, sensordata=sensed)  # fmt: skip
            out, sensed = out[0], sensed[0]  # sensed[i]: the sensors at the state before step i
            was = fine
            if len(watched):
                busy, inside = self._busy(sensed, n_land, watched, slow, limit, reach, m.opt.timestep)
                if fine:  # back to task steps at the first task step after which no watched pair needs substeps
                    free = np.flatnonzero(~busy[n_sub::n_sub])
                    if len(free):
                        n, fine = (int(free[0]) + 1) * n_sub, False
                else:  # task steps until a watched pair needs substeps
                    close = np.flatnonzero(busy[1:])
                    if len(close):
                        n, fine = int(close[0]) + 1, True
                        if inside[n]:  # it came inside in one task step: redo that step in substeps
                            n -= 1
            landed = sensed[:n, :n_land]
            touched = np.flatnonzero(_any(landed, axis=1)) if _any(landed, axis=None) else _NONE
            taken = out[n_sub - 1 : n : n_sub] if was else out[:n]  # the new task steps
            v = taken[:, v_piece : v_piece + 3]
            moving = np.einsum("ij,ij->i", v, v) > slow * slow
            rest = None
            if moving.all():  # the common case: the piece moved at every new step
                last = done + len(taken) if len(taken) else last_fast
            else:
                index = np.arange(done + 1, done + 1 + len(taken))  # their task steps (1-based)
                fast = np.maximum.accumulate(np.where(moving, index, last_fast))
                still = np.flatnonzero((fast >= 0) & (index - fast >= need_rest))
                rest = int(index[still[0]]) if len(still) else None
                last = int(fast[-1])
            if len(touched):  # the landing: the state after the step at which the contact was found
                at = int(touched[0])
                contact = done + (at // n_sub + 1 if was else at + 1)  # its task step (1-based, rounded up)
                if rest is None or contact <= rest:
                    event, surface = LandingEvent.CONTACT, sc.surfaces[int(np.argmax(sensed[at, :n_land] > 0))]
                    rows.append(taken[: contact - done - 1])
                    landing = (out[at], done + ((at + 1) / n_sub if was else at + 1))
                    break
            if rest is not None:
                event = LandingEvent.REST
                rows.append(taken[: rest - done])
                break
            if len(taken):  # none when the chunk's first step is redone in substeps
                rows.append(taken)
                n_rows += len(taken)
            last_fast = last
            coarse = _COARSE if was or fine else self._to_rest(v, slow, need_rest)

        sampled = np.concatenate(rows)
        times = np.arange(len(sampled)) * step
        if landing is not None:  # the landing's state, between two task steps or at one
            sampled = np.concatenate([sampled, landing[0][None]])
            times = np.append(times, landing[1] * step)
        tracks = {}
        for name, j in zip(sc.movers, joints, strict=True):
            if j in hinges:
                anchor, axis, r0 = hinges[j]
                angle = sampled[:, 1 + m.jnt_qposadr[j]] - placed[name].angle
                c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
                r = r0 * c + _cross(axis, r0) * s + axis * (axis @ r0) * (1 - c)  # Rodrigues
                spin = sampled[:, 1 + m.nq + m.jnt_dofadr[j], None]
                tracks[name] = Track(times, anchor + r, spin * _cross(axis, r))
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

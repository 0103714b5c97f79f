"""Simulating a grasp scene for many contact damping ratios, and choosing the label frame.

All candidates of one search run together through ``mujoco.rollout`` (the stepping loop in C, no
Python per step). States are recorded after every step so that the label frame can be read out
afterwards by restoring its state, without simulating again.

State indexing: ``states[k, i]`` is candidate ``k`` after ``i`` steps (``i = 0`` is the initial
pose). The acceleration at state ``i`` is ``(qvel[i + 1] - qvel[i]) / dt``: with MuJoCo's
semi-implicit Euler step this is exactly the second difference of the position,
``(x[i + 1] - 2 x[i] + x[i - 1]) / dt^2``, and it is produced by the contact forces computed at
state ``i`` (what the read-out recomputes with ``mj_forward``).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from forcegrasp.model.labelling.scene import Scene, _mujoco

STATE_SPEC_NAME = "mjSTATE_FULLPHYSICS"


@dataclass
class Rollouts:
    """Trajectories of one scene under several damping ratios.

    Attributes:
        dampratios: (K,) the solref damping ratio of each candidate.
        states: (K, T + 1, S) MuJoCo full-physics states, state 0 the initial one; rows past
            ``n_steps_run[k]`` repeat the last simulated state (candidate stopped early).
        n_steps_run: (K,) steps actually simulated per candidate.
        displacement_m: (K, T + 1) distance of the object's centre of mass from its start, metres.
        stopped: (K,) whether the candidate was stopped early (moved past the early-stop distance).
    """

    dampratios: np.ndarray
    states: np.ndarray
    n_steps_run: np.ndarray
    displacement_m: np.ndarray
    stopped: np.ndarray

    @property
    def final_displacement_m(self) -> np.ndarray:
        """(K,) displacement at the last simulated step, metres."""
        k = np.arange(len(self.dampratios))
        return self.displacement_m[k, self.n_steps_run]

    @property
    def max_displacement_m(self) -> np.ndarray:
        """(K,) largest displacement over the simulated steps, metres."""
        return self.displacement_m.max(axis=1)


def _state_spec(mujoco) -> int:
    return int(getattr(mujoco.mjtState, STATE_SPEC_NAME))


def initial_state(scene: Scene) -> np.ndarray:
    """(S,) the scene's initial full-physics state (object at its canonical pose, at rest)."""
    mujoco = _mujoco()
    data = mujoco.MjData(scene.model)
    spec = _state_spec(mujoco)
    state = np.zeros(mujoco.mj_stateSize(scene.model, spec))
    mujoco.mj_getState(scene.model, data, state, spec)
    return state


def model_with_dampratio(scene: Scene, dampratio: float):
    """A copy of the scene's model with every geom's solref damping ratio set to ``dampratio``."""
    m = copy.copy(scene.model)
    m.geom_solref[:, 1] = float(dampratio)
    return m


def peak_displacements(
    scene: Scene,
    gravities_mps2: np.ndarray,
    duration_s: float,
    stop_cm: float,
    chunk_steps: int = 100,
) -> np.ndarray:
    """Hold tests: the scene from its initial state under each gravity vector (K, 3) m/s^2, all at
    once through ``mujoco.rollout``, in chunks of ``chunk_steps``. A run stops once its object has
    moved ``stop_cm`` (centimetres) from the start. Returns (K,) the largest displacement of the object's position
    seen (metres; a stopped run reports the value it was stopped at).

    Raises FloatingPointError on a non-finite state; MuJoCo's own errors pass through."""
    mujoco = _mujoco()
    from mujoco import rollout

    g = np.asarray(gravities_mps2, dtype=np.float64).reshape(-1, 3)
    models = []
    for gk in g:
        m = copy.copy(scene.model)
        m.opt.gravity[:] = gk
        models.append(m)
    data = mujoco.MjData(scene.model)
    s0 = initial_state(scene)
    pos = slice(1 + scene.object_qpos_adr, 1 + scene.object_qpos_adr + 3)
    x0 = s0[pos].copy()
    n_steps = int(round(duration_s / float(scene.model.opt.timestep)))
    peak = np.zeros(len(models))
    state = np.repeat(s0[None], len(models), axis=0)
    alive = np.arange(len(models))
    t = 0
    while t < n_steps and alive.size:
        n = min(chunk_steps, n_steps - t)
        out, _ = rollout.rollout([models[i] for i in alive], data, state[alive], nstep=n)
        disp = np.linalg.norm(out[:, :, pos] - x0, axis=-1)  # (alive, n), metres
        if not np.isfinite(disp).all():
            raise FloatingPointError("non-finite object state")
        peak[alive] = np.maximum(peak[alive], disp.max(axis=1))
        state[alive] = out[:, -1]
        t += n
        alive = alive[peak[alive] * 100.0 < stop_cm]
    return peak


def simulate(
    scene: Scene,
    dampratios: np.ndarray,
    n_steps: int,
    early_stop_m: float | None = None,
    chunk_steps: int = 50,
) -> Rollouts:
    """Simulate the scene ``n_steps`` steps for each damping ratio.

    Args:
        scene: the compiled grasp scene.
        dampratios: (K,) solref damping ratios, > 0.
        n_steps: steps per candidate.
        early_stop_m: stop a candidate once its displacement passes this (metres); ``None`` never.
        chunk_steps: steps between early-stop checks (with ``early_stop_m`` set).

    Returns:
        ``Rollouts`` with (K, n_steps + 1, S) states.
    """
    mujoco = _mujoco()
    from mujoco import rollout

    ratios = np.asarray(dampratios, dtype=np.float64).reshape(-1)
    if ratios.size == 0 or np.any(~np.isfinite(ratios)) or np.any(ratios <= 0):
        raise ValueError("damping ratios must be positive finite numbers")
    k = len(ratios)
    models = [model_with_dampratio(scene, r) for r in ratios]
    data = mujoco.MjData(scene.model)
    s0 = initial_state(scene)
    states = np.empty((k, n_steps + 1, s0.size))
    states[:, 0] = s0
    done = np.zeros(k, dtype=np.int64)
    stopped = np.zeros(k, dtype=bool)
    alive = np.arange(k)
    chunk = n_steps if early_stop_m is None else max(1, int(chunk_steps))
    # Position of the free joint's translation inside the state vector: (time, qpos, ...).
    pos_slice = slice(1 + scene.object_qpos_adr, 1 + scene.object_qpos_adr + 3)
    x0 = s0[pos_slice]
    t = 0
    while t < n_steps and alive.size:
        n = min(chunk, n_steps - t)
        out, _ = rollout.rollout(
            [models[i] for i in alive], data, states[alive, t], nstep=n, skip_checks=False
        )
        states[alive, t + 1 : t + 1 + n] = out
        t += n
        done[alive] = t
        if early_stop_m is not None:
            disp = np.linalg.norm(out[:, :, pos_slice] - x0, axis=-1).max(axis=1)
            gone = disp > early_stop_m
            stopped[alive[gone]] = True
            alive = alive[~gone]
    for i in np.flatnonzero(done < n_steps):  # pad stopped candidates with their last state
        states[i, done[i] + 1 :] = states[i, done[i]]
    displacement = np.linalg.norm(states[:, :, pos_slice] - x0, axis=-1)
    return Rollouts(
        dampratios=ratios,
        states=states,
        n_steps_run=done,
        displacement_m=displacement,
        stopped=stopped,
    )


def accelerations(scene: Scene, states: np.ndarray, n_steps_run: int | None = None) -> np.ndarray:
    """Acceleration magnitude at each state of one trajectory, m/s^2.

    ``|a| + r |alpha|``: the linear acceleration of the centre of mass plus the angular
    acceleration times the object's radius ``r`` (the largest tangential acceleration of a point of
    the object), so that a spinning object does not count as at rest.

    Args:
        scene: the scene (for the joint addresses, timestep and radius).
        states: (T + 1, S) one candidate's states.
        n_steps_run: steps simulated; states past it are padding.

    Returns:
        (T,) acceleration at states 0..T-1 (state i -> i + 1), m/s^2.
    """
    nq = scene.model.nq
    dt = float(scene.model.opt.timestep)
    # Full-physics state layout: time (1), qpos (nq), qvel (nv), ...
    v0 = 1 + nq + scene.object_qvel_adr
    qvel = states[:, v0 : v0 + 6]
    acc = np.diff(qvel, axis=0) / dt  # (T, 6)
    # Linear part of a free joint's qvel is in the world frame, angular in the body frame; the norms
    # are frame-independent.
    mag = np.linalg.norm(acc[:, :3], axis=1) + scene.object_radius_m * np.linalg.norm(
        acc[:, 3:], axis=1
    )
    if n_steps_run is not None and n_steps_run < len(mag):
        mag = mag[:n_steps_run]
    return mag


def label_step(
    scene: Scene,
    states: np.ndarray,
    displacement_m: np.ndarray,
    n_steps_run: int,
    window_m: float,
) -> int:
    """The label frame of one trajectory: the state of least acceleration inside the window.

    The window is the paper's "within a certain displacement threshold": the states before the
    object's displacement first passes ``window_m`` (1 cm); the whole run when it never does.

    Args:
        scene: the scene.
        states: (T + 1, S) the candidate's states.
        displacement_m: (T + 1,) its displacement, metres.
        n_steps_run: steps simulated.
        window_m: window threshold, metres.

    Returns:
        index ``i`` into ``states`` (0 <= i < n_steps_run).
    """
    acc = accelerations(scene, states, n_steps_run)
    passed = np.flatnonzero(displacement_m[: n_steps_run + 1] > window_m)
    end = int(passed[0]) if passed.size else len(acc)
    end = max(1, min(end, len(acc)))
    return int(np.argmin(acc[:end]))

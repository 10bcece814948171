"""A differential-drive robot in the MuJoCo physics engine (optional extra ``mujoco``).

The same control as ``diff-drive``: ``ndim`` curvatures in rad/m, each held for
``segment_length`` metres. Why curvatures and not wheel speeds: every heuristic, world,
scenario and searcher of the paper's robot then works unchanged, the grid means the same
thing on both robots, and a plan found on one model can be driven on the other (the closed
loop's ``plant``, harness/engine/drive.py), which is the comparison this plugin exists for.
A curvature k is turned into wheel-speed set points at the commanded speed v,

    omega_left = v (1 - k track / 2) / r,   omega_right = v (1 + k track / 2) / r,

held for ``segment_length / v`` seconds; velocity servos (gain ``kv``, torque limit
``torque``) drive the wheels and the robot moves only through the wheels' contact friction
with the floor. What the physics adds to the exact arcs: the wheels' and chassis' inertia
(a turn starts late), the servos' lag and the wheels' sink into the soft contact.

The model (MJCF, :func:`mjcf`): a chassis on a free joint (mass ``mass``, centre of mass
5 cm behind the wheel axle, so the caster carries about a third of the chassis' weight and
the chassis never rocks between wheels and caster), two driven wheels (spheres of radius
``wheel_radius``, ``track`` apart, friction ``friction``), and a frictionless caster
(condim 1) 0.15 m behind the axle, on a floor plane. The default torque limit, 0.4 N m (8 N
at the rim), is below a wheel's traction (about 8.5 N of friction at friction 1), so the
wheels never spin: stronger servos (kv 1, 1 N m) spin them at every turn's start, which
20 ms steps resolve badly (25-70 mm from the same model at 5 ms after 1.2 m).

What a physics step costs, and what was cut (model version 2; measured in
benchmarks/bench_rollouts.py): the step is 20 ms, not 10 (60 steps for the 1.2 m
look-ahead, not 120), checked against the same model at 5 ms (at most 7.5 mm apart after
1.2 m, tests/builtins/test_mujoco_drive.py); the only contacts are the three explicit
``<pair>``s wheel-floor and caster-floor (every geom has contype 0, so the broad phase finds
nothing to test and the chassis box never touches the floor); the midphase, parent
filtering and island discovery are disabled (one body tree, three contacts: nothing to
prune or split). Spheres, not cylinders, touch the floor: one contact per wheel instead of
up to four, the same rolling on a flat floor. The friction cone is elliptic: a pyramidal
one has its facets along the world's axes, so the robot would drive slightly differently at
every heading (64 um after 1.2 m), and the start pose would not be a pure rotation.

State: a rollout starts from the full physics state (mjSTATE_FULLPHYSICS: positions,
velocities, actuator state), not from a pose. The first start is the robot driving straight
at speed v, settled (:func:`_cruise`: 2 s ramped up from rest, then placed at the world's
start pose), so no plan pays for accelerating from rest; the closed loop's ``advance`` keeps
the whole state, velocities included. Setting ``start`` to a pose (x, y, heading) places the
cruising robot there (what a plant does to its planning model: see harness/engine/drive.py).

Rollouts: batched through ``mujoco.rollout.rollout`` from the current state, single-threaded
(the suite runs one worker per core), in chunks of 512 rows written in place into one
output array (its state is 18 floats per step per row). The chassis position at every
physics step (``timestep`` 0.02 s at 1 m/s: 2 cm) and ``sub - 1`` points evenly between
consecutive steps (4 chords a step by default; a chord is within k h^2 / 8 = 0.1 mm of the
path at the largest curvature) give points 5 mm apart like ``diff-drive``'s, so Eq. 3 sees
the same sampling. ``travel`` is the commanded distance (v t, the same for every row: what
Eq. 3's L - d_travel rewards is how far the plan is meant to take the robot; the distance
the chassis actually covered is in ``extras["travel"]``).

Walls are scored, not collided: the MJCF has only the floor, and path-clearance reads the
world's distance field along the path, as for ``diff-drive``. Collision geometry built from
every corridor's walls would make one model per world instance and only change what happens
after a contact, which the closed loop already ends at; scoring keeps the two robots'
numbers comparable (the same walls, the same Eq. 3).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from harness import Rollout, hookimpl

VERSION = "2"
INSTALL_HINT = "mujoco-drive needs MuJoCo; install it with: pip install 'hillbench[mujoco]'"
_CHUNK = 512  # rows per mujoco.rollout call: bounds its (rows, steps, 18) state output
COM_X = -0.05  # the chassis' centre of mass, m ahead of the axle: the caster carries a third
SPACING = 0.005  # largest distance (m) between path points, diff-drive's default

MJCF = """
<mujoco model="hillbench-diff-drive">
  <option timestep="{timestep}" integrator="implicitfast" cone="elliptic">
    <flag midphase="disable" filterparent="disable" island="disable"/>
  </option>
  <default><geom contype="0" conaffinity="0"/></default>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1"/>
    <body name="chassis" pos="0 0 {wheel_radius}">
      <freejoint name="chassis"/>
      <inertial pos="{com_x} 0 0" mass="{mass}" diaginertia="{ixx} {iyy} {izz}"/>
      <geom name="body" type="box" size="0.1 {half_body} 0.03" pos="-0.05 0 0.02"
            rgba="0.3 0.5 0.8 1"/>
      <geom name="caster" type="sphere" size="{caster}" pos="-0.15 0 {caster_z}"/>
      <body name="left" pos="0 {half_track} 0">
        <joint name="left" type="hinge" axis="0 1 0" armature="0.005"/>
        <inertial pos="0 0 0" mass="0.2" diaginertia="0.00013 0.00025 0.00013"/>
        <geom name="left" type="sphere" size="{wheel_radius}"/>
      </body>
      <body name="right" pos="0 -{half_track} 0">
        <joint name="right" type="hinge" axis="0 1 0" armature="0.005"/>
        <inertial pos="0 0 0" mass="0.2" diaginertia="0.00013 0.00025 0.00013"/>
        <geom name="right" type="sphere" size="{wheel_radius}"/>
      </body>
    </body>
  </worldbody>
  <contact>
    <pair geom1="left" geom2="floor" condim="3" friction="{friction} {friction} 0 0 0"/>
    <pair geom1="right" geom2="floor" condim="3" friction="{friction} {friction} 0 0 0"/>
    <pair geom1="caster" geom2="floor" condim="1"/>
  </contact>
  <actuator>
    <velocity joint="left" kv="{kv}" forcelimited="true" forcerange="-{torque} {torque}"/>
    <velocity joint="right" kv="{kv}" forcelimited="true" forcerange="-{torque} {torque}"/>
  </actuator>
</mujoco>
"""


def _mujoco():
    """The ``mujoco`` module, or an ImportError naming the extra."""
    try:
        import mujoco
        import mujoco.rollout  # noqa: F401
    except ImportError as err:
        raise ImportError(INSTALL_HINT) from err
    return mujoco


def mjcf(
    *,
    timestep: float,
    wheel_radius: float,
    track: float,
    mass: float,
    friction: float,
    kv: float,
    torque: float,
) -> str:
    """The robot's MJCF for these parameters (what :class:`MujocoDrive` loads)."""
    # a box of the chassis' mass, 0.2 x 0.16 x 0.06 m, for the inertia (about its centre)
    ixx = mass * (0.16**2 + 0.06**2) / 12
    iyy = mass * (0.2**2 + 0.06**2) / 12
    izz = mass * (0.2**2 + 0.16**2) / 12
    caster = min(0.02, wheel_radius)
    return MJCF.format(
        timestep=repr(timestep),
        wheel_radius=repr(wheel_radius),
        half_track=repr(track / 2),
        half_body=repr(max(0.02, track / 2 - 0.02)),
        mass=repr(mass),
        ixx=repr(ixx),
        iyy=repr(iyy),
        izz=repr(izz),
        friction=repr(friction),
        kv=repr(kv),
        torque=repr(torque),
        caster=repr(caster),
        caster_z=repr(-(wheel_radius - caster)),
        com_x=repr(COM_X),
    )


@functools.lru_cache(maxsize=8)
def _model(xml: str):
    """The compiled model of one MJCF text (shared by every simulator of the process; a
    model is only read by rollouts)."""
    return _mujoco().MjModel.from_xml_string(xml)


@functools.lru_cache(maxsize=8)
def _cruise(xml: str, speed: float, wheel_radius: float) -> np.ndarray:
    """The full physics state of the robot cruising straight along +x at ``speed``, settled:
    2 s from rest with the wheel set points ramped up over the first 0.7 s."""
    mujoco = _mujoco()
    model = _model(xml)
    data = mujoco.MjData(model)
    omega = speed / wheel_radius
    for _ in range(int(round(2.0 / model.opt.timestep))):
        data.ctrl[:] = omega * min(1.0, data.time / 0.7)
        mujoco.mj_step(model, data)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, state, spec)
    state[0] = 0.0  # time
    state[1] = 0.0  # x
    return state


def _yaw(q: np.ndarray) -> np.ndarray:
    """Heading (rotation about z) of unit quaternions ``(..., 4)`` (w, x, y, z)."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class MujocoDrive:
    """Differential drive in MuJoCo: ndim curvatures held for segment_length metres each.

    Options:
      segment_length (0.3): metres of commanded travel per control dimension.
      speed (1.0): commanded forward speed, m/s.
      timestep (0.02): physics step, s; segment_length / (speed * timestep) must be a whole
        number of steps (15 by default).
      wheel_radius (0.05), track (0.2): wheel radius and the distance between the wheels, m.
      mass (2.0): chassis mass, kg (each wheel 0.2 kg).
      friction (1.0): wheel-floor sliding friction coefficient.
      kv (0.5): wheel velocity servo gain, N m s/rad; torque (0.4): its torque limit, N m.

    ``start`` is the pose (x, y, heading) of the current state; ``advance`` drives a plan's
    first segments and keeps the whole physics state. Rollout: ``positions`` (b, m, 2),
    ``headings`` (b, m), ``travel`` (m,) commanded, with m = 1 + ndim * steps * sub (point 0
    the start; sub = ceil(speed * timestep / 5 mm) points a step); ``extras["travel"]``
    (b, m) the distance the chassis actually covered.
    """

    version = VERSION

    def __init__(
        self,
        space,
        world=None,
        *,
        segment_length: float = 0.3,
        speed: float = 1.0,
        timestep: float = 0.02,
        wheel_radius: float = 0.05,
        track: float = 0.2,
        mass: float = 2.0,
        friction: float = 1.0,
        kv: float = 0.5,
        torque: float = 0.4,
    ) -> None:
        mujoco = _mujoco()
        for name, value in (
            ("segment_length", segment_length),
            ("speed", speed),
            ("timestep", timestep),
            ("wheel_radius", wheel_radius),
            ("track", track),
            ("mass", mass),
            ("friction", friction),
            ("kv", kv),
            ("torque", torque),
        ):
            number = isinstance(value, int | float) and not isinstance(value, bool)
            if not (number and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a number > 0, got {value!r}")
        steps = float(segment_length) / (float(speed) * float(timestep))
        if abs(steps - round(steps)) > 1e-9 or round(steps) < 1:
            raise ValueError(
                f"segment_length / (speed * timestep) must be a whole number of physics steps, "
                f"got {steps:g}; e.g. timestep = {segment_length / speed / 30:g} for 30 steps"
            )
        self.space = space
        self.ndim = space.ndim
        self.segment_length = float(segment_length)
        self.speed = float(speed)
        self.wheel_radius = float(wheel_radius)
        self.track = float(track)
        self.steps = int(round(steps))  # physics steps per segment
        self.xml = mjcf(
            timestep=float(timestep),
            wheel_radius=self.wheel_radius,
            track=self.track,
            mass=float(mass),
            friction=float(friction),
            kv=float(kv),
            torque=float(torque),
        )
        self._mj = mujoco
        self.model = _model(self.xml)
        self.timestep = float(self.model.opt.timestep)
        self._data = mujoco.MjData(self.model)
        self._cruise = _cruise(self.xml, self.speed, self.wheel_radius)
        nq = self.model.nq
        self._qpos = 1  # mjSTATE_FULLPHYSICS starts with time, then qpos
        self._qvel = 1 + nq
        # points: every physics step cut into `sub` equal chords, at most SPACING long
        self.sub = max(1, math.ceil(self.speed * self.timestep / SPACING - 1e-9))
        self.n_points = 1 + self.sub * self.ndim * self.steps
        self.travel = np.arange(self.n_points) * (self.speed * self.timestep / self.sub)
        start = getattr(world, "start", None) if world is not None else None
        pose = tuple(float(v) for v in (start if start is not None else (0.0, 0.0, 0.0)))
        if len(pose) != 3:
            raise ValueError(f"world.start must be (x, y, heading), got {start!r}")
        self.start = pose

    # ---- the state

    @property
    def start(self) -> tuple[float, float, float]:
        """The pose (x, y, heading) of the current physics state."""
        return self._pose

    @start.setter
    def start(self, pose) -> None:
        """Place the cruising robot (:func:`_cruise`) at ``pose`` (x, y, heading)."""
        x, y, heading = (float(v) for v in pose)
        state = self._cruise.copy()
        q = state[self._qpos + 3 : self._qpos + 7]
        half = 0.5 * heading
        yaw = np.array([math.cos(half), 0.0, 0.0, math.sin(half)])
        state[self._qpos : self._qpos + 2] = (x, y)
        state[self._qpos + 3 : self._qpos + 7] = _quat_mul(yaw, q)
        # a free joint's linear velocity is in the world frame (its angular one is local)
        vx, vy = state[self._qvel], state[self._qvel + 1]
        c, s = math.cos(heading), math.sin(heading)
        state[self._qvel : self._qvel + 2] = (c * vx - s * vy, s * vx + c * vy)
        self._set_state(state, heading)

    def _set_state(self, state: np.ndarray, heading: float) -> None:
        self._state = state
        self._pose = (
            float(state[self._qpos]),
            float(state[self._qpos + 1]),
            float(heading),
        )

    @property
    def length(self) -> float:
        """Commanded path length: ndim * segment_length."""
        return self.ndim * self.segment_length

    # ---- rollouts

    def wheel_speeds(self, controls: np.ndarray) -> np.ndarray:
        """Wheel set points (left, right) in rad/s for curvatures ``(b, ndim)``: (b, ndim, 2)."""
        k = np.asarray(controls, dtype=np.float64)
        base = self.speed / self.wheel_radius
        half = 0.5 * self.track
        return np.stack([base * (1.0 - k * half), base * (1.0 + k * half)], axis=-1)

    def _simulate(self, controls: np.ndarray) -> np.ndarray:
        """Physics states ``(b, ndim * steps, nstate)`` after every step from the current one."""
        wheels = np.repeat(self.wheel_speeds(controls), self.steps, axis=1)
        init = self._state[None, :]
        warm = np.zeros((1, self.model.nv))  # every row starts alike, whatever ran before
        out = np.empty((len(controls), wheels.shape[1], len(self._state)))
        for lo in range(0, len(controls), _CHUNK):
            self._mj.rollout.rollout(
                self.model,
                self._data,
                init,
                np.ascontiguousarray(wheels[lo : lo + _CHUNK]),
                initial_warmstart=warm,
                state=out[lo : lo + _CHUNK],  # written in place: no copy of the chunks
            )
        return out

    def _path(self, states: np.ndarray, upto: int | None = None):
        """Points (b, m, 2), headings (b, m) of states ``(b, n, nstate)`` from the start:
        every step, and ``sub - 1`` points evenly between consecutive steps."""
        b = len(states)
        n = states.shape[1] if upto is None else upto
        qp = self._qpos
        xy = np.empty((b, n + 1, 2))
        xy[:, 0] = self._pose[:2]
        xy[:, 1:] = states[:, :n, qp : qp + 2]
        yaw = np.empty((b, n + 1))
        yaw[:, 0] = self._pose[2]
        yaw[:, 1:] = _yaw(states[:, :n, qp + 3 : qp + 7])
        yaw = np.unwrap(yaw, axis=1)  # continuous from the start heading
        sub = self.sub
        frac = np.arange(sub) / sub  # where the points of one step lie between its ends
        pos = np.empty((b, sub * n + 1, 2))
        head = np.empty((b, sub * n + 1))
        pos[:, -1], head[:, -1] = xy[:, -1], yaw[:, -1]
        pos[:, :-1] = (
            xy[:, :-1, None] + frac[None, None, :, None] * np.diff(xy, axis=1)[:, :, None]
        ).reshape(b, sub * n, 2)
        head[:, :-1] = (yaw[:, :-1, None] + frac * np.diff(yaw, axis=1)[:, :, None]).reshape(
            b, sub * n
        )
        return pos, head

    def rollout(self, controls: np.ndarray) -> Rollout:
        controls = np.ascontiguousarray(controls, dtype=np.float64)
        if controls.ndim != 2 or controls.shape[1] != self.ndim:
            raise ValueError(f"controls must have shape (batch, {self.ndim}), got {controls.shape}")
        pos, head = self._path(self._simulate(controls))
        step = np.linalg.norm(np.diff(pos, axis=1), axis=2)
        covered = np.concatenate([np.zeros((len(pos), 1)), np.cumsum(step, axis=1)], axis=1)
        return Rollout(
            controls=controls,
            positions=pos,
            headings=head,
            travel=self.travel,
            extras={"travel": covered},
        )

    def advance(self, control: np.ndarray, segments: int) -> Rollout:
        """Drive the first ``segments`` curvatures of ``control`` (ndim,) from the current
        state and keep the state reached (velocities included). Returns the driven path as a
        one-row Rollout (point 0 the old start, the last point the new one)."""
        if not 1 <= segments <= self.ndim:
            raise ValueError(f"segments must be in 1..{self.ndim}, got {segments!r}")
        control = np.asarray(control, dtype=np.float64).reshape(1, self.ndim)
        states = self._simulate(control)
        n = segments * self.steps
        pos, head = self._path(states, n)
        state = states[0, n - 1].copy()
        state[0] = 0.0  # time: rollouts never read it; equal states give equal rollouts
        self._set_state(state, float(head[0, -1]))
        return Rollout(
            controls=control, positions=pos, headings=head, travel=self.travel[: self.sub * n + 1]
        )

    # ---- description and drawing

    def scene(self):
        """What a recording draws (``harness.scene``): the chassis outline and wheels at the
        start pose, and the heading."""
        from harness.scene import Arrows, LineStrips, Scene

        x, y, heading = self.start
        c, s = math.cos(heading), math.sin(heading)
        half = 0.5 * self.track

        def world(px: float, py: float) -> list[float]:
            return [x + c * px - s * py, y + s * px + c * py, 0.02]

        body = [world(px, py) for px, py in [(0.05, 0.08), (-0.15, 0.08), (-0.15, -0.08),
                                             (0.05, -0.08), (0.05, 0.08)]]  # fmt: skip
        r = self.wheel_radius
        wheels = [np.array([world(-r, side * half), world(r, side * half)]) for side in (1, -1)]
        arrow = [[0.12 * c, 0.12 * s, 0.0]]
        return Scene(
            items={
                "robot": LineStrips([np.array(body)], colour=(80, 130, 205, 255), width=0.006),
                "wheels": LineStrips(wheels, colour=(40, 40, 46, 255), width=0.02),
                "start": Arrows([[x, y, 0.012]], arrow, width=0.012, labels=["start"]),
            }
        )

    def describe(self) -> dict:
        return {
            "engine": f"mujoco {self._mj.__version__}",
            "segment_length": self.segment_length,
            "speed": self.speed,
            "timestep": self.timestep,
            "steps_per_segment": self.steps,
            "points_per_step": self.sub,
            "n_points": self.n_points,
            "start": list(self.start),
        }


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of (w, x, y, z) quaternions."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


@hookimpl
def register_simulators(register):
    register("mujoco-drive", MujocoDrive)

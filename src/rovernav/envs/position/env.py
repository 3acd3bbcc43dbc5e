"""Khepera IV position control (Quiroga et al., Appl. Sci. 2022).

Description
    A Khepera IV (differential drive, 0.0704 m body radius, eight IR sensors) starts at
    the centre of a 2 m square arena and must drive its centre to within 5 cm of a target
    point, or to three target points TP1-TP3 in order. The same world with four obstacles
    (rovernav's layout, ``layout.DEFAULT_LAYOUT``: the paper's is not public) is the
    paper's "position control with obstacles". Kinematics are exact: unicycle arcs over
    the 50 ms control period (``sim.kinematics``), IR rays cast in closed form
    (``sim.sensors``). As a check, Villela and IPC driven from the centre at heading 0
    reach TP1-TP3 here in 29.2 / 20.7 / 18.3 s and 25.2 / 20.6 / 18.3 s; the paper's
    multiple-target table gives 30.45 / 20.80 / 18.25 s and 25.85 / 20.70 / 18.25 s. That
    suggests its TP times are separate runs from the start: the legs of one Villela tour
    TP1 -> TP2 -> TP3 take 29.2 / 14.4 / 26.8 s here.

    Arena (rovernav's choice, REFERENCE.md leaves it open). The robot works on the 2 m
    square floor ``[-1, 1]^2`` (the paper's distances run to 2.82 m, its diagonal) and fails
    when its centre leaves the +-1.1 m square (``params.bound``, the authors'
    environment). Walls stand at +-1.2 m (``wall_half``), a fence 10 cm outside that
    square: the IR ring sees them as the robot nears the edge of the allowed area, and the
    robot always fails by leaving the square before it can touch them. Walls at +-1.0 m
    were the other option and are refused: a robot centred on a test target 0.95 m out
    would overlap the wall (0.05 m clearance < 0.0704 m radius), and within 0.27 m of a
    wall the front IR sensor reads it, which turns any IR-reactive controller away from
    the targets by the walls. ``wall_half=None`` removes the walls.

Action Space
    ``continuous=False``: ``Discrete(3)``, v = ``v_max`` (0.05 m/s) and
    w = -w_max, 0, +w_max (-pi/4, 0, pi/4 rad/s) for actions 0, 1, 2 (0 turns clockwise).
    Out-of-range integers are clipped to 0..2.

    ``continuous=True``: ``Box(2)`` = (v, w) in ``[0, v_max] x [-w_max, w_max]``, in
    physical units (m/s, rad/s). Finite values outside the box are clipped to it, +-inf to
    its bounds, and NaN is replaced by 0 (stop / go straight), so a bad action never reaches
    the state. The wheels then saturate at ``wheel_speed_max`` (never binding at the
    paper's limits).

Observation Space
    float32 ``(12,)``, as in the paper's table: ``[d, Oc, v_prev, w_prev, ir_0 .. ir_7]``

    * ``d``: distance from the robot's centre to the current target (m), ``[0, 2 sqrt(2)
      bound]``;
    * ``Oc = atan2(sin(a - theta), cos(a - theta))``: bearing of the target relative to
      the heading (rad), ``a`` the world bearing of the target;
    * ``v_prev``, ``w_prev``: the twist applied in the previous step (m/s, rad/s), 0 at
      reset;
    * ``ir_i`` in ``[0, 1]``: IR readings, ``(0.2 - r) / 0.2`` for an obstacle at
      ``r < 0.2`` m from sensor i, else 0, sensors ordered back-left, left, front-left,
      front, front-right, right, back-right, back (``sim.sensors``). ``r`` is measured
      along the sensor's axis, or with ``make_params(ir_half_angle=A)`` (degrees, > 0) to
      the nearest obstacle in a beam of half-angle A about it, sampled by 5 rays: the
      position-control study's sensors, A = 20 (``--env-set ir_half_angle=20``).

Rewards
    ``-d^2`` per step (d after the move); ``reward_goal`` (+100) on the step that reaches a
    target (``d < goal_tolerance``, 0.05 m); ``reward_failure`` (-100) on a failure;
    ``reward_timeout`` (-100) on the step that hits the time limit. Each event replaces the
    ``-d^2`` of its step, as in the authors' environment. ``info["reward_terms"]`` holds
    ``distance``, ``goal``, ``failure``, ``timeout``; they sum to the reward.

    The -100 at the time limit is the authors' choice and is not Markov (the observation
    has no clock); learners bootstrap through truncation anyway, and
    ``make_params(reward_timeout=0.0)`` gives the Markov form.

Starting State
    The robot at ``(start_x, start_y)`` (the centre), heading uniform in [-pi, pi) when
    ``random_heading`` (training, as the authors randomise it) else ``start_heading``.
    Training targets: uniform bearing on the ``train_radius`` (0.8 m) circle, one per
    target of the task. (The authors draw x uniformly and then y, which crowds targets
    towards the +-x ends of the circle; REFERENCE.md asks for uniform on the circle.)
    ``test=True``: targets on the ``test_radius`` (0.95 m) circle: one of
    ``test_bearings`` for the single-target task (``test_target``, or a uniform one when
    it is -1), ``sequence_bearings`` (TP1-TP3 at 178, 135, 45 degrees) for three.
    ``test_params()`` is the evaluation protocol: test targets, heading 0, 2000 steps.

Episode End
    Terminated: the last target is reached (success), or a failure: the IR reading
    maximum exceeds ``ir_fail`` (0.97), the body disc overlaps an obstacle or wall (an
    exact check rovernav adds to the paper's IR test, which can miss a thin corner between
    two of the eight rays), or the centre leaves the ``bound`` square. A failure on the
    same step as reaching the target counts as the failure. With three targets, reaching
    TP1 or TP2 gives +100 and moves on to the next target. Truncated: ``max_steps`` (800)
    steps; the authors counted it as a failure, rovernav keeps it apart as a time limit.

    ``info``: ``is_success`` (the whole task is done), ``is_collision`` (any failure),
    ``is_timeout``, ``target_reached`` (this step reached a target), ``distance`` (the
    error d(t) to the target pursued in this step, before any advance; use it for the
    performance indices), ``target_index`` (that target), ``reward_terms``.

Arguments
    ``continuous``: action form (static). ``obstacles``: ``False``, ``True`` (the
    ``DEFAULT_LAYOUT``) or a ``Layout``; a layout that overlaps the start or a target or
    cuts one off is refused (``LayoutError``). ``n_targets``: 1 or 3 (static).
    ``wall_half``: wall position (m) or None. Runtime values are in ``PositionParams``
    (``make_params`` checks them). The Gymnasium ids fix ``continuous`` and ``obstacles``;
    ``gym.make(id, n_targets=3)`` gives the three-target task.

Version History
    v0: first release.
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from rovernav.envs.core import Box, Discrete, Env, Mirror, coerce_overrides
from rovernav.envs.position.layout import (
    DEFAULT_LAYOUT,
    Layout,
    LayoutError,
    PositionConfigError,
    check_scene,
    layout_scene,
    mirror_axes,
)
from rovernav.envs.sim.geometry import Scene, clearance, disc_collides
from rovernav.envs.sim.kinematics import DiffDriveParams, step_diff_drive, wrap_angle
from rovernav.envs.sim.sensors import KHEPERA_IV_BODY_RADIUS, ir_readings

#: TP1-TP3 of the three-target test (degrees on the test circle).
SEQUENCE_BEARINGS_DEG = (178.0, 135.0, 45.0)
#: Single-target test bearings (degrees): TP1-TP3, then the other compass directions
#: (180 is left out, TP1 at 178 stands for it). rovernav's choice: the paper does not list
#: its single-target test points.
TEST_BEARINGS_DEG = (178.0, 135.0, 45.0, 0.0, 90.0, 225.0, 270.0, 315.0)
#: Time limit of ``test_params`` (steps of 50 ms): the authors' test scripts ran up to 2000
#: steps, and the paper's slowest single-target run (47.55 s) needs 951.
TEST_MAX_STEPS = 2000


@struct.dataclass
class PositionParams:
    scene: Scene  # obstacles and walls (m), fixed padded shapes; see sim.geometry.Scene
    test_bearings: jax.Array  # float32 (T,): single-target test bearings (deg)
    sequence_bearings: jax.Array  # float32 (3,): TP1-TP3 bearings of the 3-target test (deg)
    v_max: float = 0.05  # m/s, top linear speed (the discrete actions' speed)
    w_max: float = math.pi / 4  # rad/s, top angular speed
    dt: float = 0.05  # s, control period
    wheel_radius: float = 1.0 / 48.0  # m
    axle_length: float = 0.1  # m
    wheel_speed_max: float = 9.6  # rad/s per wheel (0.2 m/s at the rim)
    body_radius: float = KHEPERA_IV_BODY_RADIUS  # m, for the rays' origins and collisions
    ir_range: float = 0.2  # m, IR range
    # deg, each IR sensor's beam half-angle; 0 = one ray. Static: it picks the program.
    ir_half_angle: float = struct.field(pytree_node=False, default=0.0)
    ir_fail: float = 0.97  # IR reading above which the step is a failure, in (0, 1]
    bound: float = 1.1  # m, half side of the square the centre must stay in
    goal_tolerance: float = 0.05  # m, a target is reached when d < this
    max_steps: int = 800  # steps, time limit (truncation)
    reward_goal: float = 100.0  # reward of a step that reaches a target
    reward_failure: float = -100.0  # reward of a failing step
    reward_timeout: float = -100.0  # reward of the step that hits the time limit
    train_radius: float = 0.8  # m, training targets' circle
    test_radius: float = 0.95  # m, test targets' circle
    test: bool = False  # draw test targets instead of training ones
    test_target: int = -1  # index into test_bearings (single target); -1 = uniform
    random_heading: bool = True  # start heading uniform in [-pi, pi) instead of the next
    start_heading: float = 0.0  # rad, start heading when not random
    start_x: float = 0.0  # m, start position
    start_y: float = 0.0  # m


@struct.dataclass
class PositionState:
    pose: jax.Array  # float32 (3,): x (m), y (m), heading (rad, [-pi, pi))
    prev_v: jax.Array  # float32 (): linear speed applied in the previous step (m/s)
    prev_w: jax.Array  # float32 (): angular speed applied in the previous step (rad/s)
    targets: jax.Array  # float32 (n_targets, 2): target points, visited in order (m)
    target_index: jax.Array  # int32 (): index of the current target
    t: jax.Array  # int32 (): steps taken this episode
    ir: jax.Array  # float32 (8,): IR readings at ``pose``, in [0, 1]


class PositionEnv(Env[PositionState, PositionParams]):
    """Drive a Khepera IV to one target point, or three in order, with or without obstacles."""

    #: ``step`` uses no randomness (``AutoReset`` may reuse its key for the reset).
    stochastic_step = False

    def __init__(
        self,
        continuous: bool = False,
        obstacles: bool | Layout = False,
        n_targets: int = 1,
        wall_half: float | None = 1.2,
    ):
        if n_targets not in (1, 3):
            raise PositionConfigError(f"n_targets must be 1 or 3, got {n_targets}")
        if obstacles is True:
            layout = DEFAULT_LAYOUT
        elif obstacles is False or obstacles is None:
            layout = None
        elif isinstance(obstacles, Layout):
            layout = obstacles
        else:
            raise PositionConfigError(
                f"obstacles must be a bool or a Layout, got {type(obstacles).__name__}"
            )
        self.continuous = bool(continuous)
        self.n_targets = int(n_targets)
        self.layout = layout
        self.wall_half = None if wall_half is None else float(wall_half)
        kind = "Continuous" if self.continuous else ""
        extra = "-Obstacles" if layout is not None else ""
        three = "-3Targets" if self.n_targets == 3 else ""
        self.name = f"KheperaPosition{kind}{extra}{three}"
        self._scene = layout_scene(layout, self.wall_half)
        # Jitted once per env: eager callers (tests, evaluation set-ups) would otherwise
        # pay op-by-op dispatch; inside reset's own jit it simply inlines.
        self._init = jax.jit(self._init_state)
        self.validate(self.default_params)

    # -- parameters -------------------------------------------------------------------
    @property
    def default_params(self) -> PositionParams:
        return PositionParams(
            scene=self._scene,
            test_bearings=jnp.asarray(TEST_BEARINGS_DEG, jnp.float32),
            sequence_bearings=jnp.asarray(SEQUENCE_BEARINGS_DEG, jnp.float32),
        )

    def test_params(self, **overrides: Any) -> PositionParams:
        """The evaluation protocol: test targets, start heading 0, ``TEST_MAX_STEPS`` steps."""
        base = {"test": True, "random_heading": False, "max_steps": TEST_MAX_STEPS}
        return self.make_params(**{**base, **overrides})

    def make_params(self, **overrides: Any) -> PositionParams:
        """Default params with ``overrides``, typed and validated.

        Raises ``PositionConfigError`` for an unknown key or a bad value, ``LayoutError``
        for obstacles on the start or a target.
        """
        base = self.default_params
        raw = ("test_bearings", "sequence_bearings", "scene")
        typed = coerce_overrides(base, overrides, PositionConfigError, raw=raw, env=self)
        for k, v in list(typed.items()):
            if k in ("test_bearings", "sequence_bearings"):
                typed[k] = jnp.asarray(np.asarray(v, np.float32).reshape(-1))
            elif k == "scene":
                if not isinstance(v, Scene) or v.shape != base.scene.shape:
                    raise PositionConfigError(
                        f"env parameter 'scene' must be a Scene of padded shape "
                        f"{base.scene.shape} (the env's static shape)"
                    )
                typed[k] = v
        params = base.replace(**typed)
        self.validate(params)
        return params

    def validate(self, params: PositionParams) -> None:
        """Raise ``PositionConfigError`` / ``LayoutError`` for inconsistent params."""
        positive = ("v_max", "w_max", "dt", "wheel_radius", "axle_length", "wheel_speed_max")
        positive += ("body_radius", "ir_range", "bound", "goal_tolerance", "train_radius")
        positive += ("test_radius",)
        for name in positive:
            value = float(getattr(params, name))
            if not (math.isfinite(value) and value > 0):
                raise PositionConfigError(f"{name} must be finite and > 0, got {value}")
        for name in ("start_x", "start_y", "start_heading", "reward_goal", "reward_failure"):
            if not math.isfinite(float(getattr(params, name))):
                raise PositionConfigError(f"{name} must be finite, got {getattr(params, name)}")
        if not math.isfinite(float(params.reward_timeout)):
            raise PositionConfigError(f"reward_timeout must be finite, got {params.reward_timeout}")
        if not 0.0 <= float(params.ir_half_angle) < 90.0:
            raise PositionConfigError(
                f"ir_half_angle must be in [0, 90) degrees, got {params.ir_half_angle}"
            )
        if not 0.0 < float(params.ir_fail) <= 1.0:
            raise PositionConfigError(f"ir_fail must be in (0, 1], got {params.ir_fail}")
        if int(params.max_steps) < 1:
            raise PositionConfigError(f"max_steps must be >= 1, got {params.max_steps}")
        n_test = int(np.asarray(params.test_bearings).shape[0])
        if n_test < 1:
            raise PositionConfigError("test_bearings needs at least one bearing")
        if not -1 <= int(params.test_target) < n_test:
            raise PositionConfigError(
                f"test_target must be -1 or an index into test_bearings (0..{n_test - 1}), "
                f"got {params.test_target}"
            )
        if self.n_targets > 1 and np.asarray(params.sequence_bearings).shape != (self.n_targets,):
            raise PositionConfigError(
                f"sequence_bearings needs {self.n_targets} bearings, got "
                f"{np.asarray(params.sequence_bearings).tolist()}"
            )
        bearings = np.concatenate(
            [np.asarray(params.test_bearings), np.asarray(params.sequence_bearings)]
        )
        rad = np.deg2rad(bearings.astype(np.float64))
        start = np.array([float(params.start_x), float(params.start_y)])
        tests = start + float(params.test_radius) * np.stack([np.cos(rad), np.sin(rad)], -1)
        check_scene(
            params.scene,
            start,
            float(params.train_radius),
            tests,
            float(params.body_radius),
            float(params.bound),
            n_walls=0 if self.wall_half is None else 4,
            ir_gap=(1.0 - float(params.ir_fail)) * float(params.ir_range),
        )

    def ir(self, params: PositionParams, pose: jax.Array) -> jax.Array:
        """float32 ``(8,)``: the IR ring's readings at ``pose`` (``sim.sensors``)."""
        half = float(params.ir_half_angle)  # static (not a pytree leaf)
        return ir_readings(params.scene, pose, params.ir_range, params.body_radius, half)

    def drive(self, params: PositionParams) -> DiffDriveParams:
        """The kinematic parameters inside ``params``."""
        return DiffDriveParams(params.wheel_radius, params.axle_length, params.wheel_speed_max)

    # -- spaces -----------------------------------------------------------------------
    def observation_space(self, params: PositionParams) -> Box:
        w = float(params.w_max)
        d_max = 2.0 * math.sqrt(2.0) * float(params.bound)
        low = np.array([0.0, -math.pi, 0.0, -w] + [0.0] * 8, np.float32)
        high = np.array([d_max, math.pi, float(params.v_max), w] + [1.0] * 8, np.float32)
        return Box(low, high, (12,), jnp.float32)

    def action_space(self, params: PositionParams) -> Box | Discrete:
        if self.continuous:
            low = np.array([0.0, -float(params.w_max)], np.float32)
            high = np.array([float(params.v_max), float(params.w_max)], np.float32)
            return Box(low, high, (2,), jnp.float32)
        return Discrete(3)

    def max_episode_steps(self, params: PositionParams) -> int:
        return int(params.max_steps)

    def mirror(self, params: PositionParams) -> Mirror | None:
        """The left-right reflection, where the arena has one; else None.

        When the scene (walls and obstacles) is its own mirror image about a line through
        the start and the origin (``layout.mirror_axes``; the failure square is centred on
        the origin) and the start heading is random or along that line, reflecting the
        world about it maps the training task onto itself (test params, whose target
        bearings are fixed, have no mirror), and what the robot senses maps as: the target's
        bearing ``Oc`` and the previous turn rate ``w`` change sign, ``d`` and ``v``
        stay, and the IR ring swaps its sensors at +-135, +-90 and +-45 degrees (indices
        0 <-> 6, 1 <-> 5, 2 <-> 4; front and back stay). Discrete actions 0 and 2 (turn
        right / left) swap, a continuous ``w`` changes sign. The free arena has it;
        ``DEFAULT_LAYOUT`` does not (an obstacle dead ahead would force a mirror-symmetric
        policy to drive straight at it).
        """
        if bool(params.test):
            return None  # the test protocol's fixed target bearings are not symmetric
        start = (float(params.start_x), float(params.start_y))
        h = float(params.start_heading)
        fixed = not bool(params.random_heading)
        # The failure square (|x|, |y| <= bound) is centred on the origin: the line of
        # reflection must pass through it.
        on_axis = {"x": abs(start[1]) < 1e-9, "y": abs(start[0]) < 1e-9}
        axes = [
            a
            for a in mirror_axes(params.scene, start)
            if on_axis[a] and (not fixed or abs(math.sin(h) if a == "x" else math.cos(h)) < 1e-6)
        ]
        if not axes:
            return None
        return self._robot_mirror()

    def mirror_unsensed(self, params: PositionParams) -> Mirror | None:
        """The robot's left-right reflection (as ``mirror``'s), gated on the IR ring: it is
        claimed only where all eight sensors read 0 (``Mirror.gate``), in any layout.

        Not an exact symmetry of an asymmetric scene: what lies beyond the 0.2 m range is not
        mirrored, but the observation does not show it either, so an agent that uses this
        map treats "nothing sensed" alike on both sides (as the Braitenberg controllers do)
        and is free to break the symmetry once an obstacle is sensed.
        """
        return self._robot_mirror(gate=tuple(range(4, 12)))

    def _robot_mirror(self, gate: tuple[int, ...] = ()) -> Mirror:
        ir = (6, 5, 4, 3, 2, 1, 0, 7)
        obs_perm = (0, 1, 2, 3, *(4 + i for i in ir))
        obs_sign = (1.0, -1.0, 1.0, -1.0) + (1.0,) * 8
        if self.continuous:
            return Mirror(obs_perm, obs_sign, (0, 1), (1.0, -1.0), gate)
        return Mirror(obs_perm, obs_sign, (2, 1, 0), (), gate)

    # -- dynamics ---------------------------------------------------------------------
    def command(self, action: Any, params: PositionParams) -> tuple[jax.Array, jax.Array]:
        """The commanded twist (v m/s, w rad/s) of an action, sanitised (see Action Space)."""
        if self.continuous:
            a = jnp.asarray(action, jnp.float32).reshape(2)
            v = jnp.where(jnp.isnan(a[0]), 0.0, jnp.clip(a[0], 0.0, params.v_max))
            w = jnp.where(jnp.isnan(a[1]), 0.0, jnp.clip(a[1], -params.w_max, params.w_max))
            return v, w
        a = jnp.clip(jnp.asarray(action, jnp.int32).reshape(()), 0, 2)
        return jnp.asarray(params.v_max, jnp.float32), (a - 1).astype(jnp.float32) * params.w_max

    def _targets(self, key: jax.Array, params: PositionParams) -> jax.Array:
        k_train, k_test = jax.random.split(key)
        n = self.n_targets
        train = jax.random.uniform(k_train, (n,), minval=-jnp.pi, maxval=jnp.pi)
        if n == 1:
            count = params.test_bearings.shape[0]
            pick = jax.random.randint(k_test, (), 0, count)
            idx = jnp.where(params.test_target >= 0, params.test_target, pick)
            test = jnp.deg2rad(params.test_bearings[idx])[None]
        else:
            test = jnp.deg2rad(params.sequence_bearings)
        bearing = jnp.where(params.test, test, train)
        radius = jnp.where(params.test, params.test_radius, params.train_radius)
        start = jnp.stack([params.start_x, params.start_y]).astype(jnp.float32)
        pts = radius * jnp.stack([jnp.cos(bearing), jnp.sin(bearing)], axis=-1)
        return (start + pts).astype(jnp.float32)

    def init_state(
        self, params: PositionParams, targets: jax.Array, pose: jax.Array
    ) -> tuple[jax.Array, PositionState]:
        """Observation and state of a hand-placed start: ``targets`` ``(n_targets, 2)`` (m),
        ``pose`` (x, y, heading)."""
        return self._init(params, targets, pose)

    def _init_state(self, params, targets, pose, ir=None):
        pose = jnp.asarray(pose, jnp.float32).reshape(3)
        targets = jnp.asarray(targets, jnp.float32).reshape(self.n_targets, 2)
        state = PositionState(
            pose=pose.at[2].set(wrap_angle(pose[2])),
            prev_v=jnp.float32(0.0),
            prev_w=jnp.float32(0.0),
            targets=targets,
            target_index=jnp.int32(0),
            t=jnp.int32(0),
            ir=self.ir(params, pose) if ir is None else ir,
        )
        return self.get_obs(state, params), state

    #: Margin (m) by which the start's clearance must exceed body radius + IR range for the
    #: reset to skip the IR cast (``reset_env``): far above float32 rounding of a hit.
    _CLEAR_MARGIN = 1e-3

    def _start_ir(self, params: PositionParams, pose: jax.Array) -> jax.Array:
        """The IR readings at the start pose: all 0 without casting a ray when nothing is
        within ``body_radius + ir_range`` of the start (every sensor sits on the rim, so
        nothing is then within its range, whatever the heading), else ``self.ir``.

        The test depends on params alone, not on the random heading, so under ``vmap``
        over copies that share params ``lax.cond`` stays a branch instead of a select:
        ``AutoReset`` computes a reset for every copy on every step, and without this it
        cast the whole IR ring twice a step (``docs/speed.md``, session 41). The readings
        are the same as ``self.ir``'s (0 exactly: a reading is 0 for ``r >= ir_range``).
        """
        start = jnp.stack([params.start_x, params.start_y]).astype(jnp.float32)
        reach = params.body_radius + params.ir_range + self._CLEAR_MARGIN
        clear = clearance(params.scene, start) > reach
        return jax.lax.cond(clear, lambda: jnp.zeros(8, jnp.float32), lambda: self.ir(params, pose))

    def reset_env(self, key: jax.Array, params: PositionParams) -> tuple[jax.Array, PositionState]:
        k_head, k_tgt = jax.random.split(key)
        heading = jnp.where(
            params.random_heading,
            jax.random.uniform(k_head, (), minval=-jnp.pi, maxval=jnp.pi),
            params.start_heading,
        )
        pose = jnp.stack([params.start_x, params.start_y, heading]).astype(jnp.float32)
        targets = self._targets(k_tgt, params)
        return self._init_state(params, targets, pose, self._start_ir(params, pose))

    def step_env(
        self, key: jax.Array, state: PositionState, action: Any, params: PositionParams
    ) -> tuple[jax.Array, PositionState, jax.Array, jax.Array, jax.Array, dict[str, Any]]:
        v_cmd, w_cmd = self.command(action, params)
        pose, v, w = step_diff_drive(state.pose, v_cmd, w_cmd, params.dt, self.drive(params))
        ir = self.ir(params, pose)

        d = jnp.linalg.norm(state.targets[state.target_index] - pose[:2])
        hit = (ir.max() > params.ir_fail) | disc_collides(
            params.scene, pose[:2], params.body_radius
        )
        outside = jnp.any(jnp.abs(pose[:2]) > params.bound)
        failure = hit | outside
        reached = (d < params.goal_tolerance) & ~failure
        last = state.target_index == self.n_targets - 1
        success = reached & last
        terminated = failure | success
        t = state.t + 1
        truncated = ~terminated & (t >= params.max_steps)

        ordinary = ~(failure | reached | truncated)
        f32 = lambda x: jnp.asarray(x, jnp.float32)
        terms = {
            "distance": jnp.where(ordinary, -(d**2), 0.0).astype(jnp.float32),
            "goal": f32(jnp.where(reached, params.reward_goal, 0.0)),
            "failure": f32(jnp.where(failure, params.reward_failure, 0.0)),
            "timeout": f32(jnp.where(truncated, params.reward_timeout, 0.0)),
        }
        reward = terms["distance"] + terms["goal"] + terms["failure"] + terms["timeout"]

        pursued = state.target_index
        index = jnp.where(reached & ~last, pursued + 1, pursued).astype(jnp.int32)
        new = PositionState(
            pose=pose,
            prev_v=f32(v),
            prev_w=f32(w),
            targets=state.targets,
            target_index=index,
            t=t,
            ir=ir,
        )
        info = {
            "is_success": success,
            "is_collision": failure,
            "is_timeout": truncated,
            "target_reached": reached,
            "distance": f32(d),
            "target_index": pursued,
            "reward_terms": terms,
        }
        return self.get_obs(new, params), new, reward, terminated, truncated, info

    def get_obs(self, state: PositionState, params: PositionParams) -> jax.Array:
        """The 12-value observation of ``state`` (see Observation Space)."""
        delta = state.targets[state.target_index] - state.pose[:2]
        d = jnp.linalg.norm(delta)
        a = jnp.arctan2(delta[1], delta[0])
        oc = jnp.arctan2(jnp.sin(a - state.pose[2]), jnp.cos(a - state.pose[2]))
        head = jnp.stack([d, oc, state.prev_v, state.prev_w])
        return jnp.concatenate([head, state.ir]).astype(jnp.float32)

    # -- rendering --------------------------------------------------------------------
    def render(self, state: PositionState, params: PositionParams | None = None) -> np.ndarray:
        from rovernav.envs.position.viewer import render_state

        params = self.default_params if params is None else params
        return render_state(self, state, params)


__all__ = [
    "LayoutError",
    "PositionConfigError",
    "PositionEnv",
    "PositionParams",
    "PositionState",
    "SEQUENCE_BEARINGS_DEG",
    "TEST_BEARINGS_DEG",
    "TEST_MAX_STEPS",
]

"""Pydantic models of an experiment file (docs/DESIGN.md "Experiment config").

Every model forbids unknown keys and non-finite numbers (NaN, ±inf); ranges are physical (no
negative stiffness, friction or mass, positive durations, at most an hour simulated). SI units throughout: m, s, kg, N, N/m, rad unless a key says
``_deg``. Plugin parameters (``controller.params``, ``stiffness.<robot>.params``) are validated
by the plugin's own ``Params`` model, see :func:`framework.core.config.loader.validate_plugins`.
Bump :data:`SCHEMA_VERSION` and record it in CHANGELOG.md on any incompatible change.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

import numpy as np
import pydantic
from pydantic import Field, NonNegativeFloat, NonNegativeInt, PositiveFloat, PositiveInt

SCHEMA_VERSION = 1
#: Longest episode a config may ask for [s] (an hour of sawing; the log is preallocated).
MAX_DURATION = 3600.0
#: Most control ticks an episode may have (an hour at 1 kHz): duration / time_step is checked
#: before anything is allocated.
MAX_TICKS = 3_600_000
#: Most episodes of one campaign.
MAX_CAMPAIGN_EPISODES = 100_000

Vec3 = tuple[float, float, float]
PositiveVec3 = tuple[PositiveFloat, PositiveFloat, PositiveFloat]
JointVector = tuple[float, float, float, float, float, float, float]


class Strict(pydantic.BaseModel):
    """Base of every config model: unknown keys are errors, values are immutable."""

    model_config = pydantic.ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class SawConfig(Strict):
    """The two-person saw: a rigid blade with a handle at each end, along W's y axis."""

    length: PositiveFloat = 1.0  # [m] blade length, handle to handle
    mass: PositiveFloat = 0.8  # [kg] blade + handles
    blade_height: PositiveFloat = 0.08  # [m] along z
    blade_thickness: PositiveFloat = 0.002  # [m] along x
    handle_offset: PositiveFloat = 0.05  # [m] handle centre above the blade's top edge


class WoodConfig(Strict):
    """The wood block below the saw, with a kerf slot along y that constrains the blade in x."""

    size: PositiveVec3 = (0.10, 0.30, 0.10)  # [m] x, y, z
    position: Vec3 = (0.0, 0.0, 0.30)  # [m] centre of the top face in W
    kerf_width: PositiveFloat = 0.004  # [m] slot width, must exceed the blade thickness
    initial_kerf_depth: PositiveFloat = 0.01  # [m] pre-cut groove the blade starts in
    friction: NonNegativeFloat = 0.5  # Coulomb coefficient blade–wood [-]
    # Archard-like: depth rate = c·F_n·|v| [m/(N·m)]; 2e-4 cuts ≈ 1 mm per 0.2 m stroke at
    # 25 N, the order of a hand saw in softwood
    cut_coefficient: NonNegativeFloat = 2e-4
    contact_stiffness: PositiveFloat = 5e4  # [N/m] blade–wood contact
    contact_damping: PositiveFloat = 1e3  # [N·s/m] blade–wood contact


class SafetyConfig(Strict):
    """Fault thresholds: crossing one sends the FSM to safe-stop and marks the run unstable."""

    max_tilt_deg: PositiveFloat = 10.0  # [deg] saw tilt from level
    max_tracking_error: PositiveFloat = 0.10  # [m] |x_d − x| of either hand
    grasp_max_force: PositiveFloat = 400.0  # [N] fixed hand–saw constraints give way above it
    max_qp_infeasible_ticks: PositiveInt = 50  # consecutive fallback ticks of one controller
    stop_on_empty_tank: bool = True  # an energy tank at its floor is a fault
    # safety layer (sim/safety.py): joints closer than this to a limit and moving toward it
    # are braked [rad]; stiffness eigenvalues are clipped to [0, max_stiffness] [N/m]
    guard_margin: float = Field(0.01, ge=0.0, le=0.5)
    max_stiffness: PositiveFloat = 5000.0


class ImpulseConfig(Strict):
    """A force pulse on the saw centre."""

    time: NonNegativeFloat  # [s]
    duration: PositiveFloat = 0.05  # [s]
    force: Vec3  # [N] in W


class DisturbanceConfig(Strict):
    """Faults injected into the simulation (all off by default)."""

    impulses: list[ImpulseConfig] = Field(default_factory=list)
    joint_position_noise: NonNegativeFloat = 0.0  # [rad] std of the measured q
    joint_velocity_noise: NonNegativeFloat = 0.0  # [rad/s] std of the measured q̇
    dropped_tick_probability: float = Field(0.0, ge=0.0, lt=1.0)  # previous τ held on a drop
    # relative error of the simulated saw's mass, unknown to the controllers: the simulated
    # saw weighs (1 + payload_mass_error) × world.saw.mass
    payload_mass_error: float = Field(0.0, ge=-0.5, le=1.0)


class RigidGraspConfig(Strict):
    """Each hand holds its handle through a fixed constraint (``safety.grasp_max_force``)."""

    model: Literal["rigid"] = "rigid"


class SoftHandGraspConfig(Strict):
    """Each hand holds its handle through a 6-D spring–damper with slip (:mod:`sim.grasp`).

    Gains are per axis of the saw frame (x across the blade, y along it, z up) at the handle.
    The defaults are order-of-magnitude estimates for an underactuated soft hand in a power
    grasp around a handle (README "Grasp models" gives the reasoning and the ranges).
    """

    model: Literal["soft-hand"] = "soft-hand"
    # each default is the geometric mean of the range given in the README ("Grasp models")
    stiffness: PositiveVec3 = (1500.0, 1500.0, 1500.0)  # [N/m], range 500–5000
    rotational_stiffness: PositiveVec3 = (5.0, 5.0, 5.0)  # [N·m/rad], range 1–20
    # damping ratio ≈ 0.3 against half the saw (0.4 kg) and the blade's roll inertia (4e-4 kg·m²)
    damping: tuple[NonNegativeFloat, NonNegativeFloat, NonNegativeFloat] = (15.0, 15.0, 15.0)
    rotational_damping: tuple[NonNegativeFloat, NonNegativeFloat, NonNegativeFloat] = (
        0.03,
        0.03,
        0.03,
    )  # [N·m·s/rad]
    max_force: PositiveFloat = 40.0  # [N] spring force beyond which the grasp slips, 20–60
    max_moment: PositiveFloat = 2.0  # [N·m] spring moment beyond which it turns, 1–4


def _grasp_shorthand(value: Any) -> Any:
    """``world.grasp: soft-hand`` stands for ``{model: soft-hand}`` (its defaults)."""
    return {"model": value} if isinstance(value, str) else value


GraspConfig = Annotated[
    RigidGraspConfig | SoftHandGraspConfig,
    Field(discriminator="model"),
    pydantic.BeforeValidator(_grasp_shorthand),
]


class WorldConfig(Strict):
    """Physics settings of the simulated world."""

    time_step: Annotated[float, Field(gt=0.0, le=0.01)] = 0.001  # [s] physics and control
    gravity: Vec3 = (0.0, 0.0, -9.81)  # [m/s²]
    gui: bool = False
    saw: SawConfig = SawConfig()
    wood: WoodConfig = WoodConfig()
    grasp: GraspConfig = RigidGraspConfig()


class RobotConfig(Strict):
    """Placement and start configuration of one Panda."""

    base_position: Vec3  # [m] in W
    base_yaw_deg: float = 0.0  # [deg] rotation of the base about W's z axis
    # [rad] seed of the inverse kinematics that puts the hand on its saw handle
    initial_q: JointVector = (0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785)


class RobotsConfig(Strict):
    """Robot A stands at the −y end of the saw, robot B at the +y end (docs/DESIGN.md)."""

    A: RobotConfig
    B: RobotConfig


class FrankaRobotConfig(Strict):
    """One Franka arm (Panda or FR3) reached through its Franka Control Interface."""

    ip: Annotated[str, Field(min_length=1, max_length=253, pattern=r"^[A-Za-z0-9.:_-]+$")]


class FrankaRobotsConfig(Strict):
    """The two arms by role (robot A at the saw's −y end, B at +y, as in ``robots``)."""

    A: FrankaRobotConfig
    B: FrankaRobotConfig


#: libfranka's control period [s]: a Franka backend's ``world.time_step``.
FRANKA_PERIOD = 0.001
#: libfranka's example collision thresholds (``setDefaultBehavior``): joint torques [N·m] and
#: Cartesian forces/moments [N, N·m] beyond which the robot stops with a reflex.
FRANKA_TORQUE_THRESHOLDS = (20.0, 20.0, 18.0, 18.0, 16.0, 14.0, 12.0)
FRANKA_FORCE_THRESHOLDS = (20.0, 20.0, 20.0, 25.0, 25.0, 25.0)
PositiveJointVector = tuple[(PositiveFloat,) * 7]
PositiveWrench = tuple[(PositiveFloat,) * 6]


class CollisionConfig(Strict):
    """libfranka's collision behaviour (``Robot.set_collision_behavior``), the same for both
    contact and collision levels: a measured external torque or force beyond it stops the arm."""

    torque: PositiveJointVector = FRANKA_TORQUE_THRESHOLDS  # [N·m] per joint
    force: PositiveWrench = FRANKA_FORCE_THRESHOLDS  # [N, N·m] x y z, about x y z


class BackendConfig(Strict):
    """What the episode runs on (``sim/backend.py``): PyBullet, or two Franka arms.

    ``saw_sensing`` — where the planner's saw pose, kerf force and cut depth come from:
    ``simulator`` (PyBullet's own bodies and contacts) or ``hands`` (estimated from the two
    arms' joint readings and measured wrenches, as real robots must: ``sim/saw_estimate.py``).
    The Franka backend always senses with the hands.
    """

    kind: Literal["pybullet", "franka"] = "pybullet"
    saw_sensing: Literal["simulator", "hands"] = "simulator"
    robots: FrankaRobotsConfig | None = None  # the Franka backend's arms
    collision: CollisionConfig = CollisionConfig()
    # a Franka tick whose period exceeds this many control periods is late: both arms stop
    max_period_ticks: Annotated[float, Field(ge=1.0, le=20.0)] = 2.5
    # the two arms' clocks (time since their first tick) may differ by this much [s]
    max_clock_skew: Annotated[float, Field(gt=0.0, le=0.1)] = 0.003
    # the arms must start this close to the scene's start pose [rad] (largest joint error)
    start_tolerance: Annotated[float, Field(gt=0.0, le=0.5)] = 0.05
    # refuse to start unless libfranka can run with a real-time kernel
    require_realtime: bool = True


class PluginSpec(Strict):
    """A plugin by registered name, with the parameters its own schema validates."""

    plugin: str
    params: dict[str, Any] = Field(default_factory=dict)

    @pydantic.field_validator("params", mode="before")
    @classmethod
    def _null_is_empty(cls, value: Any) -> Any:
        """``params: null`` (or an empty ``params:``) means the plugin's defaults."""
        return {} if value is None else value


class StiffnessConfig(Strict):
    """Translational stiffness source of each robot."""

    A: PluginSpec
    B: PluginSpec


class GoalOffsetConfig(Strict):
    """Error of each robot's planner goal [m] in W, unknown to the robot (the paper reads each
    goal from the robot's own, slightly wrong, end-effector pose): the robot's hand reference is
    the shared saw reference plus its offset — the fixed value plus, when ``random`` > 0, a
    draw uniform in [−random, random] per axis from the experiment's seed."""

    A: Vec3 = (0.0, 0.0, 0.0)
    B: Vec3 = (0.0, 0.0, 0.0)
    random: Annotated[float, Field(ge=0.0, le=0.05)] = 0.0  # [m] half-width of the draw

    def offsets(self, seed: int) -> dict[str, np.ndarray]:
        """Each robot's offset [m] (3,) for the experiment seed ``seed``."""
        fixed = {"A": np.array(self.A), "B": np.array(self.B)}
        if self.random == 0.0:
            return fixed
        draw = np.random.default_rng([seed, 0x60A1]).uniform(-self.random, self.random, (2, 3))
        return {"A": fixed["A"] + draw[0], "B": fixed["B"] + draw[1]}


class TaskConfig(Strict):
    """The sawing task driven by the planner and FSM."""

    stroke_length: PositiveFloat = 0.20  # [m] travel along y per stroke
    stroke_period: PositiveFloat = 2.0  # [s] duration of one stroke (pull or push)
    strokes: PositiveInt = 6
    desired_force_z: float = -8.0  # [N] feed-forward normal force on the wood (negative = down)
    approach_time: PositiveFloat = 2.0  # [s]
    approach_height: NonNegativeFloat = 0.04  # [m] start of the saw above its hover pose
    hover_clearance: NonNegativeFloat = 0.01  # [m] blade edge above the kerf bottom at hover
    engage_speed: PositiveFloat = 0.02  # [m/s]
    engage_timeout: PositiveFloat = 3.0  # [s]
    retract_height: NonNegativeFloat = 0.05  # [m]
    retract_time: PositiveFloat = 1.0  # [s]
    # lower the saw-phase z reference by the cut depth measured so far (the kerf floor's
    # descent), so that K_z does not pull the blade up out of a deepening cut
    follow_cut: bool = False
    # where each hand's strokes start: "saw" — its handle on the saw reference the FSM plans
    # from the hands' mean (a level saw: both hands get the same z); "each_hand" — its own TCP
    # at contact, as the paper's planner, which read every robot's own end-effector pose
    stroke_start: Literal["saw", "each_hand"] = "saw"
    goal_offset: GoalOffsetConfig = GoalOffsetConfig()


class LoggingConfig(Strict):
    rate_hz: Annotated[float, Field(gt=0.0, le=1000.0)] = 100.0  # [Hz] log sampling rate


class OutputsConfig(Strict):
    root: str = "runs"  # folder of the run store, relative to the working directory
    figures: bool = True


class NormalConfig(Strict):
    mean: float
    std: NonNegativeFloat
    low: float = -math.inf
    high: float = math.inf

    @pydantic.model_validator(mode="after")
    def _bounds(self) -> NormalConfig:
        if not (self.low < self.high and self.low <= self.mean <= self.high):
            raise ValueError("normal needs low < high and the mean inside them")
        return self


class DistributionConfig(Strict):
    """How one campaign parameter is drawn; exactly one field.

    ``uniform: [low, high]`` (numbers, or equal-length lists drawn element-wise);
    ``loguniform: [low, high]`` (0 < low < high); ``normal: {mean, std, low, high}`` (redrawn
    until inside the bounds); ``choice: [v1, v2, …]`` (any YAML values, equally likely).
    """

    uniform: tuple[Any, Any] | None = None
    loguniform: tuple[PositiveFloat, PositiveFloat] | None = None
    normal: NormalConfig | None = None
    choice: list[Any] | None = Field(None, min_length=1)

    @pydantic.model_validator(mode="after")
    def _exactly_one(self) -> DistributionConfig:
        given = [
            k for k in ("uniform", "loguniform", "normal", "choice") if getattr(self, k) is not None
        ]
        if len(given) != 1:
            raise ValueError(
                f"give exactly one of uniform, loguniform, normal, choice (got {given})"
            )
        if self.loguniform is not None and not self.loguniform[0] < self.loguniform[1]:
            raise ValueError("loguniform needs 0 < low < high")
        if self.uniform is not None:
            low, high = (np.atleast_1d(np.asarray(v, dtype=float)) for v in self.uniform)
            if (
                low.shape != high.shape
                or not np.all(np.isfinite(low) & np.isfinite(high))
                or np.any(high < low)
            ):
                raise ValueError("uniform needs finite [low, high] of one shape with low <= high")
        return self


class ImpulseDistributionConfig(Strict):
    """A random number of saw impulses, each with a random time, duration, direction (uniform on
    the sphere) and magnitude."""

    count: tuple[NonNegativeInt, NonNegativeInt] = (0, 3)  # inclusive
    time: tuple[NonNegativeFloat, NonNegativeFloat]  # [s]
    duration: tuple[PositiveFloat, PositiveFloat] = (0.005, 0.05)  # [s]
    magnitude: tuple[NonNegativeFloat, NonNegativeFloat] = (0.0, 50.0)  # [N]

    @pydantic.model_validator(mode="after")
    def _ordered(self) -> ImpulseDistributionConfig:
        for key in ("count", "time", "duration", "magnitude"):
            low, high = getattr(self, key)
            if low > high:
                raise ValueError(f"{key} needs [low, high] with low <= high")
        return self


class CampaignVariantConfig(Strict):
    """One arm of a campaign: values it sets and parameters it draws on top of the common ones."""

    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")]
    set: dict[str, Any] = Field(default_factory=dict)  # key.path: value
    parameters: dict[str, DistributionConfig] = Field(default_factory=dict)


class CampaignConfig(Strict):
    """``stiffcast campaign``: ``episodes`` runs, each drawing its own values from ``seed``."""

    episodes: Annotated[int, Field(ge=1, le=MAX_CAMPAIGN_EPISODES)]
    seed: NonNegativeInt = 0
    variants: list[CampaignVariantConfig] = Field(
        default_factory=list
    )  # one per episode, uniformly
    parameters: dict[str, DistributionConfig] = Field(default_factory=dict)  # key.path: draw
    impulses: ImpulseDistributionConfig | None = None


class ExperimentConfig(Strict):
    """One experiment: everything a run needs, nothing it does not recognise."""

    schema_version: Literal[1] = SCHEMA_VERSION
    name: Annotated[str, Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$", max_length=80)]
    description: str = ""
    seed: NonNegativeInt = 0
    duration: Annotated[float, Field(gt=0.0, le=MAX_DURATION)]  # [s] simulated time
    world: WorldConfig = WorldConfig()
    robots: RobotsConfig
    controller: PluginSpec
    stiffness: StiffnessConfig
    task: TaskConfig = TaskConfig()
    safety: SafetyConfig = SafetyConfig()
    disturbances: DisturbanceConfig = DisturbanceConfig()
    backend: BackendConfig = BackendConfig()
    logging: LoggingConfig = LoggingConfig()
    outputs: OutputsConfig = OutputsConfig()
    # Each item is one sweep axis: its key paths take their values together (zipped); the
    # axes combine as a Cartesian product.
    sweep: list[dict[str, list[Any]]] | None = None
    campaign: CampaignConfig | None = None

    @pydantic.model_validator(mode="after")
    def _bounded_ticks(self) -> ExperimentConfig:
        ticks = self.duration / self.world.time_step
        if ticks > MAX_TICKS:
            raise ValueError(
                f"duration / world.time_step = {ticks:.3g} control ticks, more than the "
                f"{MAX_TICKS:,} an episode may have (an hour at 1 kHz)"
            )
        return self

    @pydantic.model_validator(mode="after")
    def _real_robots_are_not_disturbed(self) -> ExperimentConfig:
        if self.backend.kind != "franka":
            return self
        dist = self.disturbances
        simulated = [
            key
            for key, value in (
                ("disturbances.impulses", dist.impulses),
                ("disturbances.joint_position_noise", dist.joint_position_noise),
                ("disturbances.joint_velocity_noise", dist.joint_velocity_noise),
                ("disturbances.dropped_tick_probability", dist.dropped_tick_probability),
                ("disturbances.payload_mass_error", dist.payload_mass_error),
            )
            if value
        ]
        if simulated:
            raise ValueError(
                f"backend.kind franka runs real robots: {', '.join(simulated)} can only be "
                f"simulated (set them to 0 or use backend.kind pybullet)"
            )
        if abs(self.world.time_step - FRANKA_PERIOD) > 1e-12:
            raise ValueError(
                f"world.time_step: libfranka controls at 1 kHz; the Franka backend needs "
                f"{FRANKA_PERIOD} s, not {self.world.time_step} s"
            )
        if tuple(self.world.gravity) != (0.0, 0.0, -9.81):
            raise ValueError(
                "backend.kind franka: world.gravity must be (0, 0, -9.81), the Earth's "
                "(the robots compensate the real one)"
            )
        return self

    @pydantic.model_validator(mode="after")
    def _kerf_fits_blade(self) -> ExperimentConfig:
        if self.world.wood.kerf_width <= self.world.saw.blade_thickness:
            raise ValueError(
                f"world.wood.kerf_width ({self.world.wood.kerf_width} m) must exceed "
                f"world.saw.blade_thickness ({self.world.saw.blade_thickness} m)"
            )
        return self

"""The sawing finite state machine: one shared saw reference for both robots.

approach → engage → saw → retract → done, and safe-stop from any state on a fault.

* **approach**: quintic from the saw's start pose to a hover pose above the kerf, at the +y end
  of the stroke range (robot A pulls first).
* **engage**: the reference descends at ``engage_speed`` with the desired normal force as
  feed-forward, until the measured normal force on the wood reaches
  ``engage_force_fraction``·|F_z| for ``engage_settle`` seconds; timeout → safe-stop.
* **saw**: ``strokes`` alternating quintic strokes along y starting from the *measured* saw
  position at contact (as the paper's planner, which reads the current pose), with the
  desired F_z as feed-forward on each hand; with ``follow_cut`` the reference's z goes down
  with the measured cut depth (else it stays at the contact height). Even strokes move the saw toward −y (robot A at
  the −y end pulls), odd strokes toward +y (robot B pulls).
* **retract**: quintic up by ``retract_height``, no feed-forward; then **done**.
* **safe-stop**: hold the measured pose, no feed-forward, until the end.

Each robot's hand reference is the saw reference composed with the handle's fixed placement
in the saw frame (:meth:`SawReference.hand`), so both hands follow one rigid saw.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numba import njit

from controllers.errors import ControllerError
from controllers.trajectory import QuinticSegment, SegmentSequence, stroke_sequence
from framework.core.controller import CartesianReference


@njit(cache=True)
def rigid_attachment_motion(
    position,
    rotation,
    velocity,
    angular_velocity,
    offset,
    offset_rotation,
    out_position,
    out_rotation,
    out_velocity,
):
    """Pose and velocity of a point rigidly attached to a moving body, into ``out_position``
    (3,), ``out_rotation`` (3, 3) and ``out_velocity`` (3,) (compiled: 1 kHz, per hand; the
    arrays passed in, as an array a compiled call returns costs more to box than the call).

    With r = R o: p + r [m], R R_o, v + ω × r [m/s] — o and R_o the point's placement in the
    body frame, (p, R, v, ω) the body's pose and twist in W.
    """
    r = rotation @ offset
    w = angular_velocity
    out_position[:] = position + r
    out_rotation[:] = rotation @ offset_rotation
    out_velocity[0] = velocity[0] + (w[1] * r[2] - w[2] * r[1])
    out_velocity[1] = velocity[1] + (w[2] * r[0] - w[0] * r[2])
    out_velocity[2] = velocity[2] + (w[0] * r[1] - w[1] * r[0])


class Phase(enum.Enum):
    APPROACH = "approach"
    ENGAGE = "engage"
    SAW = "saw"
    RETRACT = "retract"
    DONE = "done"
    SAFE_STOP = "safe_stop"


@dataclass(frozen=True)
class SawingPlan:
    """Task parameters (SI units)."""

    hover_position: np.ndarray  # [m] saw centre above the kerf, at the start of stroke 0
    rotation: np.ndarray  # desired saw orientation (3, 3) in W
    stroke_length: float  # [m]
    stroke_period: float  # [s]
    strokes: int
    desired_force_z: float  # [N] on each hand, negative = pushing down
    approach_time: float = 2.0  # [s]
    engage_speed: float = 0.02  # [m/s]
    engage_timeout: float = 3.0  # [s]
    engage_force_fraction: float = 0.8  # [-]
    engage_settle: float = 0.1  # [s]
    retract_height: float = 0.05  # [m]
    retract_time: float = 1.0  # [s]
    stroke_axis: tuple[float, float, float] = (0.0, 1.0, 0.0)
    follow_cut: bool = False  # lower the saw-phase reference by the cut depth since contact


@dataclass(frozen=True)
class Transition:
    t: float
    source: Phase
    target: Phase
    reason: str


class SawReference(NamedTuple):
    """Desired saw-centre motion in W at one tick.

    Attributes:
        phase: FSM state.
        position, rotation: Saw centre pose [m].
        velocity, angular_velocity: Saw centre twist [m/s, rad/s].
        force_z: Feed-forward normal force of each hand [N].
        stroke: Index of the current stroke (−1 outside the saw phase).
        direction: −1 while the saw moves toward −y (A pulls), +1 toward +y (B pulls), 0 otherwise.
    """

    phase: Phase
    position: np.ndarray
    rotation: np.ndarray
    velocity: np.ndarray
    angular_velocity: np.ndarray
    force_z: float
    stroke: int = -1
    direction: int = 0

    def hand(
        self, translation: np.ndarray, rotation: np.ndarray, goal_offset: np.ndarray | None = None
    ) -> CartesianReference:
        """Reference of a hand rigidly holding the handle placed at (translation [m], rotation) in
        the saw frame, shifted by the robot's planner goal error ``goal_offset`` [m] (W)."""
        position, hand_rotation, velocity = np.empty(3), np.empty((3, 3)), np.empty(3)
        rigid_attachment_motion(
            self.position,
            self.rotation,
            self.velocity,
            self.angular_velocity,
            translation,
            rotation,
            position,
            hand_rotation,
            velocity,
        )
        wrench = np.zeros(6)
        wrench[2] = self.force_z
        if goal_offset is not None:
            position += goal_offset
        return CartesianReference(position, hand_rotation, velocity, self.angular_velocity, wrench)


@dataclass
class SawingFSM:
    """Drives :class:`SawReference` from time, the measured saw pose and the normal force."""

    plan: SawingPlan
    transitions: list[Transition] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.phase: Phase | None = None
        self._segment: QuinticSegment | SegmentSequence | None = None
        self._phase_start = 0.0
        self._hold: np.ndarray | None = None
        self._force_since: float | None = None
        self._cut_at_contact = 0.0
        self._cut_offset = 0.0  # [m] how far the reference has followed the cut

    def _enter(self, t: float, phase: Phase, reason: str) -> None:
        if self.phase is not None:
            self.transitions.append(Transition(t, self.phase, phase, reason))
        self.phase = phase
        self._phase_start = t

    def start(self, t: float, saw_position: np.ndarray, saw_rotation: np.ndarray) -> None:
        """Begin the approach from the measured saw pose."""
        self.transitions.clear()
        self.phase = None
        self._cut_at_contact = self._cut_offset = 0.0
        self._enter(t, Phase.APPROACH, "start")
        self._segment = QuinticSegment(
            np.asarray(saw_position, dtype=float),
            self.plan.hover_position,
            self.plan.approach_time,
            t,
            saw_rotation,
            self.plan.rotation,
        )

    def fault(self, t: float, reason: str, saw_position: np.ndarray) -> None:
        """Enter safe-stop (once), holding ``saw_position``."""
        if self.phase not in (Phase.SAFE_STOP, Phase.DONE):
            self._enter(t, Phase.SAFE_STOP, reason)
            self._hold = np.asarray(saw_position, dtype=float).copy()

    def _still(self, position: np.ndarray, force_z: float) -> SawReference:
        zero = np.zeros(3)
        return SawReference(self.phase, position, self.plan.rotation, zero, zero, force_z)

    def step(
        self, t: float, saw_position: np.ndarray, normal_force: float, cut_depth: float = 0.0
    ) -> SawReference:
        """Advance to time ``t`` [s] given the measured saw centre [m], normal force [N, ≥ 0] and
        cut depth [m] (used with ``plan.follow_cut`` only)."""
        if self.phase is None:
            raise ControllerError("call start() before step()")
        self._advance(t, saw_position, normal_force, cut_depth)
        return self._reference(t)

    def _advance(
        self, t: float, saw_position: np.ndarray, normal_force: float, cut_depth: float
    ) -> None:
        """The phase transitions at time ``t`` (module docstring)."""
        plan = self.plan
        if plan.follow_cut and self.phase is Phase.SAW:
            self._cut_offset = cut_depth - self._cut_at_contact
        if self.phase is Phase.APPROACH and t >= self._segment.end:
            self._enter(t, Phase.ENGAGE, "hover pose reached")
            self._force_since = None
        if self.phase is Phase.ENGAGE:
            target = plan.engage_force_fraction * abs(plan.desired_force_z)
            if normal_force >= target:
                self._force_since = t if self._force_since is None else self._force_since
                if t - self._force_since >= plan.engage_settle:
                    self._start_strokes(t, saw_position, cut_depth)
            else:
                self._force_since = None
            if self.phase is Phase.ENGAGE and t - self._phase_start > plan.engage_timeout:
                self.fault(
                    t,
                    f"engage timeout: normal force {normal_force:.2f} N < {target:.2f} N",
                    saw_position,
                )
        if self.phase is Phase.SAW and t >= self._segment.end:
            self._enter(t, Phase.RETRACT, f"{plan.strokes} strokes done")
            p = self._segment.segments[-1].p1 - np.array([0.0, 0.0, self._cut_offset])
            self._segment = QuinticSegment(
                p,
                p + np.array([0.0, 0.0, plan.retract_height]),
                plan.retract_time,
                t,
                plan.rotation,
                plan.rotation,
            )
        if self.phase is Phase.RETRACT and t >= self._segment.end:
            self._enter(t, Phase.DONE, "retracted")
            self._hold = self._segment.p1.copy()

    def _reference(self, t: float) -> SawReference:
        """The saw reference of the current phase at time ``t``."""
        plan, phase = self.plan, self.phase
        if phase is Phase.SAW:
            stroke = self._segment.index_at(t)
            sample = self._segment.segments[stroke].sample(t)
            position = sample.position
            if self._cut_offset:
                position = position - np.array([0.0, 0.0, self._cut_offset])
            return SawReference(
                phase,
                position,
                sample.rotation,
                sample.velocity,
                sample.angular_velocity,
                plan.desired_force_z,
                stroke,
                -1 if stroke % 2 == 0 else 1,
            )
        if phase is Phase.DONE or phase is Phase.SAFE_STOP:
            return self._still(self._hold, 0.0)
        if phase is Phase.ENGAGE:
            descent = plan.engage_speed * (t - self._phase_start)
            p = plan.hover_position - np.array([0.0, 0.0, descent])
            zero = np.zeros(3)
            v = np.array([0.0, 0.0, -plan.engage_speed])
            return SawReference(phase, p, plan.rotation, v, zero, plan.desired_force_z)
        sample = self._segment.sample(t)
        return SawReference(
            phase,
            sample.position,
            sample.rotation,
            sample.velocity,
            sample.angular_velocity,
            0.0,
        )

    def _start_strokes(self, t: float, saw_position: np.ndarray, cut_depth: float) -> None:
        self._enter(t, Phase.SAW, "normal force reached")
        self._cut_at_contact, self._cut_offset = cut_depth, 0.0
        self._segment = planned_strokes(self.plan, saw_position, t)


def planned_strokes(plan: SawingPlan, saw_position: np.ndarray, t0: float) -> SegmentSequence:
    """The saw-centre reference of the saw phase started at ``t0`` [s] from ``saw_position`` [m]
    (the kerf fixes x: the planned line's x is kept)."""
    start = np.array(saw_position, dtype=float)
    start[0] = plan.hover_position[0]
    return stroke_sequence(
        start,
        np.array(plan.stroke_axis),
        plan.stroke_length,
        plan.stroke_period,
        plan.strokes,
        t0,
        plan.rotation,
    )


def sample_strokes(
    strokes: SegmentSequence, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The stroke reference at the control rate: (t (N,) [s], saw centre (N, 3) [m], stroke
    index (N,))."""
    t = np.arange(strokes.start, strokes.end, dt)
    index = np.array([strokes.index_at(ti) for ti in t])
    positions = np.array(
        [strokes.segments[i].sample(ti).position for i, ti in zip(index, t, strict=True)]
    )
    return t, positions, index

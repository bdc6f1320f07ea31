r"""``stiffcast view RECORDING|RUN -o out.rrd``: the whole chain on one Rerun timeline.

Everything is logged in W (the task frame: z up, y along the saw) on the timeline ``time``
[s], so a recording of people and a run of robots open in the same 3D view:

* **a recording** (a recording folder or an Azure Kinect ``.mkv``, its depth registered to the
  colour camera; with ``--tracks`` the extraction's output): each frame's
  depth back-projected and taken into W by the camera pose, as a point cloud (every
  ``cloud_stride``-th pixel); each subject's shoulder, elbow and wrist and the two bones; its
  CDS (:func:`learning.cds.cds_stiffness`) as an ellipsoid about the wrist with semi-axes
  √λ_i · ``stiffness_scale`` along the CDS eigenvectors;
* **a run** (a run folder of ``stiffcast run``): each arm's joint origins as a line strip (its
  links posed from the logged joints by Pinocchio), its TCP and desired point, its measured
  force as an arrow, its commanded stiffness as an ellipsoid, the saw as a box, and the
  stroke's leader (from the measured forces) as the colour and a text entry; K_yy, F_y and the
  z errors as scalar plots.

``rerun-sdk`` is an optional extra (``pip install 'stiffcast[view]'``), imported only here.
``--spawn`` also opens a viewer where one can run.
"""

from __future__ import annotations

import contextlib
from pathlib import Path

import numpy as np

from framework.core.errors import StiffcastError
from framework.core.extras import import_extra
from framework.core.npz_io import atomic_path

LEADER, FOLLOWER, NEUTRAL = (220, 40, 40), (40, 90, 220), (120, 120, 120)


def stiffness_ellipsoid(K: np.ndarray, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """(half sizes √λ_i · scale [m] (3,), quaternion (x, y, z, w) of K's eigenvector frame)."""
    from scipy.spatial.transform import Rotation

    eigenvalues, vectors = np.linalg.eigh(0.5 * (K + K.T))
    if np.linalg.det(vectors) < 0:
        vectors[:, 2] *= -1.0
    half = np.sqrt(np.clip(eigenvalues, 0.0, None)) * scale
    return half, Rotation.from_matrix(vectors).as_quat()


def write_timeline(
    source: Path,
    output: Path | None,
    tracks: Path | None = None,
    spawn: bool = False,
    cloud_stride: int = 4,
    camera_pose: Path | None = None,
    stiffness_scale: float = 0.004,
) -> int:
    """Log ``source`` (a run folder, a recording folder or an Azure Kinect recording) to
    ``output`` (.rrd) and/or a spawned viewer; returns the number of time steps logged.
    Written to a temporary file renamed into place, so a failure leaves no half-written
    recording. ``camera_pose`` (a recording's camera_pose.yaml) replaces the recording's own
    pose (an Azure Kinect recording carries none: its cloud is then in the camera's frame)."""
    from perception.pipeline import is_azure_kinect

    rr = import_extra("rerun", "view", "view", "rerun-sdk")
    is_run = (source / "log.npz").is_file()
    if not (is_run or (source / "intrinsics.yaml").is_file() or is_azure_kinect(source)):
        raise StiffcastError(
            f"{source}: neither a run folder (log.npz), a recording folder (intrinsics.yaml) "
            "nor an Azure Kinect recording (.mkv)"
        )
    stream = rr.RecordingStream("stiffcast")
    if spawn:
        rr.spawn(connect=False)  # the viewer, listening for the stream below
    with contextlib.ExitStack() as stack:
        sinks = [rr.GrpcSink()] if spawn else []
        if output is not None:
            sinks.append(rr.FileSink(str(stack.enter_context(atomic_path(output)))))
        stream.set_sinks(*sinks)
        try:
            if is_run:
                steps = _log_run(rr, stream, source, stiffness_scale)
            else:
                steps = _log_recording(
                    rr, stream, source, tracks, cloud_stride, stiffness_scale, camera_pose
                )
        finally:
            stream.flush()
            stream.disconnect()
    return steps


# -- a run ------------------------------------------------------------------------------------
def _log_run(rr, stream, run: Path, scale: float) -> int:
    from sim.episode_log import read_run
    from sim.metrics import stroke_leaders
    from sim.setup import build_scene

    log, config = read_run(run)
    scene = build_scene(config)
    leaders = dict(enumerate(stroke_leaders(log)))
    saw = config.world.saw
    half = [0.5 * saw.blade_thickness, 0.5 * saw.length, 0.5 * saw.blade_height]
    _static_wood(rr, stream, config)
    for row, t in enumerate(log["t"]):
        stream.set_time("time", duration=float(t))
        stroke = int(log["stroke"][row])
        leader = leaders.get(stroke, "-") if stroke >= 0 else "-"
        stream.log(
            "world/saw",
            rr.Boxes3D(
                centers=[log["saw_position"][row]],
                half_sizes=[half],
                quaternions=[_quaternion(log["saw_rotation"][row])],
                colors=[(150, 110, 60)],
            ),
        )
        for name, model in scene.models.items():
            colour = NEUTRAL if leader == "-" else LEADER if name == leader else FOLLOWER
            _log_arm(rr, stream, log, row, name, model, colour, scale)
        if row == 0 or stroke != int(log["stroke"][row - 1]):
            stream.log("world/leader", rr.TextLog(f"stroke {stroke}: leader {leader}"))
    return len(log["t"])


def _log_arm(rr, stream, log, row, name, model, colour, scale) -> None:
    import pinocchio as pin

    q = log[f"{name}_q"][row]
    pin.forwardKinematics(model.model, model.data, q)
    joints = [model.data.oMi[i].translation for i in range(1, model.model.njoints)]
    x = log[f"{name}_position"][row]
    base = f"world/robot_{name}"
    stream.log(f"{base}/links", rr.LineStrips3D([[*joints, x]], colors=[colour], radii=[0.02]))
    stream.log(f"{base}/tcp", rr.Points3D([x], colors=[colour], radii=[0.012]))
    stream.log(f"{base}/desired", rr.Points3D([log[f"{name}_desired"][row]], radii=[0.008]))
    force = np.nan_to_num(log[f"{name}_reactive_force"][row])
    stream.log(f"{base}/force", rr.Arrows3D(origins=[x], vectors=[0.01 * force], colors=[colour]))
    half, quaternion = stiffness_ellipsoid(log[f"{name}_stiffness_commanded"][row], scale)
    stream.log(
        f"{base}/stiffness",
        rr.Ellipsoids3D(centers=[x], half_sizes=[half], quaternions=[quaternion], colors=[colour]),
    )
    stream.log(f"plots/K_yy/{name}", rr.Scalars(log[f"{name}_stiffness_commanded"][row][1, 1]))
    stream.log(f"plots/F_y/{name}", rr.Scalars(force[1]))
    stream.log(f"plots/e_z/{name}", rr.Scalars(log[f"{name}_error"][row][2]))


def _static_wood(rr, stream, config) -> None:
    wood = config.world.wood
    centre = np.array(wood.position) - [0.0, 0.0, 0.5 * wood.size[2]]
    stream.log(
        "world/wood",
        rr.Boxes3D(
            centers=[centre], half_sizes=[0.5 * np.array(wood.size)], colors=[(200, 170, 120)]
        ),
        static=True,
    )


def _quaternion(rotation: np.ndarray) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(rotation).as_quat()


# -- a recording ------------------------------------------------------------------------------
def _log_recording(
    rr, stream, folder: Path, tracks: Path | None, stride: int, scale, camera_pose: Path | None
) -> int:
    from framework.core.keypoint_tracks import load_tracks
    from learning.cds import cds_stiffness
    from perception.camera import load_camera_pose
    from perception.pipeline import open_recording

    recording = open_recording(folder)
    pose = load_camera_pose(camera_pose) if camera_pose is not None else recording.camera_pose
    intr = recording.intrinsics
    subjects = load_tracks(tracks).subjects if tracks is not None else {}
    cds = {n: cds_stiffness(s.shoulder, s.elbow, s.wrist) for n, s in subjects.items()}
    rows = np.arange(0, intr.height, stride)[:, None]
    cols = np.arange(0, intr.width, stride)[None, :]
    u, v = np.broadcast_arrays(cols, rows)
    steps = 0
    for frame in recording.frames(color=False):
        stream.set_time("time", duration=float(frame.t))
        z = frame.depth[::stride, ::stride]
        seen = np.isfinite(z) & (z > 0)
        points = intr.deproject(u[seen], v[seen], z[seen])
        if pose is not None:
            points = pose.to_world(points)
        stream.log("world/depth", rr.Points3D(points, radii=[0.004], colors=[(160, 160, 160)]))
        for name, subject in subjects.items():
            _log_subject(rr, stream, name, subject, cds[name], frame.t, scale)
        steps += 1
    return steps


def _log_subject(rr, stream, name, subject, cds, t: float, scale: float) -> None:
    i = int(np.argmin(np.abs(subject.t - t)))
    base = f"world/person_{name}"
    if abs(subject.t[i] - t) > 1e-3 or not subject.valid[i]:
        stream.log(base, rr.Clear(recursive=True))
        return
    joints = np.array([subject.shoulder[i], subject.elbow[i], subject.wrist[i]])
    stream.log(f"{base}/joints", rr.Points3D(joints, radii=[0.02], labels=["S", "E", "W"]))
    stream.log(f"{base}/bones", rr.LineStrips3D([joints], radii=[0.01]))
    if cds.valid[i]:
        half, quaternion = stiffness_ellipsoid(cds.K[i], scale)
        stream.log(
            f"{base}/cds",
            rr.Ellipsoids3D(centers=[joints[2]], half_sizes=[half], quaternions=[quaternion]),
        )

"""From a recording to 3D arm keypoint tracks in W (``stiffcast extract``).

Per frame: 2D arm keypoints of every person (a pose backend) → identities A/B by continuity
(:class:`IdentityTracker`) → each subject's keypoints smoothed over time (``keypoint_smoothing``,
:func:`smoothed_keypoints`; the depth is read half a window later, when the frames after it
are in) → the frame added to the subject's arm model (:class:`perception.arm_model.ArmRecording`:
the detections, the depth sampled along and across its segments and around its shoulder) and
its limbs' widths measured (:mod:`~perception.extraction.limb_widths`).

Over the recording: each subject's arm model — joint centres per frame and the person's
constants — fitted by robust least squares, alone, with its torso, and with the two subjects'
wrists in the saw's plane (:func:`~perception.extraction.arm_models.fit_arm_models`); a frame
is valid where its keypoints were detected and the model explains enough of its depth, and a
gap of at most ``max_model_gap`` frames without keypoints is carried by the fit and marked
(``S_filled``) → camera to W (``camera_pose.yaml``). Without a camera pose the task frame is
estimated from the saw line (:func:`task_frame_from_saw_line`: y from subject A's mean wrist
to subject B's, z the image's up made orthogonal to it, origin between the wrists), and the
report says so.

The steps, one module each: :mod:`~perception.extraction.settings`,
:mod:`~perception.extraction.identity`, :mod:`~perception.extraction.reading`,
:mod:`~perception.extraction.depth_sampling`, :mod:`~perception.extraction.limb_widths`,
:mod:`~perception.extraction.arm_models`, :mod:`~perception.extraction.saw_plane`,
:mod:`~perception.extraction.bones`, :mod:`~perception.extraction.smoothing`,
:mod:`~perception.extraction.report`, composed in :mod:`~perception.extraction.method`.
"""

from perception.extraction.method import extract_tracks
from perception.extraction.report import ExtractionReport, SubjectQuality
from perception.extraction.settings import BODY_KEYS, ExtractionSettings, SubjectSeed

__all__ = [
    "BODY_KEYS",
    "ExtractionReport",
    "ExtractionSettings",
    "SubjectQuality",
    "SubjectSeed",
    "extract_tracks",
]

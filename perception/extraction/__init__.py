"""From a recording to 3D arm keypoint tracks in W (``stiffcast extract``).

Per frame: 2D arm keypoints of every person (a pose backend) → identities A/B by continuity
(:class:`IdentityTracker`) → each subject's keypoints smoothed over time by the same filter as
the tracks below (``keypoint_smoothing``, :func:`smoothed_keypoints`; the depth is read half a
window later, when the frames after it are in) → depth at each keypoint: the median of the
valid depth pixels in a small window around it (the paper's "closest proximity pixels"; 0/NaN
pixels are skipped) →
outliers (depth further than ``outlier_depth`` from the median of that person's three
keypoints) dropped → deprojection of the visible surface point, which lies ``surface_offset``
in front of the joint centre, so the joint is that far further along the viewing ray (the
elbow's and wrist's offsets from the subject's measured limb radii, the shoulder's measured over
the recording from its upper arm's axis) → camera
to W (``camera_pose.yaml``). Without a camera pose the task frame is estimated from the saw line
(:func:`task_frame_from_saw_line`: y from subject A's mean wrist to subject B's, z the image's
up made orthogonal to it, origin between the wrists), and the report says so.

A limb that runs from a joint toward the camera hides the joint behind its own side: the ray
meets the cylinder r/sin θ before the joint rather than r (:func:`slanted_surface_offsets`,
from a first estimate of the arm). An elbow drawn back behind the torso takes the torso's
depth (2–3 cm too close on the synthetic recordings, in about a third of the frames): since
occlusion can only bring the measured depth forward, an elbow whose depth puts it more than
``occlusion_margin`` in front of the line of its visible upper arm is moved back along its ray
to that line (:func:`distance_to_upper_arm`), and the report counts the elbows so moved.

Over the recording, two one-sided models of the arm (a reading is never moved forward): each
wrist lies on its subject's plane parallel to the saw's kerf (:func:`saw_planes`), which places
wrists without depth or hidden in front of it; each elbow is kept at the subject's bone lengths
from its shoulder and wrist where the segments constrain its depth
(:func:`elbows_from_bone_lengths`). The report counts both.

Over time: gaps of at most ``max_gap`` frames between valid frames are filled by linear
interpolation; gaps of up to ``max_model_gap`` frames by the arm model
(:func:`fill_gaps_with_bones`: interpolation that keeps the subject's measured upper-arm and
forearm lengths, refused when it would move a joint more than ``max_fill_correction``); both
are counted in the report and marked in the tracks file (``S_filled``); longer gaps stay
invalid — nothing is invented silently. Each run of valid frames is then smoothed by a
quadratic Savitzky–Golay filter with its 3 dB cutoff at ``smoothing_cutoff`` (2 Hz: 9 frames
at 20 Hz, :func:`smoothing_window`): 2 px of keypoint noise is ≈ 1 cm at 2.5 m, and a sawing
stroke of 1–2 s moves the arm well below 2 Hz.

The steps, one module each: :mod:`~perception.extraction.settings`, :mod:`~perception.extraction.identity`,
:mod:`~perception.extraction.depth_sampling`, :mod:`~perception.extraction.segment_lines`,
:mod:`~perception.extraction.saw_plane`, :mod:`~perception.extraction.bones`,
:mod:`~perception.extraction.smoothing`, :mod:`~perception.extraction.limb_widths`,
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

from __future__ import annotations

import dataclasses

import pytest

from perception.synthetic_recording import RenderSpec, draw_render_spec, write_synthetic_recording

#: The draw of the shared recording's bodies: upper arms 4.5 / 3.6 cm, forearms 3.7 / 2.7 cm,
#: girdles 6.5 / 4.1 cm, torsos 19 / 17 cm (the extractor assumes 5 / 4 cm radii where it cannot
#: measure them).
BODY_SEED = 7


@pytest.fixture(scope="session")
def recording(tmp_path_factory):
    """A 4 s synthetic recording: 20 % depth holes, 2 px keypoint noise (the issue's conditions),
    its two people's limb radii, girdles and torsos drawn (:func:`draw_render_spec`'s bodies,
    not the extractor's assumed radii) and the default camera."""
    base = RenderSpec()
    spec = dataclasses.replace(
        base,
        bodies=draw_render_spec(BODY_SEED).bodies,
        hole_fraction=0.2,
        keypoint_noise_px=2.0,
        motion=dataclasses.replace(base.motion, duration=4.0),
    )
    folder = tmp_path_factory.mktemp("rec") / "recording"
    truth = write_synthetic_recording(folder, spec, progress=False)
    return folder, truth

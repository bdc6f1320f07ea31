"""Malformed inputs of every kind, refused where they enter: the exit code, one line naming the
file, key or argument, no traceback, and nothing new under the output location.

The commands run in this process (``framework.app.cli.main``) to keep the table fast; the
malformed files are built in ``tmp_path`` from the project's own valid ones.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from framework.app.cli import main
from framework.npz_io import read_npz

REPO = Path(__file__).resolve().parents[2]
CONFIGS = REPO / "configs"
DATA = REPO / "data"


def rewrite_npz(source: Path, target: Path, **changes) -> Path:
    arrays = read_npz(source)
    arrays.update(changes)
    for key in [k for k, v in changes.items() if v is None]:
        arrays.pop(key)
    np.savez(target, **arrays)
    return target


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    """A tiny valid recording folder (0.5 s) to damage."""
    import dataclasses

    from perception.synthetic_recording import RenderSpec, write_synthetic_recording

    folder = tmp_path_factory.mktemp("rec") / "recording"
    base = RenderSpec()
    spec = dataclasses.replace(base, motion=dataclasses.replace(base.motion, duration=0.5))
    write_synthetic_recording(folder, spec, progress=False)
    return folder


def damaged_recording(recording: Path, tmp: Path, damage) -> Path:
    folder = tmp / "damaged"
    shutil.copytree(recording, folder)
    damage(folder)
    return folder


def edit_json(path: Path, change) -> None:
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data))


def tracks_case(tmp: Path, **changes) -> Path:
    return rewrite_npz(DATA / "demo_tracks.npz", tmp / "bad_tracks.npz", **changes)


def model_case(tmp: Path, **changes) -> Path:
    return rewrite_npz(DATA / "model_A.npz", tmp / "bad_model.npz", **changes)


def queries(tmp: Path, array) -> Path:
    path = tmp / "q.npy"
    np.save(path, array)
    return path


def config_with_model(tmp: Path, model: Path) -> Path:
    path = tmp / "learned.yaml"
    path.write_text(f"extends: {CONFIGS / 'e2_learned_y.yaml'}\nstiffness:\n  A:\n    params:\n"
                    f"      model: {model}\n")  # fmt: skip
    return path


def report_folder(tmp: Path, name: str, content: bytes) -> Path:
    folder = tmp / "some-run"
    folder.mkdir()
    (folder / name).write_bytes(content)
    return folder


# (case id, argv builder(tmp, recording) -> list[str], exit code, words the message must hold)
CASES = [
    # output locations
    ("learn -o a folder", lambda t, r: ["learn", str(DATA / "demo_tracks.npz"), "--subject", "A",
                                        "-o", str(t / "out")], 2, ["-o/--output", "is a folder"]),
    ("cds -o under a file", lambda t, r: ["cds", str(DATA / "demo_tracks.npz"), "-o",
                                          str(t / "out" / "afile" / "cds.npz")], 2, ["is a file, not a folder"]),
    ("run --root a file", lambda t, r: ["run", str(CONFIGS / "demo.yaml"), "--root",
                                        str(t / "out" / "afile")], 2, ["--root", "is a file"]),
    ("report --markdown a folder", lambda t, r: ["report", str(t), "--markdown", str(t / "out")],
     2, ["--markdown", "is a folder"]),
    ("plot-tracks -o a file", lambda t, r: ["plot-tracks", str(DATA / "demo_tracks.npz"), "-o",
                                            str(t / "out" / "afile")], 2, ["is a file, not a folder"]),
    # non-finite or absurd numbers in configs
    ("duration 1e12", lambda t, r: ["validate", str(CONFIGS / "demo.yaml"), "--set", "duration=1e12"],
     2, ["duration", "3600"]),
    ("seed -1", lambda t, r: ["validate", str(CONFIGS / "demo.yaml"), "--set", "seed=-1"], 2, ["seed"]),
    ("NaN gravity", lambda t, r: ["validate", str(CONFIGS / "demo.yaml"), "--set",
                                  "world.gravity=[0, 0, .nan]"], 2, ["world.gravity.2", "finite"]),
    ("inf impulse", lambda t, r: ["validate", str(CONFIGS / "demo.yaml"), "--set",
                                  "disturbances.impulses=[{time: 1, force: [.inf, 0, 0]}]"], 2,
     ["disturbances.impulses.0.force.0", "finite"]),
    ("inf stiffness", lambda t, r: ["validate", str(CONFIGS / "e2_constant_y.yaml"), "--set",
                                    "stiffness.A.params.diagonal=[0, .inf, 800]"], 2, ["stiffness.A.params.diagonal.1"]),
    ("payload -2", lambda t, r: ["validate", str(CONFIGS / "demo.yaml"), "--set",
                                 "disturbances.payload_mass_error=-2"], 2, ["disturbances.payload_mass_error"]),
    ("payload NaN", lambda t, r: ["validate", str(CONFIGS / "demo.yaml"), "--set",
                                  "disturbances.payload_mass_error=.nan"], 2, ["disturbances.payload_mass_error"]),
    # referenced files
    ("missing model", lambda t, r: ["validate", str(config_with_model(t, t / "none.npz"))], 1,
     ["none.npz", "not found"]),
    ("corrupt model", lambda t, r: ["validate", str(config_with_model(t, queries(t, np.zeros(3))))],
     1, ["q.npy"]),
    ("zero mean stiffness", lambda t, r: ["validate", str(config_with_model(
        t, model_case(t, mean_stiffness=np.zeros((3, 3)))))], 1, ["bad_model.npz", "mean_stiffness"]),
    ("NaN mean stiffness", lambda t, r: ["run", str(config_with_model(
        t, model_case(t, mean_stiffness=np.full((3, 3), np.nan)))), "--root", str(t / "out")], 1,
     ["bad_model.npz", "mean_stiffness"]),
    # tracks files
    ("0-d subjects", lambda t, r: ["learn", str(tracks_case(t, subjects=np.array("A"))), "--subject",
                                   "A", "-o", str(t / "out" / "m.npz")], 1, ["bad_tracks.npz", "'subjects'"]),
    ("string t", lambda t, r: ["cds", str(tracks_case(t, A_t=np.array(["0"] * 400))), "-o",
                               str(t / "out" / "c.npz")], 1, ["bad_tracks.npz", "'A_t'", "real numbers"]),
    ("string intrinsics", lambda t, r: ["cds", str(tracks_case(t, intrinsics=np.array("fx"))), "-o",
                                        str(t / "out" / "c.npz")], 1, ["'intrinsics'"]),
    ("NaN timestamps", lambda t, r: ["learn", str(tracks_case(t, A_t=np.full(400, np.nan))), "--subject",
                                     "A", "-o", str(t / "out" / "m.npz")], 1, ["'A_t'", "NaN"]),
    ("zero-length arm", lambda t, r: ["cds", str(tracks_case(t, A_elbow=read_npz(DATA / "demo_tracks.npz")["A_shoulder"],
                                                             A_wrist=read_npz(DATA / "demo_tracks.npz")["A_shoulder"])),
                                      "-o", str(t / "out" / "c.npz")], 1, ["subject A", "valid CDS"]),
    ("zero-length arm, learn", lambda t, r: ["learn", str(tracks_case(t, A_elbow=read_npz(DATA / "demo_tracks.npz")["A_shoulder"],
                                                                      A_wrist=read_npz(DATA / "demo_tracks.npz")["A_shoulder"])),
                                             "--subject", "A", "-o", str(t / "out" / "m.npz")], 1, ["subject A"]),
    # model files
    ("0-d input_dims", lambda t, r: ["predict", str(model_case(t, input_dims=np.array(0))),
                                     str(queries(t, np.zeros((2, 2)))), "-o", str(t / "out" / "K.npy")], 1, ["'input_dims'"]),
    ("float input_dims", lambda t, r: ["predict", str(model_case(t, input_dims=np.array([0.0, 1.9]))),
                                       str(queries(t, np.zeros((2, 2)))), "-o", str(t / "out" / "K.npy")], 1, ["'input_dims'", "integers"]),
    ("vector alpha1", lambda t, r: ["predict", str(model_case(t, alpha1=np.array([1.0, 2.0]))),
                                    str(queries(t, np.zeros((2, 2)))), "-o", str(t / "out" / "K.npy")], 1, ["'alpha1'"]),
    ("string alpha1", lambda t, r: ["predict", str(model_case(t, alpha1=np.array("1"))),
                                    str(queries(t, np.zeros((2, 2)))), "-o", str(t / "out" / "K.npy")], 1, ["'alpha1'"]),
    # queries
    ("string queries", lambda t, r: ["predict", str(DATA / "model_A.npz"), str(queries(t, np.array([["a", "b"]]))),
                                     "-o", str(t / "out" / "K.npy")], 1, ["q.npy", "real numbers"]),
    ("npz as queries", lambda t, r: ["predict", str(DATA / "model_A.npz"), str(DATA / "model_B.npz"),
                                     "-o", str(t / "out" / "K.npy")], 1, ["model_B.npz", ".npz"]),
    ("huge queries", lambda t, r: ["predict", str(DATA / "model_A.npz"), str(queries(t, np.full((2, 2), 1e154))),
                                   "-o", str(t / "out" / "K.npy")], 1, ["q.npy"]),
    ("complex queries", lambda t, r: ["predict", str(DATA / "model_A.npz"), str(queries(t, np.zeros((2, 2)) + 1j)),
                                      "-o", str(t / "out" / "K.npy")], 1, ["q.npy", "complex"]),
    # recordings
    ("people [1]", lambda t, r: ["extract", str(damaged_recording(r, t, lambda d: edit_json(
        d / "openpose" / "000002_keypoints.json", lambda j: j.update(people=[1])))), "-o", str(t / "out" / "tr.npz")],
     1, ["000002_keypoints.json", "people"]),
    ("string keypoints", lambda t, r: ["extract", str(damaged_recording(r, t, lambda d: edit_json(
        d / "openpose" / "000001_keypoints.json",
        lambda j: j["people"][0].update(pose_keypoints_2d=["x"] * 75)))), "-o", str(t / "out" / "tr.npz")],
     1, ["000001_keypoints.json", "numbers"]),
    ("fx inf", lambda t, r: ["extract", str(damaged_recording(r, t, lambda d: (d / "intrinsics.yaml").write_text(
        (d / "intrinsics.yaml").read_text().replace("fx:", "fx: .inf\nold_fx:")))), "-o", str(t / "out" / "tr.npz")],
     1, ["intrinsics"]),
    ("NaN camera translation", lambda t, r: ["extract", str(damaged_recording(r, t, lambda d: (d / "camera_pose.yaml").write_text(
        "rotation: [1, 0, 0, 0, 1, 0, 0, 0, 1]\ntranslation: [.nan, 0, 0]\n"))), "-o", str(t / "out" / "tr.npz")],
     1, ["translation", "finite"]),
    # reports
    ("non-UTF-8 metrics", lambda t, r: ["report", str(report_folder(t, "metrics.json", b"\xff\xfe{"))], 1,
     ["metrics.json"]),
    ("summary without runs", lambda t, r: ["report", str(report_folder(t, "summary.json", b'{"name": "x"}'))], 1,
     ["summary.json", "runs"]),
    ("runs: 5", lambda t, r: ["report", str(report_folder(t, "summary.json", b'{"runs": 5}'))], 1,
     ["summary.json", "runs"]),
    ("missing report path", lambda t, r: ["report", str(t / "nothing-here")], 1, ["does not exist"]),
    # arguments
    ("synth-demo --duration 0", lambda t, r: ["synth-demo", "--duration", "0", "-o", str(t / "out" / "rec")], 2, ["--duration"]),
    ("synth-demo --duration -1", lambda t, r: ["synth-demo", "--duration", "-1", "-o", str(t / "out" / "rec")], 2, ["--duration"]),
    ("synth-demo --duration nan", lambda t, r: ["synth-demo", "--duration", "nan", "-o", str(t / "out" / "rec")], 2, ["--duration", "finite"]),
    ("synth-demo --holes 1.5", lambda t, r: ["synth-demo", "--holes", "1.5", "-o", str(t / "out" / "rec")], 2, ["--holes"]),
    ("synth-demo --holes -1", lambda t, r: ["synth-demo", "--holes", "-1", "-o", str(t / "out" / "rec")], 2, ["--holes"]),
    ("synth-demo --noise-px nan", lambda t, r: ["synth-demo", "--noise-px", "nan", "-o", str(t / "out" / "rec")], 2, ["--noise-px"]),
    ("learn --components 0", lambda t, r: ["learn", str(DATA / "demo_tracks.npz"), "--subject", "A", "--components", "0",
                                           "-o", str(t / "out" / "m.npz")], 2, ["--components", "at least 1"]),
    ("learn --components -3", lambda t, r: ["learn", str(DATA / "demo_tracks.npz"), "--subject", "A", "--components", "-3",
                                            "-o", str(t / "out" / "m.npz")], 2, ["--components", "at least 1"]),
    ("stability --samples 0", lambda t, r: ["stability", str(CONFIGS / "e2_constant_y.yaml"), "--samples", "0"], 2, ["--samples"]),
]  # fmt: skip


def test_existing_outputs_are_overwritten_and_new_folders_created(tmp_path, capsys):
    """The checks refuse only what cannot work: an existing file is replaced, a missing
    folder chain is created."""
    target = tmp_path / "K.npy"
    target.write_bytes(b"old")
    q = queries(tmp_path, np.zeros((2, 2)))
    code, err = run_cli(["predict", str(DATA / "model_A.npz"), str(q), "-o", str(target)], capsys)
    assert code == 0, err
    assert np.load(target).shape == (2, 3, 3)
    code, err = run_cli(["plot-tracks", str(DATA / "demo_tracks.npz"), "-o",
                         str(tmp_path / "new" / "deeper")], capsys)  # fmt: skip
    assert code == 0, err
    assert any((tmp_path / "new" / "deeper").iterdir())


def run_cli(argv: list[str], capsys) -> tuple[int, str]:
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse
        code = exc.code
    captured = capsys.readouterr()
    return code, captured.err


def listing(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


@pytest.mark.parametrize(("case", "argv", "code", "words"), CASES, ids=[c[0] for c in CASES])
def test_malformed_input_is_refused_cleanly(case, argv, code, words, tmp_path, recording, capsys,
                                            monkeypatch):  # fmt: skip
    monkeypatch.delenv("STIFFCAST_DEBUG", raising=False)
    out = tmp_path / "out"
    out.mkdir()
    (out / "afile").write_text("a regular file")
    args = argv(tmp_path, recording)
    before = listing(out)
    exit_code, err = run_cli(args, capsys)
    assert exit_code == code, (case, err)
    assert "Traceback" not in err and "internal error" not in err, err
    lines = [line for line in err.splitlines() if line.strip()]
    message = lines[-1]
    for word in words:
        assert word in err, (case, word, err)
    # one error line, "stiffcast…: error: …" (a config error lists its keys below it; argparse
    # prints its usage above it)
    assert len([ln for ln in lines if ln.startswith("stiffcast") and ": error:" in ln]) == 1, err
    assert message
    assert listing(out) == before  # nothing new, nothing half-written

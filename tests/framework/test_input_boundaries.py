"""Malformed inputs of every kind, refused where they enter: the exit code, one line naming the
file, key or argument, no traceback, and nothing new under the output location.

The commands run in this process (``framework.app.cli.main``) to keep the table fast; the
malformed files are built in ``tmp_path`` from the project's own valid ones.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

from framework.app.cli import main
from framework.core.npz_io import read_npz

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
    path.write_text(
        f"extends: {CONFIGS / 'e2_learned_y.yaml'}\nstiffness:\n  A:\n    params:\n"
        f"      model: {model}\n"
    )
    return path


def report_folder(tmp: Path, name: str, content: bytes) -> Path:
    folder = tmp / "some-run"
    folder.mkdir()
    (folder / name).write_bytes(content)
    return folder


def forged_npy(tmp: Path, shape=(10**6, 10**6)) -> Path:
    """A few bytes whose .npy header declares ``shape`` float64 values (8 TB for the default)."""
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        header, {"descr": "<f8", "fortran_order": False, "shape": shape}
    )
    path = tmp / "forged.npy"
    path.write_bytes(header.getvalue() + bytes(64))
    return path


def forged_tracks(tmp: Path) -> Path:
    """The bundled tracks with 'A_t' replaced by a forged header (10¹² timestamps)."""
    path = tmp / "forged_tracks.npz"
    with zipfile.ZipFile(DATA / "demo_tracks.npz") as src, zipfile.ZipFile(path, "w") as dst:
        for info in src.infolist():
            data = (
                forged_npy(tmp, (10**12,)).read_bytes()
                if info.filename == "A_t.npy"
                else src.read(info)
            )
            dst.writestr(info.filename, data)
    return path


def nested(depth: int) -> str:
    return "[" * depth + "]" * depth


def config_text(tmp: Path, name: str, text: str) -> Path:
    path = tmp / name
    path.write_text(f"extends: {CONFIGS / 'demo.yaml'}\n{text}")
    return path


def extends_chain(tmp: Path, length: int) -> Path:
    previous = CONFIGS / "demo.yaml"
    for i in range(length):
        path = tmp / f"chain{i}.yaml"
        path.write_text(f"extends: {previous}\n")
        previous = path
    return previous


def alias_bomb(tmp: Path) -> Path:
    lines = ['a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for i, name in enumerate("bcdefghi"):
        prev = "abcdefghi"[i]
        lines.append(f"{name}: &{name} [" + ",".join([f"*{prev}"] * 9) + "]")
    return config_text(tmp, "bomb.yaml", "\n".join(lines) + "\ndescription: *i\n")


def named_pipe(tmp: Path) -> Path:
    path = tmp / "pipe.yaml"
    os.mkfifo(path)
    return path


def looping_symlink(tmp: Path) -> Path:
    path = tmp / "loop"
    path.symlink_to(path)
    return path


def report_metrics(tmp: Path, text: bytes) -> Path:
    return report_folder(tmp, "metrics.json", text)


# (case id, argv builder(tmp, recording) -> list[str], exit code, words the message must hold)
CASES = [
    # output locations
    (
        "learn -o a folder",
        lambda t, r: [
            "learn",
            str(DATA / "demo_tracks.npz"),
            "--subject",
            "A",
            "-o",
            str(t / "out"),
        ],
        2,
        ["-o/--output", "is a folder"],
    ),
    (
        "cds -o under a file",
        lambda t, r: [
            "cds",
            str(DATA / "demo_tracks.npz"),
            "-o",
            str(t / "out" / "afile" / "cds.npz"),
        ],
        2,
        ["is a file, not a folder"],
    ),
    (
        "run --root a file",
        lambda t, r: ["run", str(CONFIGS / "demo.yaml"), "--root", str(t / "out" / "afile")],
        2,
        ["--root", "is a file"],
    ),
    (
        "report --markdown a folder",
        lambda t, r: ["report", str(t), "--markdown", str(t / "out")],
        2,
        ["--markdown", "is a folder"],
    ),
    (
        "plot-tracks -o a file",
        lambda t, r: ["plot-tracks", str(DATA / "demo_tracks.npz"), "-o", str(t / "out" / "afile")],
        2,
        ["is a file, not a folder"],
    ),
    # non-finite or absurd numbers in configs
    (
        "duration 1e12",
        lambda t, r: ["validate", str(CONFIGS / "demo.yaml"), "--set", "duration=1e12"],
        2,
        ["duration", "3600"],
    ),
    (
        "seed -1",
        lambda t, r: ["validate", str(CONFIGS / "demo.yaml"), "--set", "seed=-1"],
        2,
        ["seed"],
    ),
    (
        "NaN gravity",
        lambda t, r: [
            "validate",
            str(CONFIGS / "demo.yaml"),
            "--set",
            "world.gravity=[0, 0, .nan]",
        ],
        2,
        ["world.gravity.2", "finite"],
    ),
    (
        "inf impulse",
        lambda t, r: [
            "validate",
            str(CONFIGS / "demo.yaml"),
            "--set",
            "disturbances.impulses=[{time: 1, force: [.inf, 0, 0]}]",
        ],
        2,
        ["disturbances.impulses.0.force.0", "finite"],
    ),
    (
        "inf stiffness",
        lambda t, r: [
            "validate",
            str(CONFIGS / "e2_constant_y.yaml"),
            "--set",
            "stiffness.A.params.diagonal=[0, .inf, 800]",
        ],
        2,
        ["stiffness.A.params.diagonal.1"],
    ),
    (
        "payload -2",
        lambda t, r: [
            "validate",
            str(CONFIGS / "demo.yaml"),
            "--set",
            "disturbances.payload_mass_error=-2",
        ],
        2,
        ["disturbances.payload_mass_error"],
    ),
    (
        "payload NaN",
        lambda t, r: [
            "validate",
            str(CONFIGS / "demo.yaml"),
            "--set",
            "disturbances.payload_mass_error=.nan",
        ],
        2,
        ["disturbances.payload_mass_error"],
    ),
    # referenced files
    (
        "missing model",
        lambda t, r: ["validate", str(config_with_model(t, t / "none.npz"))],
        2,
        ["none.npz", "not found"],
    ),
    (
        "corrupt model",
        lambda t, r: ["validate", str(config_with_model(t, queries(t, np.zeros(3))))],
        2,
        ["q.npy"],
    ),
    (
        "zero mean stiffness",
        lambda t, r: [
            "validate",
            str(config_with_model(t, model_case(t, mean_stiffness=np.zeros((3, 3))))),
        ],
        2,
        ["bad_model.npz", "mean_stiffness"],
    ),
    (
        "NaN mean stiffness",
        lambda t, r: [
            "run",
            str(config_with_model(t, model_case(t, mean_stiffness=np.full((3, 3), np.nan)))),
            "--root",
            str(t / "out"),
        ],
        2,
        ["bad_model.npz", "mean_stiffness"],
    ),
    # tracks files
    (
        "0-d subjects",
        lambda t, r: [
            "learn",
            str(tracks_case(t, subjects=np.array("A"))),
            "--subject",
            "A",
            "-o",
            str(t / "out" / "m.npz"),
        ],
        2,
        ["bad_tracks.npz", "'subjects'"],
    ),
    (
        "string t",
        lambda t, r: [
            "cds",
            str(tracks_case(t, A_t=np.array(["0"] * 400))),
            "-o",
            str(t / "out" / "c.npz"),
        ],
        2,
        ["bad_tracks.npz", "'A_t'", "real numbers"],
    ),
    (
        "string intrinsics",
        lambda t, r: [
            "cds",
            str(tracks_case(t, intrinsics=np.array("fx"))),
            "-o",
            str(t / "out" / "c.npz"),
        ],
        2,
        ["'intrinsics'"],
    ),
    (
        "NaN timestamps",
        lambda t, r: [
            "learn",
            str(tracks_case(t, A_t=np.full(400, np.nan))),
            "--subject",
            "A",
            "-o",
            str(t / "out" / "m.npz"),
        ],
        2,
        ["'A_t'", "NaN"],
    ),
    (
        "zero-length arm",
        lambda t, r: [
            "cds",
            str(
                tracks_case(
                    t,
                    A_elbow=read_npz(DATA / "demo_tracks.npz")["A_shoulder"],
                    A_wrist=read_npz(DATA / "demo_tracks.npz")["A_shoulder"],
                )
            ),
            "-o",
            str(t / "out" / "c.npz"),
        ],
        2,
        ["subject A", "valid CDS"],
    ),
    (
        "zero-length arm, learn",
        lambda t, r: [
            "learn",
            str(
                tracks_case(
                    t,
                    A_elbow=read_npz(DATA / "demo_tracks.npz")["A_shoulder"],
                    A_wrist=read_npz(DATA / "demo_tracks.npz")["A_shoulder"],
                )
            ),
            "--subject",
            "A",
            "-o",
            str(t / "out" / "m.npz"),
        ],
        2,
        ["subject A"],
    ),
    # model files
    (
        "0-d input_dims",
        lambda t, r: [
            "predict",
            str(model_case(t, input_dims=np.array(0))),
            str(queries(t, np.zeros((2, 2)))),
            "-o",
            str(t / "out" / "K.npy"),
        ],
        2,
        ["'input_dims'"],
    ),
    (
        "float input_dims",
        lambda t, r: [
            "predict",
            str(model_case(t, input_dims=np.array([0.0, 1.9]))),
            str(queries(t, np.zeros((2, 2)))),
            "-o",
            str(t / "out" / "K.npy"),
        ],
        2,
        ["'input_dims'", "integers"],
    ),
    (
        "vector alpha1",
        lambda t, r: [
            "predict",
            str(model_case(t, alpha1=np.array([1.0, 2.0]))),
            str(queries(t, np.zeros((2, 2)))),
            "-o",
            str(t / "out" / "K.npy"),
        ],
        2,
        ["'alpha1'"],
    ),
    (
        "string alpha1",
        lambda t, r: [
            "predict",
            str(model_case(t, alpha1=np.array("1"))),
            str(queries(t, np.zeros((2, 2)))),
            "-o",
            str(t / "out" / "K.npy"),
        ],
        2,
        ["'alpha1'"],
    ),
    # queries
    (
        "string queries",
        lambda t, r: [
            "predict",
            str(DATA / "model_A.npz"),
            str(queries(t, np.array([["a", "b"]]))),
            "-o",
            str(t / "out" / "K.npy"),
        ],
        2,
        ["q.npy", "real numbers"],
    ),
    (
        "npz as queries",
        lambda t, r: [
            "predict",
            str(DATA / "model_A.npz"),
            str(DATA / "model_B.npz"),
            "-o",
            str(t / "out" / "K.npy"),
        ],
        2,
        ["model_B.npz", ".npz"],
    ),
    (
        "huge queries",
        lambda t, r: [
            "predict",
            str(DATA / "model_A.npz"),
            str(queries(t, np.full((2, 2), 1e154))),
            "-o",
            str(t / "out" / "K.npy"),
        ],
        2,
        ["q.npy"],
    ),
    (
        "complex queries",
        lambda t, r: [
            "predict",
            str(DATA / "model_A.npz"),
            str(queries(t, np.zeros((2, 2)) + 1j)),
            "-o",
            str(t / "out" / "K.npy"),
        ],
        2,
        ["q.npy", "complex"],
    ),
    # recordings
    (
        "people [1]",
        lambda t, r: [
            "extract",
            str(
                damaged_recording(
                    r,
                    t,
                    lambda d: edit_json(
                        d / "openpose" / "000002_keypoints.json", lambda j: j.update(people=[1])
                    ),
                )
            ),
            "-o",
            str(t / "out" / "tr.npz"),
        ],
        2,
        ["000002_keypoints.json", "people"],
    ),
    (
        "string keypoints",
        lambda t, r: [
            "extract",
            str(
                damaged_recording(
                    r,
                    t,
                    lambda d: edit_json(
                        d / "openpose" / "000001_keypoints.json",
                        lambda j: j["people"][0].update(pose_keypoints_2d=["x"] * 75),
                    ),
                )
            ),
            "-o",
            str(t / "out" / "tr.npz"),
        ],
        2,
        ["000001_keypoints.json", "numbers"],
    ),
    (
        "fx inf",
        lambda t, r: [
            "extract",
            str(
                damaged_recording(
                    r,
                    t,
                    lambda d: (d / "intrinsics.yaml").write_text(
                        (d / "intrinsics.yaml").read_text().replace("fx:", "fx: .inf\nold_fx:")
                    ),
                )
            ),
            "-o",
            str(t / "out" / "tr.npz"),
        ],
        2,
        ["intrinsics"],
    ),
    (
        "NaN camera translation",
        lambda t, r: [
            "extract",
            str(
                damaged_recording(
                    r,
                    t,
                    lambda d: (d / "camera_pose.yaml").write_text(
                        "rotation: [1, 0, 0, 0, 1, 0, 0, 0, 1]\ntranslation: [.nan, 0, 0]\n"
                    ),
                )
            ),
            "-o",
            str(t / "out" / "tr.npz"),
        ],
        2,
        ["translation", "finite"],
    ),
    # reports
    (
        "non-UTF-8 metrics",
        lambda t, r: ["report", str(report_folder(t, "metrics.json", b"\xff\xfe{"))],
        2,
        ["metrics.json"],
    ),
    (
        "summary without runs",
        lambda t, r: ["report", str(report_folder(t, "summary.json", b'{"name": "x"}'))],
        2,
        ["summary.json", "runs"],
    ),
    (
        "runs: 5",
        lambda t, r: ["report", str(report_folder(t, "summary.json", b'{"runs": 5}'))],
        2,
        ["summary.json", "runs"],
    ),
    (
        "missing report path",
        lambda t, r: ["report", str(t / "nothing-here")],
        2,
        ["does not exist"],
    ),
    # arguments
    (
        "synth-demo --duration 0",
        lambda t, r: ["synth-demo", "--duration", "0", "-o", str(t / "out" / "rec")],
        2,
        ["--duration"],
    ),
    (
        "synth-demo --duration -1",
        lambda t, r: ["synth-demo", "--duration", "-1", "-o", str(t / "out" / "rec")],
        2,
        ["--duration"],
    ),
    (
        "synth-demo --duration nan",
        lambda t, r: ["synth-demo", "--duration", "nan", "-o", str(t / "out" / "rec")],
        2,
        ["--duration", "finite"],
    ),
    (
        "synth-demo --holes 1.5",
        lambda t, r: ["synth-demo", "--holes", "1.5", "-o", str(t / "out" / "rec")],
        2,
        ["--holes"],
    ),
    (
        "synth-demo --holes -1",
        lambda t, r: ["synth-demo", "--holes", "-1", "-o", str(t / "out" / "rec")],
        2,
        ["--holes"],
    ),
    (
        "synth-demo --tapered without --drawn",
        lambda t, r: ["synth-demo", "--tapered", "-o", str(t / "out" / "rec")],
        2,
        ["--tapered", "--drawn"],
    ),
    (
        "synth-demo --noise-px nan",
        lambda t, r: ["synth-demo", "--noise-px", "nan", "-o", str(t / "out" / "rec")],
        2,
        ["--noise-px"],
    ),
    (
        "learn --components 0",
        lambda t, r: [
            "learn",
            str(DATA / "demo_tracks.npz"),
            "--subject",
            "A",
            "--components",
            "0",
            "-o",
            str(t / "out" / "m.npz"),
        ],
        2,
        ["--components", "at least 1"],
    ),
    (
        "learn --components -3",
        lambda t, r: [
            "learn",
            str(DATA / "demo_tracks.npz"),
            "--subject",
            "A",
            "--components",
            "-3",
            "-o",
            str(t / "out" / "m.npz"),
        ],
        2,
        ["--components", "at least 1"],
    ),
    (
        "stability --samples 0",
        lambda t, r: ["stability", str(CONFIGS / "e2_constant_y.yaml"), "--samples", "0"],
        2,
        ["--samples"],
    ),
    # sizes declared by headers, checked against the file before anything is allocated
    (
        "queries header of 10¹² values",
        lambda t, r: [
            "predict",
            str(DATA / "model_A.npz"),
            str(forged_npy(t)),
            "-o",
            str(t / "out" / "K.npy"),
        ],
        2,
        ["forged.npy", "declares"],
    ),
    (
        "tracks header of 10¹² values",
        lambda t, r: [
            "learn",
            str(forged_tracks(t)),
            "--subject",
            "A",
            "-o",
            str(t / "out" / "m.npz"),
        ],
        2,
        ["forged_tracks.npz", "'A_t'", "declares"],
    ),
    # nesting, expansion, chains
    (
        "S_body nested 5000 deep",
        lambda t, r: [
            "cds",
            str(tracks_case(t, A_body=np.array(nested(5000)))),
            "-o",
            str(t / "out" / "c.npz"),
        ],
        2,
        ["bad_tracks.npz", "nested"],
    ),
    (
        "people nested 5000 deep",
        lambda t, r: [
            "extract",
            str(
                damaged_recording(
                    r,
                    t,
                    lambda d: (d / "openpose" / "000001_keypoints.json").write_text(
                        '{"people": ' + nested(5000) + "}"
                    ),
                )
            ),
            "-o",
            str(t / "out" / "tr.npz"),
        ],
        2,
        ["000001_keypoints.json", "nested"],
    ),
    (
        "10 000 people in a frame",
        lambda t, r: [
            "extract",
            str(
                damaged_recording(
                    r,
                    t,
                    lambda d: edit_json(
                        d / "openpose" / "000001_keypoints.json",
                        lambda j: j.update(people=j["people"] * 5000),
                    ),
                )
            ),
            "-o",
            str(t / "out" / "tr.npz"),
        ],
        2,
        ["000001_keypoints.json", "values"],
    ),
    (
        "300 people in a frame",
        lambda t, r: [
            "extract",
            str(
                damaged_recording(
                    r,
                    t,
                    lambda d: edit_json(
                        d / "openpose" / "000001_keypoints.json",
                        lambda j: j.update(people=j["people"] * 150),
                    ),
                )
            ),
            "-o",
            str(t / "out" / "tr.npz"),
        ],
        2,
        ["000001_keypoints.json", "300 people", "100"],
    ),
    (
        "YAML list 3000 deep",
        lambda t, r: [
            "validate",
            str(config_text(t, "deep.yaml", f"description: {nested(3000)}\n")),
        ],
        2,
        ["deep.yaml", "nested"],
    ),
    ("YAML alias bomb", lambda t, r: ["validate", str(alias_bomb(t))], 2, ["bomb.yaml", "values"]),
    (
        "extends chain of 40",
        lambda t, r: ["validate", str(extends_chain(t, 40))],
        2,
        ["extends", "chain of more than 32"],
    ),
    (
        "a named pipe as config",
        lambda t, r: ["validate", str(named_pipe(t))],
        2,
        ["pipe.yaml", "not a regular file"],
    ),
    # tick counts before allocation
    (
        "3600 s at 1e-7 s",
        lambda t, r: [
            "validate",
            str(CONFIGS / "demo.yaml"),
            "--set",
            "duration=3600",
            "--set",
            "world.time_step=1e-7",
        ],
        2,
        ["control ticks", "3,600,000"],
    ),
    (
        "the same, run",
        lambda t, r: [
            "run",
            str(CONFIGS / "demo.yaml"),
            "--set",
            "duration=3600",
            "--set",
            "world.time_step=1e-7",
            "--root",
            str(t / "out"),
        ],
        2,
        ["control ticks"],
    ),
    # campaigns: what validate passes, campaign runs; every value a campaign can draw is checked
    (
        "campaign draws a negative saw mass",
        lambda t, r: [
            "validate",
            str(
                config_text(
                    t,
                    "neg.yaml",
                    "campaign: {episodes: 3, parameters: {world.saw.mass: {uniform: [-0.5, 1.0]}}}\n",
                )
            ),
        ],
        2,
        ["campaign.parameters.world.saw.mass", "-0.5"],
    ),
    (
        "campaign variant sets an unknown param",
        lambda t, r: [
            "validate",
            str(
                config_text(
                    t,
                    "var.yaml",
                    "campaign: {episodes: 2, variants: [{name: v, set: {controller.params.tank: 1}}]}\n",
                )
            ),
        ],
        2,
        ["campaign.variants.v.set", "controller.params.tank"],
    ),
    # output places from configs and flags
    (
        "outputs.root a file",
        lambda t, r: [
            "run",
            str(CONFIGS / "demo.yaml"),
            "--set",
            f"outputs.root={t / 'out' / 'afile'}",
        ],
        2,
        ["outputs.root", "is a file"],
    ),
    (
        "--root a looping symlink",
        lambda t, r: ["run", str(CONFIGS / "demo.yaml"), "--root", str(looping_symlink(t))],
        2,
        ["--root", "symlink"],
    ),
    # reports and timestamps
    (
        "report of non-run metrics",
        lambda t, r: ["report", str(report_metrics(t, b'{"a": 1}'))],
        2,
        ["metrics.json", "not the metrics of a stiffcast run"],
    ),
    (
        "NaN timestamps",
        lambda t, r: [
            "extract",
            str(
                damaged_recording(
                    r,
                    t,
                    lambda d: (d / "timestamps.csv").write_text(
                        (d / "timestamps.csv").read_text().replace(",0.050000,", ",nan,", 1)
                    ),
                )
            ),
            "-o",
            str(t / "out" / "tr.npz"),
        ],
        2,
        ["timestamps.csv", "finite"],
    ),
]


def test_existing_outputs_are_overwritten_and_new_folders_created(tmp_path, capsys):
    """The checks refuse only what cannot work: an existing file is replaced, a missing
    folder chain is created."""
    target = tmp_path / "K.npy"
    target.write_bytes(b"old")
    q = queries(tmp_path, np.zeros((2, 2)))
    code, err = run_cli(["predict", str(DATA / "model_A.npz"), str(q), "-o", str(target)], capsys)
    assert code == 0, err
    assert np.load(target).shape == (2, 3, 3)
    code, err = run_cli(
        ["plot-tracks", str(DATA / "demo_tracks.npz"), "-o", str(tmp_path / "new" / "deeper")],
        capsys,
    )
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
def test_malformed_input_is_refused_cleanly(
    case, argv, code, words, tmp_path, recording, capsys, monkeypatch
):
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
    assert message and all(len(line) < 1000 for line in lines if "\r" not in line)  # readable
    assert listing(out) == before  # nothing new, nothing half-written

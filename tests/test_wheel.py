"""A built wheel is complete: installed (without the repository on ``sys.path``) it loads the
MJCF and textures as package data, flies ``maup-mj eval --backend mujoco`` and renders a
short ``maup-mj render`` video.

The wheel is built from a copy of the source tree and installed with ``pip --no-deps`` into
a fresh virtual environment whose only extra import path is the site-packages folder of the
interpreter running the tests (a ``.pth`` line, for the third-party dependencies). That
folder's own ``.pth`` files, such as an editable install's finder, are not processed, so
``maup_mj`` can only come from the wheel; every command runs in an empty temporary folder.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest
from helpers import decode_video

from maup_mj.camera_grid import GridLayout

REPO = Path(__file__).resolve().parents[1]
_IGNORE = shutil.ignore_patterns(
    ".git", ".venv", ".venv-peer", "build", "dist", "*.egg-info", "__pycache__", ".pytest_cache",
    ".ruff_cache", "runs", "videos", "reports", "*.mp4",
)  # fmt: skip


def _run(args: list[str], cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess:
    result = subprocess.run(
        args, cwd=cwd, env=env, capture_output=True, text=True, timeout=900, check=False
    )
    assert result.returncode == 0, f"{args}\n{result.stdout[-2000:]}\n{result.stderr[-4000:]}"
    return result


@pytest.fixture(scope="module")
def wheel_venv(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, str], Path]:
    root = tmp_path_factory.mktemp("wheel")
    source = root / "source"
    shutil.copytree(REPO, source, ignore=_IGNORE)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    _run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
         "-w", str(root / "dist"), str(source)],
        root, env,
    )  # fmt: skip
    (wheel,) = (root / "dist").glob("maup_mj-*.whl")
    target = root / "venv"
    venv.EnvBuilder(with_pip=False).create(target)
    python = target / "bin" / "python"
    purelib = Path(
        _run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
             root, env).stdout.strip()
    )  # fmt: skip
    (purelib / "_host_site_packages.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    _run(
        [sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "-q",
         str(wheel)],
        root, env,
    )  # fmt: skip
    cwd = root / "run"
    cwd.mkdir()
    return target, env, cwd


@pytest.mark.slow
def test_wheel_has_the_model_and_no_repository_on_the_path(wheel_venv) -> None:
    target, env, cwd = wheel_venv
    code = (
        "import json, sys, maup_mj, maup_mj.vehicle as v, maup_mj.scene as s\n"
        "print(json.dumps({'package': maup_mj.__file__, 'assets': str(v.ASSETS_DIR),"
        " 'xml': v.QUADROTOR_XML.is_file(), 'textures': sorted(p.name for p in"
        " s.TEXTURE_DIR.glob('*.png')), 'path': sys.path}))\n"
    )
    report = json.loads(_run([str(target / "bin" / "python"), "-c", code], cwd, env).stdout)
    site = str(target)
    assert report["package"].startswith(site) and report["assets"].startswith(site)
    assert report["xml"]
    assert report["textures"] == ["asphalt_road.png", "concrete.png", "grass.png"]
    # Nothing of the checkout is importable: the only entry inside it is the host's
    # site-packages (third-party packages, when the test interpreter lives in .venv/).
    host = Path(sysconfig.get_paths()["purelib"]).resolve()
    inside = [
        Path(e).resolve() for e in report["path"] if e and Path(e).resolve().is_relative_to(REPO)
    ]
    assert all(entry == host for entry in inside), inside
    licence = list(target.glob("lib/python*/site-packages/maup_mj-*.dist-info/licenses/LICENSE"))
    assert licence and "Apache License" in licence[0].read_text()


@pytest.mark.slow
def test_wheel_flies_maup_mj_eval_on_mujoco(wheel_venv) -> None:
    target, env, cwd = wheel_venv
    result = _run(
        [str(target / "bin" / "maup-mj"), "eval", "--backend", "mujoco", "--slots", "2",
         "--episodes", "1", "--json"],
        cwd, env,
    )  # fmt: skip
    summary = json.loads(result.stdout)
    assert summary["backend"] == "mujoco" and summary["episodes"] == 1
    assert summary["slots_flown"] == 2.0 and summary["energy_j"] > 0.0


@pytest.mark.slow
@pytest.mark.render
def test_wheel_renders_a_short_video(gl_backend: str, wheel_venv) -> None:
    target, env, cwd = wheel_venv
    _run(
        [str(target / "bin" / "maup-mj"), "render", "--slots", "1", "--size", "160x120",
         "--fps", "4", "--speedup", "4", "--out", "short.mp4"],
        cwd, env,
    )  # fmt: skip
    summary = json.loads((cwd / "short.json").read_text())
    frames, _ = decode_video(cwd / "short.mp4")
    assert summary["frames"] >= 2 and len(frames) == summary["frames"]
    width, height = GridLayout.for_cameras(summary["cameras"], (160, 120)).frame_size
    assert frames.shape[1:] == (height, width, 3) and frames[0].std() > 0
    assert summary["cameras"][:2] == ["overview", "drone_0/nadir"]

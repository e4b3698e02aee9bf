"""env_kwargs values that name files: only files inside the daemon's scenes directory (symlinks
and `..` resolved), else a 422 naming `env_kwargs.<key>` and the value."""

from __future__ import annotations

import shutil
from pathlib import Path

import gymnasium
import pytest
from api_support import tiny_run

from service.env_files import confined_env_kwargs, names_a_file
from service.errors import InvalidValue
from service.settings import Settings, package_scenes_dir

ASSET = Path(gymnasium.__file__).parent / "envs" / "mujoco" / "assets" / "inverted_pendulum.xml"


@pytest.fixture
def scenes(tmp_path: Path) -> Path:
    d = tmp_path / "scenes"
    d.mkdir()
    shutil.copy(ASSET, d / "pendulum.xml")
    return d


def _refused(r, key: str, value: str, words: str) -> None:
    assert r.status_code == 422, r.text
    body = r.json()
    assert body["field"] == f"env_kwargs.{key}" and body["value"] == value, body
    assert words in body["message"], body


def test_files_outside_the_scenes_directory_are_422(make_client, scenes: Path,
                                                    tmp_path: Path) -> None:
    c = make_client(scenes_dir=scenes)
    outside = tmp_path / "outside.xml"
    shutil.copy(ASSET, outside)  # a valid model, but not in the scenes directory
    (scenes / "link.xml").symlink_to(outside)  # inside by name, outside once resolved
    for value in (str(outside), "../outside.xml", f"{scenes}/../outside.xml", "link.xml",
                  "/etc/passwd", "~/.bashrc"):
        _refused(c.post("/api/v1/runs", json=tiny_run(env_kwargs={"xml_file": value})),
                 "xml_file", value, "outside the scenes directory")
    # any key: a value that looks like a path is one
    _refused(c.post("/api/v1/runs", json=tiny_run(env_kwargs={"model": str(outside)})),
             "model", str(outside), "outside the scenes directory")
    _refused(c.post("/api/v1/runs", json=tiny_run(env_kwargs={"xml_file": "missing.xml"})),
             "xml_file", "missing.xml", "no such file")
    assert c.get("/api/v1/runs").json()["runs"] == []  # nothing was created


def test_a_file_inside_the_scenes_directory_is_used_resolved(make_client,
                                                             scenes: Path) -> None:
    c = make_client(scenes_dir=scenes)
    r = c.post("/api/v1/runs", json=tiny_run(env_kwargs={"xml_file": "pendulum.xml",
                                                         "reset_noise_scale": 0.01}))
    assert r.status_code == 201, r.text
    kwargs = r.json()["config"]["env_kwargs"]
    # the env got the absolute, resolved path: what was checked is what was opened
    assert kwargs == {"xml_file": str((scenes / "pendulum.xml").resolve()),
                      "reset_noise_scale": 0.01}


def test_without_a_scenes_directory_no_file_is_taken(make_client, scenes: Path) -> None:
    c = make_client(scenes_dir="")
    assert c.app.state.settings.scenes_dir is None
    value = str(scenes / "pendulum.xml")
    _refused(c.post("/api/v1/runs", json=tiny_run(env_kwargs={"xml_file": value})),
             "xml_file", value, "SIMGUARD_SCENES_DIR")


def test_the_default_scenes_directory_is_the_package_s_own(monkeypatch) -> None:
    monkeypatch.delenv("SIMGUARD_SCENES_DIR", raising=False)
    default = Settings().scenes_dir
    assert default == package_scenes_dir() and default is not None
    assert (default / "thinwall.xml").is_file()
    kwargs = confined_env_kwargs({"xml_file": "thinwall.xml"}, default)
    assert kwargs == {"xml_file": str((default / "thinwall.xml").resolve())}
    with pytest.raises(InvalidValue, match="env_kwargs.xml_file"):
        confined_env_kwargs({"xml_file": "../service/settings.py"}, default)


@pytest.mark.parametrize(("key", "value", "is_file"), [
    ("xml_file", "hopper", True), ("model_path", "x", True), ("asset_dir", "a", True),
    ("model", "a/b", True), ("model", "~x", True), ("model", "./x", True),
    ("model", "scene.xml", True), ("model", "C:\\x", True),
    ("render_mode", "rgb_array", False), ("camera", "track", False), ("version", "v1.5", False),
    ("profile", "dense", False), ("frame_skip", 4, False), ("flag", True, False),
])
def test_what_names_a_file(key: str, value: object, is_file: bool) -> None:
    assert names_a_file(key, value) is is_file

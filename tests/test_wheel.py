"""The package installs as a wheel: built from the tracked files, installed (not editable) into a
fresh venv, ``formation-designer serve`` started from another folder serves the home page, the
five thesis scenarios and the designer.

The fresh venv gets the wheel alone (``--no-deps``); its dependencies come from this test's own
environment through a path entry, so the test needs no download. The wheel's metadata is still
held to them: ``pip check`` in the fresh venv must pass.
"""

import json
import os
import re
import shutil
import subprocess
import sys
import threading
import time
import urllib.request
import venv
from pathlib import Path

import pytest

from conftest import ROOT

THESIS = {"fig09_circle_v3", "fig12_viviani_v3", "fig14_viviani_v21", "fig16_viviani_line21", "fig17_viviani_heights21"}


def _site_packages(prefix: Path) -> Path:
    return next(prefix.glob("lib/python*/site-packages"))


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    for f in files:
        if (ROOT / f).is_file():
            (src / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / f, src / f)
    dist = tmp / "dist"
    subprocess.run([sys.executable, "-m", "build", "--wheel", "--no-isolation", "--outdir", str(dist), str(src)],
                   check=True, capture_output=True, timeout=300)  # fmt: skip
    wheel = next(dist.glob("formation_designer-*.whl"))
    env_dir = tmp / "venv"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    py = env_dir / "bin" / "python"
    subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)], check=True, timeout=300)
    # the dependencies, from this environment (after the venv's own site-packages on sys.path)
    (_site_packages(env_dir) / "zz_test_deps.pth").write_text(str(_site_packages(Path(sys.prefix))) + "\n")
    return env_dir, tmp


def test_every_package_of_the_tree_is_in_the_wheel():
    import tomllib

    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for p in ROOT.glob("*/**/__init__.py")
             if p.parts[len(ROOT.parts)] in ("app", "quadcore")}  # fmt: skip
    assert found <= listed, found - listed


def test_wheel_carries_the_data_and_its_requirements_hold(installed):
    env_dir, tmp = installed
    py = env_dir / "bin" / "python"
    where = subprocess.run([str(py), "-c", "import app, app.resources as r; print(app.__file__); print(r.static_dir()); "
                            "print(sorted(r.scenario_files()))"], cwd=tmp, capture_output=True, text=True, check=True).stdout  # fmt: skip
    assert str(_site_packages(env_dir)) in where.splitlines()[0]  # the wheel's copy, not the source tree
    assert str(ROOT) not in where
    assert all(name in where for name in THESIS)
    check = subprocess.run([str(py), "-m", "pip", "check"], capture_output=True, text=True)
    assert check.returncode == 0, check.stdout + check.stderr


def _get(url: str) -> tuple[int, bytes]:
    with urllib.request.urlopen(url, timeout=30) as r:
        return r.status, r.read()


def test_installed_serve_works_from_another_folder(installed):
    env_dir, tmp = installed
    elsewhere = tmp / "elsewhere"
    elsewhere.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.Popen([str(env_dir / "bin" / "formation-designer"), "serve", "--port", "0", "--gui-port", "0"],
                            cwd=elsewhere, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)  # fmt: skip
    try:
        urls: dict[str, str] = {}
        deadline = time.time() + 120
        while time.time() < deadline and len(urls) < 3 and proc.poll() is None:
            m = re.search(r"formation-designer (home|designer|API docs):\s+(\S+)", proc.stdout.readline())
            if m:
                urls[m.group(1)] = m.group(2)
        assert len(urls) == 3, (urls, proc.stdout.read() if proc.poll() is not None else "")
        threading.Thread(target=proc.stdout.read, daemon=True).start()
        status, home = _get(urls["home"])
        assert status == 200 and b"formation-designer" in home
        names = json.loads(_get(urls["home"] + "api/scenarios")[1])
        assert set(names) == THESIS | {"designer_default", "stacked_v_downwash", "show40_viviani_heights"}
        for name in names:
            assert json.loads(_get(urls["home"] + f"api/scenarios/{name}")[1])["n_drones"] >= 3
        status, page = _get(urls["designer"])
        assert status == 200 and b"<html" in page.lower()
        status, docs = _get(urls["API docs"])
        assert status == 200 and b"/docs-assets/swagger-ui-bundle.js" in docs
        assert _get(urls["home"] + "docs-assets/swagger-ui-bundle.js")[0] == 200
    finally:
        proc.terminate()
        proc.wait(10)

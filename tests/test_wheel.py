"""The package installs: the wheel built from the tree, installed into a fresh venv outside it, runs
its default config and a scripted `graspcell run` from any directory, and nothing it loads comes
from the source tree.

The fresh venv sees the project venv's third-party packages through a `.pth` file, so nothing is
downloaded; that file points at a directory of links to them that leaves out the project's own
editable install (its `__editable__` finder and dist-info would otherwise put the tree back on the
path, and the test would pass for a wheel that ships nothing).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import tomllib
import sys
import sysconfig
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
# the project's own install in the project venv: never visible to the fresh one
OWN_INSTALL = ("__editable__", "graspcell-", "graspcell.", "graspcell_")
VOLATILE = (".git", ".venv", "build", "dist", "runs", "__pycache__", ".pytest_cache")

PROBE = r"""
import importlib.metadata as md, json, sys
import adapters, controller, policies
from adapters.pybullet.objects import CATALOGUE_DIR
from controller.config.compose import CONFIG_DIR, DEFAULT_CONFIG, load_config
from controller.listeners.results import code_version
from policies.config import SHIPPED_MODELS, model_path

cfg = load_config()
print(json.dumps({
    "paths": {
        "controller": controller.__file__, "adapters": adapters.__file__, "policies": policies.__file__,
        **{f"{m.__name__}.__path__[{i}]": p for m in (controller, adapters, policies) for i, p in enumerate(m.__path__)},
        "CONFIG_DIR": str(CONFIG_DIR), "DEFAULT_CONFIG": str(DEFAULT_CONFIG),
        "SHIPPED_MODELS": str(SHIPPED_MODELS), "CATALOGUE_DIR": str(CATALOGUE_DIR),
        "default model": str(model_path(cfg.policy.model)),
    },
    "model": cfg.policy.model,
    "distributions": [str(d.locate_file("")) for d in md.distributions() if d.metadata["Name"] == "graspcell"],
    "editable": sorted(m for m in sys.modules if "editable" in m),
    "code_version": code_version(),
}))
"""


def _build_inputs(dest: Path) -> Path:
    """The files a clean clone has (tracked, and new files git does not ignore), copied to `dest`:
    the wheel is built from them, not from the tree, whose `build/` may hold files that are gone."""
    try:
        listed = subprocess.run(["git", "-C", str(ROOT), "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                                capture_output=True, check=True, timeout=30).stdout.decode().split("\0")
    except (OSError, subprocess.CalledProcessError):
        shutil.copytree(ROOT, dest, ignore=shutil.ignore_patterns(*VOLATILE, "*.egg-info"))
        return dest
    for name in filter(None, listed):
        src = ROOT / name
        if src.is_file():           # a tracked file deleted in the work tree is not listed as gone
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / name)
    return dest


def _third_party(dest: Path) -> Path:
    """A directory of links to the project venv's packages, less the project's own install."""
    dest.mkdir()
    for entry in Path(sysconfig.get_path("purelib")).iterdir():
        if not entry.name.startswith(OWN_INSTALL) and entry.suffix != ".pth":
            (dest / entry.name).symlink_to(entry)
    return dest


def _clean_env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV", "PYTHONSTARTUP")}
    return {**env, "PYTHONNOUSERSITE": "1", "PIP_NO_INDEX": "1", "PIP_DISABLE_PIP_VERSION_CHECK": "1"}


def _run(args: list[str], cwd: Path, timeout: float = 60) -> subprocess.CompletedProcess:
    done = subprocess.run(args, cwd=cwd, env=_clean_env(), capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, f"{' '.join(map(str, args))}: exit {done.returncode}\n{done.stdout}\n{done.stderr}"
    return done


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(the fresh venv, a working directory outside the tree) with the wheel installed."""
    tmp = tmp_path_factory.mktemp("wheel")
    assert not tmp.resolve().is_relative_to(ROOT)
    src = _build_inputs(tmp / "src")
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(tmp / "dist"), str(src)],
         cwd=tmp, timeout=120)
    [wheel] = sorted((tmp / "dist").glob("graspcell-*.whl"))
    venv = tmp / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], cwd=tmp)
    site = Path(_run([str(venv / "bin" / "python"), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                     cwd=tmp).stdout.strip())
    (site / "_graspcell_test_deps.pth").write_text(f"{_third_party(tmp / 'deps')}\n", encoding="utf-8")
    _run([sys.executable, "-m", "pip", "--python", str(venv / "bin" / "python"), "install", "--no-deps", "-q", str(wheel)],
         cwd=tmp, timeout=120)
    work = tmp / "work"
    work.mkdir()
    return venv, work


def test_the_installed_package_reads_nothing_from_the_tree(installed):
    venv, work = installed
    probe = json.loads(_run([str(venv / "bin" / "python"), "-c", PROBE], cwd=work).stdout)
    for what, path in probe["paths"].items():
        resolved = Path(path).resolve()
        assert resolved.is_relative_to(venv) and not resolved.is_relative_to(ROOT), f"{what}: {path}"
    model = Path(probe["paths"]["default model"])
    assert model.is_file() and model == Path(probe["paths"]["SHIPPED_MODELS"]) / Path(probe["model"]).name
    assert len(probe["distributions"]) == 1 and Path(probe["distributions"][0]).resolve().is_relative_to(venv)
    assert probe["editable"] == []
    from controller import __version__
    assert probe["code_version"] == __version__      # no commit: the installed files are in no git tree


def test_the_installed_cli_validates_and_shows_the_default(installed):
    venv, work = installed
    graspcell = str(venv / "bin" / "graspcell")
    line = _run([graspcell, "config", "validate"], cwd=work).stdout.strip()
    source = line.removesuffix(": ok")
    assert line.endswith(": ok") and Path(source).resolve().is_relative_to(venv), line
    shown = tomllib.loads(_run([graspcell, "config", "show"], cwd=work).stdout)   # TOML, docstrings as comments
    assert shown["policy"]["type"] == "fcn" and shown["policy"]["model"] == "models/omni4-d435-learn.safetensors"


def test_the_installed_cli_runs_a_scripted_trial(installed):
    venv, work = installed
    python = str(venv / "bin" / "python")
    show_dir = "from controller.config.compose import CONFIG_DIR; print(CONFIG_DIR)"
    config_dir = _run([python, "-c", show_dir], cwd=work).stdout.strip()
    scripted = Path(config_dir) / "scripted.toml"
    _run([str(venv / "bin" / "graspcell"), "run", "--config", str(scripted), "--trials", "1", "--out", "dry"], cwd=work)
    doc = json.loads((work / "dry" / "results.json").read_text(encoding="utf-8"))
    totals = doc["totals"]
    assert doc["schema"] == "graspcell.results/1" and totals["trials"] == 1 and len(doc["trials"]) == 1
    assert totals["attempts"] > 0 and sum(totals["outcomes"].values()) == totals["attempts"]
    assert doc["trials"][0]["reason"] == "bin_clear" and totals["successes"] == totals["objects_removed"]

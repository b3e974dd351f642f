"""What `pip install .` puts beside the package: the start-up hook that lets a plain
``import open3d`` find libusb on a machine without one, checked as on such a machine."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

import _smokeclean_libusb as hook

ROOT = Path(__file__).resolve().parents[1]
PTH = ROOT / "smokeclean-libusb.pth"
# Hide every system libusb (bind-mount /dev/null over it) in a private mount namespace, then run
# the command: what a fresh machine without libusb sees (as ../shared/scripts/fresh-check does).
NO_LIBUSB = ("for f in /lib/*/libusb-1.0.so* /usr/lib/*/libusb-1.0.so*; do [ -f \"$f\" ] && "
             "[ ! -L \"$f\" ] && mount --bind /dev/null \"$f\"; done; exec \"$@\"")


def test_the_finder_waits_for_open3d_and_then_leaves(monkeypatch):
    monkeypatch.setattr(sys, "meta_path", list(sys.meta_path))
    hook.uninstall()
    monkeypatch.delitem(sys.modules, "open3d", raising=False)
    hook.install()
    hook.install()
    assert sys.meta_path[0] is hook.OpenThreeDFinder and \
        sys.meta_path.count(hook.OpenThreeDFinder) == 1
    assert hook.OpenThreeDFinder.find_spec("numpy") is None
    assert sys.meta_path[0] is hook.OpenThreeDFinder  # other imports leave it in place
    assert hook.OpenThreeDFinder.find_spec("open3d") is None  # the normal finders import it
    assert hook.OpenThreeDFinder not in sys.meta_path


def test_the_wheel_gets_the_hook_at_its_top(tmp_path):
    """setup.py's build_py puts the .pth beside the top-level hook module, which is where the
    wheel's files land in site-packages."""
    source, built = tmp_path / "source", tmp_path / "built"
    shutil.copytree(ROOT / "smokeclean", source / "smokeclean",
                    ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("setup.py", "pyproject.toml", "README.md", "MANIFEST.in", PTH.name,
                 "_smokeclean_libusb.py"):
        shutil.copy(ROOT / name, source / name)
    subprocess.run([sys.executable, "setup.py", "-q", "build_py", "--build-lib", str(built)],
                   cwd=source, check=True, capture_output=True)
    assert (built / "smokeclean-libusb.pth").read_text() == PTH.read_text()
    assert (built / "_smokeclean_libusb.py").exists()
    assert (built / "smokeclean" / "_open3d.py").exists()
    shipped = {path.name for path in (built / "smokeclean" / "outputs" / "schemas").iterdir()}
    assert shipped == {path.name for path in (ROOT / "smokeclean" / "outputs" / "schemas")
                       .glob("*.json")} and "smokeclean-scan-report.json" in shipped
    assert PTH.read_text().startswith("import _smokeclean_libusb; ")


def _can_hide_libusb() -> bool:
    return (sys.platform.startswith("linux") and os.geteuid() == 0
            and shutil.which("unshare") is not None)


@pytest.mark.skipif(not _can_hide_libusb(), reason="needs root and unshare to hide libusb")
def test_plain_import_open3d_works_without_the_system_libusb(tmp_path):
    """In an environment with the hook installed, `python -c "import open3d"` imports Open3D
    with every system libusb hidden; without the hook the same import fails (so the libusb is
    really hidden). The environment is a venv that reuses this one's packages."""
    env_dir = tmp_path / "env"
    venv.create(env_dir, with_pip=False)
    python = str(env_dir / "bin" / "python")
    packages = Path(subprocess.run([python, "-c", "import sysconfig; "
                                    "print(sysconfig.get_path('purelib'))"], check=True,
                                   capture_output=True, text=True).stdout.strip())
    # this environment's packages (open3d, libusb_package) and the source tree (smokeclean)
    (packages / "00-link.pth").write_text(f"{sysconfig.get_path('purelib')}\n{ROOT}\n")

    def import_open3d():
        return subprocess.run(["unshare", "-m", "sh", "-c", NO_LIBUSB, "sh", python, "-c",
                               "import open3d; print(open3d.__version__)"],
                              capture_output=True, text=True, cwd=tmp_path,
                              env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"})

    without = import_open3d()
    if without.returncode == 0:
        pytest.skip("the system libusb could not be hidden here (not where the loader looks)")
    assert "libusb" in without.stderr
    shutil.copy(PTH, packages / PTH.name)
    with_hook = import_open3d()
    assert with_hook.returncode == 0, with_hook.stderr
    assert with_hook.stdout.strip().count(".") == 2  # a version number

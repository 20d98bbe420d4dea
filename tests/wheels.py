"""Helpers of the tests that build a wheel and install it into a fresh environment."""

import subprocess
import sys
from pathlib import Path


def build_wheel(src: Path, out: Path, pattern: str) -> Path:
    """``pip wheel`` of the project in ``src`` (no dependencies) into ``out``; the wheel."""
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out),
                    str(src)], check=True, capture_output=True, text=True)
    (wheel,) = out.glob(pattern)
    return wheel


def fresh_venv(venv: Path, wheel: Path) -> tuple[Path, Path]:
    """A new venv without pip, ``wheel`` installed into it without dependencies (nothing is
    downloaded); returns its python and its site-packages folder (where a test adds the
    .pth file that lends it this environment's packages)."""
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q",
                    "--no-deps", "--no-index", str(wheel)], check=True, capture_output=True,
                   text=True)
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()"
                           "['purelib'])"], capture_output=True, text=True, check=True)
    return py, Path(site.stdout.strip())

"""`make fast`: a copy of wmr_drive, drivers and sim_bus with the hot path compiled by mypyc.

The pure-Python tree stays the reference: `make test` and `make run` use it, and tests patch its
module functions (which compiled modules no longer look up). The compiled copy is an opt-in for
speed: `simulate` sweeps and a slow robot computer. It is built into `build/compiled/` from the
sources as they are (a full copy: the .py files of every module and the package data, with a
C extension beside each compiled module, which Python imports in preference), and run with
`build/compiled/wmr-drive ...`, a launcher that puts the copy first on PYTHONPATH and refuses
to start when a source file is newer than the build.

Needs a C compiler and the Python headers (Debian: gcc, python3-dev) and mypy (a test dependency,
so in `make venv`'s environment). Compiling takes about 3 minutes on one core; an up-to-date
build is left as it is. `make install FAST=1` copies the extensions into the installed venv
(`--install-into`), which must run the same Python minor version.

python -m wmr_drive.tools.compiled_build [--out DIR] [--force] [--list] [--install-into VENV]
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
PACKAGES = ("wmr_drive", "drivers", "sim_bus")
# Folders whose modules are compiled: everything a lock-step or real-time cycle runs through.
# The rest (cli, tools, telemetry, backends, config) runs once or off the control thread.
COMPILED_ROOTS = ("wmr_drive/core", "wmr_drive/runtime", "drivers", "sim_bus")
# Modules left as Python, each for a reason of mypyc's (mypy 2.4) or because nothing hot runs
# there. The test of this list checks that every path still exists.
NOT_COMPILED: dict[str, str] = {
    "wmr_drive/runtime/loop_stats.py": "`wmr-drive bench`'s probe subclasses LoopStats",
    "wmr_drive/runtime/realtime.py": "real-time set-up (ctypes, rlimits, scheduling), at start only",
    "drivers/base.py": "runtime_checkable Protocols must stay Python classes",
    "sim_bus/clock.py": "a runtime_checkable Protocol",
    "wmr_drive/runtime/api.py": "a runtime_checkable Protocol",
    "wmr_drive/runtime/trajectory_specs.py": "msgspec Structs must stay Python classes",
    "wmr_drive/runtime/calibration_store.py": "msgspec Structs; runs at start and stop only",
    "drivers/can_link.py": "an attribute named _thread (clashes with C's __thread); off the cycle",
    "sim_bus/runner.py": "an attribute named _thread; starts the real-time simulator only",
    "wmr_drive/runtime/console.py": "an attribute named _thread; the console thread",
    "wmr_drive/runtime/process.py": "an attribute named _thread; signal and exit handling",
    "wmr_drive/runtime/notify.py": "an attribute named _thread; sd_notify",
    "sim_bus/roboclaw": "the serial emulator's threads; real time only",
    "sim_bus/cia402": "canopen's LocalNode hands over bytearrays and lists where its annotations say "
                      "bytes, and compiled code checks those at run time",
    "sim_bus/odrive/axis06.py": "mypyc rejects the narrowed `mount` attribute of its base class",
    "sim_bus/odrive/endpoints06.py": "imported by axis06 only",
}


def compiled_modules(root: Path = REPO) -> list[str]:
    """The source paths (relative to `root`) that `make fast` compiles, sorted."""
    paths: list[str] = []
    for top in COMPILED_ROOTS:
        for path in sorted((root / top).rglob("*.py")):
            rel = path.relative_to(root).as_posix()
            # Package __init__ files stay Python: they only re-export, and a compiled one would
            # make the package's submodules load through the C extension's own import.
            if path.name == "__init__.py" or _excluded(rel):
                continue
            paths.append(rel)
    return paths


def _excluded(rel: str) -> bool:
    return any(rel == item or rel.startswith(item + "/") for item in NOT_COMPILED)


LAUNCHER = """#!/bin/sh
# wmr-drive with the compiled copy built by `make fast` at {built} from {repo}.
here=$(cd "$(dirname "$0")" && pwd)
stale=$(find {sources} -name '*.py' -newer "$here/.built" -print 2>/dev/null | head -n 1)
if [ -n "$stale" ]; then
    echo "wmr-drive: the compiled build in $here is older than $stale: run 'make fast' again" >&2
    exit 2
fi
PYTHONPATH="$here${{PYTHONPATH:+:$PYTHONPATH}}" exec {python} -P -m wmr_drive.cli "$@"
"""


def build(out: Path, python: str = sys.executable) -> list[str]:
    """Copy the packages into `out` and compile `compiled_modules()` there; return that list."""
    modules = compiled_modules()
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    ignore = shutil.ignore_patterns("__pycache__", "*.so", "*.pyc")
    for package in PACKAGES:
        shutil.copytree(REPO / package, out / package, ignore=ignore)
    # Run in `out`: mypyc writes its setup.py and C sources into ./build, and the extensions
    # beside the copied modules; the project's own pyproject.toml is not in its way there.
    env = dict(os.environ, MYPYC_OPT_LEVEL=os.environ.get("MYPYC_OPT_LEVEL", "3"))
    done = subprocess.run([python, "-m", "mypyc", *modules], cwd=out, env=env,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if done.returncode != 0:
        tail = "\n".join(done.stdout.splitlines()[-40:])
        raise RuntimeError(f"mypyc failed (exit {done.returncode}):\n{tail}")
    shutil.rmtree(out / "build", ignore_errors=True)
    write_launcher(out, python)
    (out / ".built").touch()
    return modules


def write_launcher(out: Path, python: str = sys.executable) -> Path:
    """`out`/wmr-drive: the shell launcher of the build in `out` (see LAUNCHER)."""
    sources = " ".join(f"'{REPO / package}'" for package in PACKAGES)
    launcher = out / "wmr-drive"
    launcher.write_text(LAUNCHER.format(built=time.strftime("%Y-%m-%d %H:%M:%S"), repo=REPO,
                                        sources=sources, python=python))
    launcher.chmod(0o755)
    return launcher


def stale_source(out: Path) -> Path | None:
    """A source file newer than the build in `out` (or `out`'s stamp itself when there is no
    build there), else None."""
    stamp = out / ".built"
    if not stamp.exists():
        return stamp
    built_ns = stamp.stat().st_mtime_ns
    for package in PACKAGES:
        for path in (REPO / package).rglob("*.py"):
            if path.stat().st_mtime_ns > built_ns:
                return path
    return None


def install_into(out: Path, venv: Path) -> int:
    """Copy the C extensions of the build in `out` into `venv`'s site-packages, beside the same
    sources installed there by pip (`make install FAST=1`); the number of files copied.
    RuntimeError if the build is stale or made for another Python (extension suffix)."""
    stale = stale_source(out)
    if stale is not None:
        raise RuntimeError(f"the build in {out} is missing or older than {stale}: run 'make fast'")
    probe = "import sysconfig; print(sysconfig.get_path('purelib')); print(sysconfig.get_config_var('EXT_SUFFIX'))"
    done = subprocess.run([str(venv / "bin" / "python"), "-c", probe], capture_output=True, text=True, check=True)
    site, suffix = done.stdout.split()
    built = sorted(out.rglob("*.so"))
    if not built or any(not path.name.endswith(suffix) for path in built):
        raise RuntimeError(f"the build in {out} is not for the interpreter of {venv} (extensions {suffix}): "
                           "build it with the same Python version")
    for path in built:
        target = Path(site) / path.relative_to(out)
        if not target.with_name(target.name.split(".")[0] + ".py").exists() and target.parent != Path(site):
            raise RuntimeError(f"{target.parent} has no {target.name.split('.')[0]}.py: install the package first")
        shutil.copy2(path, target)
    return len(built)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m wmr_drive.tools.compiled_build",
                                     description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--out", type=Path, default=REPO / "build" / "compiled",
                        help="where the compiled copy goes (default: build/compiled)")
    parser.add_argument("--list", action="store_true", help="print the modules compiled and exit")
    parser.add_argument("--force", action="store_true", help="build even when the build in --out is up to date")
    parser.add_argument("--install-into", type=Path, metavar="VENV",
                        help="instead of building: copy the extensions of the build in --out into this "
                             "virtual environment, where pip installed the same sources (make install FAST=1)")
    args = parser.parse_args(argv)
    if args.list:
        print("\n".join(compiled_modules()))
        return 0
    if args.install_into is not None:
        try:
            count = install_into(args.out.resolve(), args.install_into)
        except (RuntimeError, subprocess.CalledProcessError) as exc:
            print(f"make install FAST=1: {exc}", file=sys.stderr)
            return 1
        print(f"installed {count} compiled extensions into {args.install_into}")
        return 0
    if not args.force and stale_source(args.out.resolve()) is None:
        print(f"{args.out} is up to date (no source is newer than it; --force builds it again)")
        return 0
    t0_s = time.monotonic()
    try:
        modules = build(args.out.resolve())
    except RuntimeError as exc:
        print(f"make fast: {exc}", file=sys.stderr)
        return 1
    print(f"compiled {len(modules)} modules into {args.out} in {time.monotonic() - t0_s:.0f} s; "
          f"run it as {args.out}/wmr-drive ...")
    return 0


if __name__ == "__main__":
    sys.exit(main())

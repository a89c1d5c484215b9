"""Builds and installs flapping_sil for a plain `pip install` (no ROS 2 install needed).

- The custom interfaces in msg/ are built by CMakeLists.txt (rosidl_generate_interfaces),
  the same file colcon uses on a normal ROS 2 install: `build_ext` below runs cmake
  configure/build/install into a temporary prefix against the ROS 2 Kilted wheels (the
  build requirements), then
  * the generated Python modules (flapping_sil/msg/*.py and the
    flapping_sil_s__rosidl_typesupport_*.so extension modules) go into our own
    `flapping_sil` package: into the wheel, or, for an editable install, into the source
    tree (git-ignored), like any in-place built extension;
  * the prefix's lib/ (the typesupport libraries), share/ (the .msg/.idl/.json interface
    files, ament index entries, CMake config) and include/ trees are installed as data
    files under the environment root, the layout of the ROS 2 message wheels: the
    libraries land in <venv>/lib, where the wheels' bootstrapper puts LD_LIBRARY_PATH.
- interfaces/tf2_msgs (tf2_msgs/msg/TFMessage, the type of /tf and /tf_static: the ROS 2
  wheels have no tf2_msgs) is built by its own CMakeLists.txt into the same prefix; its
  whole generated Python package `tf2_msgs` is installed into site-packages as data files,
  its lib/ and share/ files like ours. Not built where the environment already has a full
  tf2_msgs.
- As before, the ament resource-index marker, the package.xml and the shipped config files
  go under share/, so ament_index finds the package where it looks.

See docs/messages.md. Metadata lives in pyproject.toml.
"""

from __future__ import annotations

import atexit
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

from setuptools import Distribution, setup
from setuptools.command.build_ext import build_ext

HERE = Path(__file__).resolve().parent
PACKAGE = "flapping_sil"
# The rosidl generator writes this line at the top of every Python module it generates.
GENERATED_MARK = "# generated from rosidl_generator_py"
# Installed by setup() itself (below) already; not taken twice from the CMake prefix.
OWN_DATA = {f"share/{PACKAGE}/package.xml", f"share/ament_index/resource_index/packages/{PACKAGE}"}
# What the CMakeLists.txt files read when they build the interfaces only.
INTERFACE_SOURCES = ("CMakeLists.txt", "package.xml", "msg", "cmake", "interfaces")
# The interface package besides ours: interfaces/tf2_msgs, a stand-in with TFMessage only.
TF2_MSGS = "tf2_msgs"


def tree(folder: str) -> list[tuple[str, list[str]]]:
    """data_files entries that mirror ``folder`` under share/flapping_sil/."""
    entries = []
    for directory in sorted(p for p in (HERE / folder).rglob("*") if p.is_dir()) + [HERE / folder]:
        files = sorted(str(f.relative_to(HERE)) for f in directory.iterdir() if f.is_file())
        if files:
            entries.append((f"share/{PACKAGE}/{directory.relative_to(HERE)}", files))
    return entries


def ament_prefixes() -> list[str]:
    """Install prefixes of the ROS 2 wheels visible to this interpreter: the environment
    root and, under build isolation, pip's build-environment overlay. A prefix is one
    that holds share/ament_cmake/cmake (ament_cmake's CMake config)."""
    candidates = [Path(sys.prefix)]
    for entry in sys.path:
        path = Path(entry)
        # <prefix>/lib/python3.11/site-packages -> <prefix>
        if path.name in ("site-packages", "dist-packages") and len(path.parents) >= 3:
            candidates.append(path.parents[2])
    prefixes: list[str] = []
    for candidate in candidates:
        if (candidate / "share" / "ament_cmake" / "cmake").is_dir():
            resolved = str(candidate.resolve())
            if resolved not in prefixes:
                prefixes.append(resolved)
    return prefixes


class BinaryDistribution(Distribution):
    """The wheel holds compiled extension modules: tag it cp311-cp311-linux, not py3-none-any."""

    def has_ext_modules(self) -> bool:
        return True

    def has_data(self) -> bool:
        # setuptools' editable_wheel installs data files only if `Distribution.has_data()`
        # is true, a method that does not exist (it is `has_data_files`): without this,
        # `pip install -e .` silently skips every data file, the typesupport libraries
        # in <venv>/lib included.
        return self.has_data_files()


class build_interfaces(build_ext):
    """build_ext that builds msg/ with CMake (rosidl) instead of compiling Extensions."""

    def finalize_options(self) -> None:
        super().finalize_options()
        self.extensions = []
        self._outputs: dict[str, str] = {}

    def run(self) -> None:
        cmake = shutil.which("cmake")
        if cmake is None:
            raise SystemExit("flapping_sil: building the ROS 2 interfaces in msg/ needs CMake "
                             "(>= 3.20) and a C/C++ compiler on PATH")
        prefixes = ament_prefixes()
        if not prefixes:
            raise SystemExit("flapping_sil: ament_cmake was not found next to this Python "
                             f"({sys.executable}); install the build requirements first "
                             "(requirements.txt / pyproject.toml [build-system])")
        # A fresh folder each time: under build isolation the overlay path changes between
        # builds, so a reused CMake cache would point at a deleted environment.
        Path(self.build_temp).mkdir(parents=True, exist_ok=True)
        work = Path(tempfile.mkdtemp(prefix="flapping_sil_msgs_", dir=self.build_temp)).resolve()
        # The prefix is read until install_data has run; remove it when setup.py exits.
        atexit.register(shutil.rmtree, work, True)
        build_dir, prefix = work / "build", work / "install"
        # CMake's source folder is a copy of the few files the interfaces need: the project's
        # own folder may hold the venv (.venv/), and CMake refuses to export include
        # directories (this venv's NumPy headers) that lie inside the source folder.
        source_dir = work / "src"
        source_dir.mkdir()
        for name in INTERFACE_SOURCES:
            if (HERE / name).is_dir():
                shutil.copytree(HERE / name, source_dir / name)
            else:
                shutil.copy2(HERE / name, source_dir / name)

        env = dict(os.environ)
        for var in ("AMENT_PREFIX_PATH", "CMAKE_PREFIX_PATH"):
            kept = [p for p in env.get(var, "").split(os.pathsep) if p and p not in prefixes]
            env[var] = os.pathsep.join(prefixes + kept)
        projects = [(source_dir, build_dir, ["-DFLAPPING_SIL_INSTALL_PYTHON_PACKAGE=OFF"])]
        extras = [] if _full_tf2_msgs_installed() else [TF2_MSGS]
        # the environment just checked is where the files go: CMake need not look itself
        projects += [(source_dir / "interfaces" / name, work / f"build_{name}", ["-DTF2_MSGS_REFUSE_IF_INSTALLED=OFF"])
                     for name in extras]
        jobs = str(max(1, os.cpu_count() or 1))
        for source, build, options in projects:
            configure = [
                cmake, "-S", str(source), "-B", str(build),
                f"-DCMAKE_INSTALL_PREFIX={prefix}",
                "-DCMAKE_BUILD_TYPE=Release",
                "-DBUILD_TESTING=OFF",
                *options,
                f"-DPython3_EXECUTABLE={sys.executable}",
                "-DPython3_FIND_STRATEGY=LOCATION",
                "-DPython3_FIND_VIRTUALENV=FIRST",
            ]
            for command in (configure,
                            [cmake, "--build", str(build), "--parallel", jobs],
                            [cmake, "--install", str(build)]):
                self.announce("running " + " ".join(command), level=2)
                subprocess.run(command, check=True, env=env)

        self._install_python_modules(prefix)
        self._add_data_files(prefix, extras)

    # -- the generated Python modules -> our flapping_sil package --------------------------
    def _install_python_modules(self, prefix: Path) -> None:
        inits = sorted(prefix.glob(f"lib*/python*/*-packages/{PACKAGE}/msg/__init__.py"))
        if len(inits) != 1:
            raise SystemExit(f"flapping_sil: generated Python package not found under {prefix}")
        generated = inits[0].parent.parent
        inplace = self.inplace or self.editable_mode
        target = HERE / PACKAGE if inplace else Path(self.build_lib).resolve() / PACKAGE
        target.mkdir(parents=True, exist_ok=True)

        # msg/ is wholly generated: replace it (a removed .msg must not leave its module).
        msg_target = target / "msg"
        if msg_target.exists():
            stray = [p for p in msg_target.glob("*.py") if not _is_generated(p)]
            if stray:
                raise SystemExit(f"flapping_sil: {msg_target} holds files the message "
                                 f"generator did not write ({stray[0].name}); not replacing it")
            shutil.rmtree(msg_target)
        msg_target.mkdir()
        sources = sorted((generated / "msg").glob("*.py"))
        for old in target.glob(f"{PACKAGE}_s__rosidl_typesupport_*"):
            old.unlink()
        # The generator's flapping_sil/__init__.py (empty) is deliberately NOT taken: ours is
        # the package's __init__.py.
        sources += sorted(generated.glob(f"{PACKAGE}_s__rosidl_typesupport_*.so"))
        for source in sources:
            destination = target / source.relative_to(generated)
            shutil.copy2(source, destination)
            self._outputs[str(destination)] = str(source)

    # -- lib/ share/ include/ -> data files under the environment root ---------------------
    def _add_data_files(self, prefix: Path, extras: list[str]) -> None:
        entries: dict[str, list[str]] = {}
        for top in ("lib", "share", "include"):
            for path in sorted((prefix / top).rglob("*")):
                relative = path.relative_to(prefix)
                if not path.is_file() or str(relative) in OWN_DATA:
                    continue
                if top == "lib" and relative.parts[1].startswith("python"):
                    continue  # the Python packages: ours handled above, the others below
                if "__pycache__" in relative.parts:
                    continue
                entries.setdefault(str(relative.parent), []).append(str(path))
        # Another interface package's generated Python package goes whole (its __init__.py,
        # msg/, typesupport modules) into this environment's site-packages; its egg-info
        # is left out: the files belong to this distribution, which uninstalls them.
        site = Path(sysconfig.get_path("platlib")).relative_to(sysconfig.get_path("data"))
        for name in extras:
            inits = sorted(prefix.glob(f"lib*/python*/*-packages/{name}/__init__.py"))
            if len(inits) != 1:
                raise SystemExit(f"flapping_sil: generated Python package {name} not found under {prefix}")
            package = inits[0].parent
            for path in sorted(package.rglob("*")):
                if path.is_file() and "__pycache__" not in path.parts:
                    destination = site / path.relative_to(package.parent).parent
                    entries.setdefault(str(destination), []).append(str(path))
        # install_data reads distribution.data_files when it runs (after build); extend the
        # same list object so a command finalized earlier sees the additions too.
        data_files = self.distribution.data_files
        if data_files is None:
            data_files = self.distribution.data_files = []
        data_files.extend(sorted(entries.items()))

    def get_outputs(self) -> list[str]:
        return list(self._outputs)

    def get_output_mapping(self) -> dict[str, str]:
        return dict(self._outputs)

    def get_source_files(self) -> list[str]:
        return ["CMakeLists.txt", "package.xml",
                *sorted(str(p.relative_to(HERE)) for p in (HERE / "msg").glob("*.msg")),
                *sorted(str(p.relative_to(HERE)) for p in (HERE / "cmake").glob("*.cmake")),
                *sorted(str(p.relative_to(HERE)) for p in (HERE / "interfaces").rglob("*") if p.is_file())]


def _full_tf2_msgs_installed() -> bool:
    """This environment has a full tf2_msgs already (ours has no TF2Error): building the
    stand-in would overwrite its files, so it is not built."""
    return (Path(sysconfig.get_path("data")) / "share" / TF2_MSGS / "msg" / "TF2Error.msg").is_file()


def _is_generated(path: Path) -> bool:
    with open(path, encoding="utf-8", errors="replace") as handle:
        first = handle.readline()
    return first.startswith(GENERATED_MARK) or (
        path.name == "__init__.py" and all(
            line.startswith(f"from {PACKAGE}.msg._") or not line.strip()
            for line in path.read_text(encoding="utf-8", errors="replace").splitlines()))


setup(
    distclass=BinaryDistribution,
    cmdclass={"build_ext": build_interfaces},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/flapping_sil"]),
        ("share/flapping_sil", ["package.xml"]),
        *tree("config"),
        *tree("bags"),          # the reference bags `flapping-sil score` compares against
    ],
)

"""Packaging: every runtime import declared; `pip install` into a fresh prefix, every verb runs
(issue 13, item 6).

Choice: ``pip install --no-deps --no-index --prefix P`` of a copy of the source tree
(offline, as CI's test stage has no network), then the installed ``P/bin/clutch-twin``
is run from outside the repository with only ``P``'s site-packages added to the path,
so the installed package (not the work tree) answers.  Its dependencies come from the
running environment; that they are declared is checked statically: every third-party
module imported anywhere in ``clutch_twin/`` must map (``importlib.metadata``) to a
distribution named in ``install_requires``, or for the ROS client modules, to one
reachable from the ``ros`` extra.
"""
from __future__ import annotations

import ast
import importlib.metadata as md
import os
import re
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SOURCE_ITEMS = ("setup.py", "setup.cfg", "package.xml", "resource", "clutch_twin", "launch",
                "config", "README.md")
ROS_MODULES = ("rclpy", "std_msgs", "sensor_msgs", "rosgraph_msgs", "std_srvs",
               "diagnostic_msgs", "rcl_interfaces", "builtin_interfaces", "geometry_msgs")


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _setup_requirements() -> tuple[list[str], dict[str, list[str]]]:
    tree = ast.parse((REPO / "setup.py").read_text(encoding="utf-8"))
    call = next(n for n in ast.walk(tree) if isinstance(n, ast.Call)
                and getattr(n.func, "id", "") == "setup")
    kw = {k.arg: ast.literal_eval(k.value) for k in call.keywords
          if k.arg in ("install_requires", "extras_require")}
    return kw["install_requires"], kw["extras_require"]


def _dist_name(req: str) -> str:
    return _norm(re.split(r"[\s;<>=!~\[]", req.strip(), maxsplit=1)[0])


def _closure(reqs: list[str]) -> set[str]:
    seen: set[str] = set()
    todo = [(_dist_name(r), re.findall(r"\[([^\]]+)\]", r)) for r in reqs]
    while todo:
        name, extras = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        try:
            requires = md.distribution(name).requires or []
        except md.PackageNotFoundError:
            continue
        wanted = {e.strip() for group in extras for e in group.split(",")}
        for r in requires:
            marker = r.split(";", 1)[1] if ";" in r else ""
            m = re.search(r'extra\s*==\s*"([^"]+)"', marker)
            if m and m.group(1) not in wanted:
                continue
            todo.append((_dist_name(r), []))
    return seen


def _imports() -> dict[str, set[str]]:
    found: dict[str, set[str]] = {}
    for path in (REPO / "clutch_twin").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            for name in names:
                top = name.split(".")[0]
                if top == "backports":
                    top = ".".join(name.split(".")[:2])
                found.setdefault(top, set()).add(str(path.relative_to(REPO)))
    return found


def test_every_third_party_import_is_a_declared_distribution() -> None:
    install, extras = _setup_requirements()
    declared = {_dist_name(r) for r in install}
    ros = _closure(extras["ros"])
    # an optional feature's extra (e.g. `dask` for sweep --scheduler) declares its imports too
    optional = _closure([r for name, group in extras.items() if name not in ("ros", "test")
                         for r in group])
    dists = md.packages_distributions()
    problems = []
    for module, files in sorted(_imports().items()):
        top = module.split(".")[0]
        if top in sys.stdlib_module_names or top == "clutch_twin":
            continue
        if module == "compression.zstd" or top == "compression":
            continue  # the standard library's zstd (Python >= 3.14); backports.zstd before
        names = {_norm(d) for d in dists.get(top, [])} | (
            {_norm(module)} if module.startswith("backports.") else set())
        if top in ROS_MODULES:
            if not names & ros:
                problems.append(f"{module} ({sorted(files)[0]}): not reachable from the ros extra")
        elif not names & (declared | optional):
            problems.append(f"{module} ({sorted(files)[0]}): distribution {sorted(names)} not in "
                            "install_requires or an optional extra")
    assert problems == []


def test_requirements_core_lists_what_setup_installs() -> None:
    install, _ = _setup_requirements()
    core = {_dist_name(line) for line in (REPO / "requirements-core.txt").read_text().splitlines()
            if line.strip() and not line.startswith("#")}
    assert {_dist_name(r) for r in install} <= core


# --------------------------------------------------------------------------- installed package

@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, str]]:
    root = tmp_path_factory.mktemp("pip")
    src = root / "src"
    src.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", "build")
    for item in SOURCE_ITEMS:
        path = REPO / item
        if path.is_dir():
            shutil.copytree(path, src / item, ignore=ignore)
        else:
            shutil.copy2(path, src / item)
    prefix = root / "prefix"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-index",
                    "--no-build-isolation", "--ignore-installed", "--prefix", str(prefix), str(src)],
                   check=True, cwd=root, capture_output=True, timeout=300)
    site = sysconfig.get_path("purelib", vars={"base": str(prefix), "platbase": str(prefix)})
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = site
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return prefix, env


def _cli(prefix: Path, env: dict[str, str], *args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(prefix / "bin" / "clutch-twin"), *args], env=env, cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def test_installed_package_is_the_one_imported(installed: tuple[Path, dict[str, str]],
                                               tmp_path: Path) -> None:
    prefix, env = installed
    out = subprocess.run([sys.executable, "-c", "import clutch_twin; print(clutch_twin.__file__)"],
                         env=env, cwd=tmp_path, capture_output=True, text=True, check=True)
    assert Path(out.stdout.strip()).is_relative_to(prefix)
    for shipped in ("config/hmcvt.yaml", "config/programs/program.schema.json",
                    "config/foxglove/bench_layout.json", "config/plotjuggler/bench.xml"):
        assert (prefix / "share" / "clutch_twin" / shipped).is_file(), shipped


def test_every_verb_help_and_a_tiny_run(installed: tuple[Path, dict[str, str]],
                                        tmp_path: Path) -> None:
    prefix, env = installed
    top = _cli(prefix, env, "--help", cwd=tmp_path)
    assert top.returncode == 0, top.stderr
    verbs = re.search(r"\{([a-z,-]+)\}", top.stdout).group(1).split(",")
    assert {"run", "info", "compare", "import-csv", "plot", "import-mdf", "export"} <= set(verbs)
    procs = {v: subprocess.Popen([str(prefix / "bin" / "clutch-twin"), v, "--help"], env=env,
                                 cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                 text=True) for v in verbs}
    for verb, proc in procs.items():
        out, err = proc.communicate(timeout=300)
        assert proc.returncode == 0 and f"usage: clutch-twin {verb}" in out, (verb, err)
    share = prefix / "share" / "clutch_twin" / "config"
    program = tmp_path / "tiny.yaml"
    program.write_text("name: tiny\nsteps:\n  - set: {valve: {k1: 1.0}}\n    wait: {time: 0.3}\n")
    bag = tmp_path / "bag"
    steps = [("run", "--config", str(share / "hmcvt.yaml"), "--program", str(program),
              "--out", str(bag), "--plot"),
             ("info", str(bag)),
             ("export", str(bag), "--format", "mdf4", "--out", str(tmp_path / "b.mf4")),
             ("plot", str(bag), "--out", str(tmp_path / "b.html"))]
    for argv in steps:
        res = _cli(prefix, env, *argv, cwd=tmp_path)
        assert res.returncode == 0, (argv, res.stderr)
    assert (bag / "plot.png").is_file() and (tmp_path / "b.mf4").is_file()

"""The compile cache under faults: a damaged cached module (truncated, overwritten, without its
manifest) is rebuilt with one line instead of crashing the process; a cache directory that
cannot be written falls back to a private one with one warning; processes starting together
on an empty cache build once and agree; stale staging folders are removed; ``ccdyn build``
builds everything ``ccdyn simulate`` needs.

The loaders run in subprocesses, so that a crash shows as a signal (a negative return code).
Most tests start from a copy of one built cache (the suite's own) and so only relink; the ones
that must compile from nothing are marked slow."""
import json
import os
import platform
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest

from ccdyn_gen.backends.c import build

from .built_cache import built_folders, copy_cache



def _have_compiler():
    try:
        return bool(build.compiler())
    except build.BackendUnavailable:
        return False


pytestmark = pytest.mark.skipif(not _have_compiler(), reason="no C compiler")

#: What each artefact's loader does in a fresh process (prints a line that depends on it).
LOADERS = {
    "library": ("from ccdyn_gen.backends.c.build import load_c_library\n"
                "ffi, lib = load_c_library(); print('dof', lib.ccdyn_n_dof(2))\n"),
    "fast": ("from ccdyn_gen.backends.c.build import load_fast_extension\n"
             "import warnings; warnings.simplefilter('error')\n"
             "print('fast', load_fast_extension() is not None)\n"),
    "cvode": ("from ccdyn_gen.backends.c.integrator import load_integrator\n"
              "print('sundials', load_integrator().sundials_version)\n"),
}

SIMULATE = ("from ccdyn_gen import paper_case, simulate\n"
            "robot, q0, qd0, tau = paper_case('free-fall')\n"
            "traj = simulate(robot, q0, qd0, 0.05)\n"
            "print(traj.solver['integrator'], repr(traj.q[-1].tolist()))\n"
            "print(repr(robot.forward_dynamics(q0, qd0, tau).tolist()))\n")


@pytest.fixture(scope="module")
def built_cache():
    """{name: folder} of the suite's built cache: the object files and the three modules."""
    return built_folders()


def run_python(code, cache, **env):
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env={**os.environ, "CCDYN_CACHE_DIR": str(cache), **env}, timeout=900)


def module_file(cache, built_cache, name):
    folder = cache / built_cache[name].name
    return next(p for p in folder.iterdir() if p.name != build.MANIFEST)


def damaged_lines(stderr):
    return [line for line in stderr.splitlines() if "is damaged" in line]


def test_a_change_to_the_build_recipe_gives_new_cache_folders(tmp_path, monkeypatch):
    """A cache that outlives a checkout (a CI runner's home) held a module that the current
    recipe would build differently (before its C file named itself in __FILE__) under the
    same key: the recipe is now part of every key."""
    keys = {name: build._artefact(name).folder for name in build.ARTEFACTS}
    keys["objects"] = build.objects_artefact().folder
    changed = tmp_path / "build.py"
    changed.write_bytes(build.BUILD_RECIPE.read_bytes() + b"\n# one more line\n")
    monkeypatch.setattr(build, "BUILD_RECIPE", changed)
    for name, key in keys.items():
        artefact = build.objects_artefact() if name == "objects" else build._artefact(name)
        assert artefact.folder != key, name


def test_a_native_build_is_opt_in_and_keyed_by_the_cpu(monkeypatch):
    """CCDYN_NATIVE=1 on x86-64 builds for this CPU (-march=native, without fused
    multiply-adds), and its keys hold the CPU's identity, so a cache shared with a machine of
    another CPU never loads a module built for this one; by default the baseline build."""
    def flags(value):
        out = subprocess.run(
            [sys.executable, "-c", "from ccdyn_gen.backends.c import build; "
             "print(' '.join(build.COMPILE_ARGS))"], capture_output=True, text=True,
            env={**os.environ, "CCDYN_NATIVE": value})
        assert out.returncode == 0, out.stderr
        return out.stdout.split()
    assert "-march=native" not in flags("0") and "-O3" in flags("0")
    native = flags("1")
    if platform.machine().lower() not in ("x86_64", "amd64"):
        assert "-march=native" not in native
        pytest.skip("not an x86-64 machine: always the baseline build")
    assert native[-2:] == build.NATIVE_ARGS
    monkeypatch.setattr(build, "COMPILE_ARGS", native)
    key = build.objects_artefact().folder
    monkeypatch.setattr(build, "cpu_identity", lambda: "another CPU")
    assert build.objects_artefact().folder != key


# ---- a damaged cached module is rebuilt, never loaded --------------------------------------------
@pytest.mark.slow  # rebuilds or relinks in a subprocess
@pytest.mark.parametrize("name", build.ARTEFACTS)
def test_a_truncated_cached_module_is_rebuilt_not_loaded(name, built_cache, tmp_path):
    cache = copy_cache(built_cache, tmp_path / "cache")
    damaged = module_file(cache, built_cache, name)
    size = damaged.stat().st_size
    with open(damaged, "r+b") as f:   # a full disk or a killed copy
        f.truncate(size // 3)
    out = run_python(LOADERS[name], cache)
    assert out.returncode == 0, (out.returncode, out.stderr)   # a signal would be negative
    lines = damaged_lines(out.stderr)
    assert len(lines) == 1 and damaged.name in lines[0] and "rebuilding" in lines[0], out.stderr
    assert f"has {size // 3} bytes, the manifest records {size}" in lines[0]
    assert damaged.stat().st_size == size and build.check_folder(damaged.parent,
                                                                 [damaged.name]) is None
    assert "compiled" in out.stderr and out.stdout.strip()
    again = run_python(LOADERS[name], cache)   # rebuilt once: the next process just loads it
    assert again.returncode == 0 and again.stderr == "" and again.stdout == out.stdout


@pytest.mark.slow  # rebuilds or relinks in a subprocess
@pytest.mark.parametrize("damage", ["garbage", "no manifest", "bad manifest"])
def test_garbage_bytes_or_a_missing_manifest_are_rebuilt(damage, built_cache, tmp_path):
    """On the thin entry's module (a relink of 2 s; the C library's takes 10 s, and its
    truncation is the test above), then a simulation that uses it."""
    cache = copy_cache(built_cache, tmp_path / "cache")
    module = module_file(cache, built_cache, "fast")
    if damage == "garbage":   # the right size, other bytes
        module.write_bytes(b"\x7fELF" + os.urandom(module.stat().st_size - 4))
        reason = "differs from the sha256"
    elif damage == "no manifest":   # a folder of an interrupted copy, or of another layout
        (module.parent / build.MANIFEST).unlink()
        reason = "has no manifest"
    else:
        (module.parent / build.MANIFEST).write_text("{not json")
        reason = "manifest is unreadable"
    loader = ("from ccdyn_gen.backends.c.build import load_fast_extension\n"
              "print('fast', load_fast_extension() is not None)\n")
    out = run_python(loader + SIMULATE, cache)
    assert out.returncode == 0, (out.returncode, out.stderr)
    lines = damaged_lines(out.stderr)
    assert len(lines) == 1 and reason in lines[0], out.stderr
    assert out.stdout.startswith("fast True\ncompiled ")


def test_check_folder_says_what_is_wrong(tmp_path):
    (tmp_path / "a.so").write_bytes(b"12345678")
    build.write_manifest(tmp_path, ["a.so"])
    assert build.check_folder(tmp_path, ["a.so"]) is None
    assert "does not list b.so" in build.check_folder(tmp_path, ["a.so", "b.so"])
    (tmp_path / "a.so").write_bytes(b"1234")
    assert build.check_folder(tmp_path, ["a.so"]) == "a.so has 4 bytes, the manifest records 8"
    (tmp_path / "a.so").unlink()
    assert build.check_folder(tmp_path, ["a.so"]) == "a.so is missing"
    manifest = json.loads((tmp_path / build.MANIFEST).read_text())
    assert manifest["files"]["a.so"]["size"] == 8 and len(manifest["files"]["a.so"]["sha256"]) == 64


# ---- a cache directory that cannot be written ---------------------------------------------------
def test_an_unwritable_cache_falls_back_to_a_private_one_with_one_warning(tmp_path, monkeypatch,
                                                                          capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    configured = blocker / "cache"   # cannot be created: its parent is a file
    monkeypatch.setenv("CCDYN_CACHE_DIR", str(configured))
    monkeypatch.setattr(build, "_FALLBACK", {})
    fallback = build.writable_cache_dir()
    assert fallback != configured and fallback.is_dir() and os.access(fallback, os.W_OK)
    assert build.writable_cache_dir() == fallback and build.search_dirs()[0] == fallback
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and "CCDYN_CACHE_DIR" in lines[0] and str(configured) in lines[0]
    shutil.rmtree(fallback)


def test_a_complete_cache_that_cannot_be_written_is_used_as_it_is(built_cache, tmp_path,
                                                                  monkeypatch, capsys):
    cache = copy_cache(built_cache, tmp_path / "cache")
    monkeypatch.setenv("CCDYN_CACHE_DIR", str(cache))
    monkeypatch.setattr(build, "_FALLBACK", {})

    def read_only(directory):
        raise PermissionError(13, "Read-only file system")
    monkeypatch.setattr(build, "_probe_writable", read_only)
    paths = build.ensure(list(build.ARTEFACTS), clean=True)
    assert all(cache in path.parents for path in paths.values())
    assert capsys.readouterr().err == "" and build._FALLBACK == {}


@pytest.mark.slow
def test_a_simulation_runs_on_an_unwritable_cache(tmp_path):
    """Compiles from nothing into the private cache (tens of seconds)."""
    (tmp_path / "a-file").write_text("")
    out = run_python(SIMULATE, tmp_path / "a-file" / "cache")
    assert out.returncode == 0, out.stderr
    warnings = [line for line in out.stderr.splitlines() if "cannot be written" in line]
    assert len(warnings) == 1 and "CCDYN_CACHE_DIR" in warnings[0]
    assert out.stdout.startswith("compiled ")


# ---- processes starting together ----------------------------------------------------------------
@pytest.mark.slow
def test_four_first_simulates_on_an_empty_cache_build_once_say_so_once_and_agree(built_cache,
                                                                                 tmp_path):
    """Four `ccdyn simulate` runs start together on a cache without the modules: one builds
    (from the object files: the compile from nothing is the unwritable cache's test) and
    says once what it compiles and how long it took; the other three wait for it; all four
    write the same trajectory; a rerun compiles nothing."""
    cache = copy_cache(built_cache, tmp_path / "cache", names=["objects"])
    env = {**os.environ, "CCDYN_CACHE_DIR": str(cache)}

    def simulate_into(out):
        return [sys.executable, "-m", "ccdyn_gen", "simulate", "--no-figures", "--duration",
                "0.05", "--out", str(out)]
    runs = [subprocess.Popen(simulate_into(tmp_path / f"out{k}"), stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, env=env) for k in range(4)]
    results = [(*run.communicate(timeout=900), run.returncode) for run in runs]
    for _, stderr, status in results:
        assert status == 0, stderr
    builders = [(stdout, stderr) for stdout, stderr, _ in results
                if any(line.startswith("ccdyn: compiling") for line in stderr.splitlines())]
    assert len(builders) == 1, [stderr for _, stderr, _ in results]
    stdout, stderr = builders[0]
    compiling = [line for line in stderr.splitlines() if "compiling" in line]
    assert len(compiling) == 1, stderr
    assert ("the C library, the thin Python entry and the CVODE loop" in compiling[0]
            and f"usually about {build.TYPICAL_BUILD_SECONDS} s" in compiling[0])
    assert "ccdyn: compiled the C library, the thin Python entry and the CVODE loop in " in stderr
    wall = next(ln for ln in stdout.splitlines() if ln.startswith("wall time:"))
    assert "compile (once): " in wall and "; run: " in wall
    trajectories = [np.load(tmp_path / f"out{k}" / "free-fall_0.05s" / "trajectory.npz")
                    for k in range(4)]
    for other in trajectories[1:]:
        assert np.array_equal(other["q"], trajectories[0]["q"])
    assert not [p for p in cache.iterdir() if p.name.startswith(build.STAGING_PREFIX)]
    again = subprocess.run(simulate_into(tmp_path / "again"), capture_output=True, text=True,
                           env=env)
    assert again.returncode == 0, again.stderr
    assert "compiling" not in again.stderr and "compile (once)" not in again.stdout


# ---- stale staging folders ----------------------------------------------------------------------
@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_stale_staging_folders_are_removed_by_the_next_build(built_cache, tmp_path):
    cache = copy_cache(built_cache, tmp_path / "cache")
    hour_ago = time.time() - 3600
    killed = cache / (build.STAGING_PREFIX + "_ccdyn_c_0123456789abcdef-x1y2z3")  # a killed build
    (killed / "final").mkdir(parents=True)
    old_layout = cache / "_ccdyn_c_0123456789abcdef-ab12cd34"   # an earlier layout's, an hour old
    old_layout.mkdir()
    os.utime(old_layout, (hour_ago, hour_ago))
    recent_old_layout = cache / "_ccdyn_fast_0123456789abcdef-ef56gh78"   # may be building now
    recent_old_layout.mkdir()
    out = subprocess.run([sys.executable, "-m", "ccdyn_gen", "build"], capture_output=True,
                         text=True, env={**os.environ, "CCDYN_CACHE_DIR": str(cache)})
    assert out.returncode == 0, out.stderr
    assert not killed.exists() and not old_layout.exists() and recent_old_layout.exists()
    assert all((cache / built_cache[name].name).is_dir() for name in built_cache)


def test_without_the_lock_only_old_staging_folders_are_removed(tmp_path):
    fresh = tmp_path / (build.STAGING_PREFIX + "fresh")
    old = tmp_path / (build.STAGING_PREFIX + "old")
    other = tmp_path / "not-a-staging-folder"
    for folder in (fresh, old, other):
        folder.mkdir()
    os.utime(old, (time.time() - 3600,) * 2)
    os.utime(other, (time.time() - 3600,) * 2)
    assert build.clean_stale_staging(tmp_path, locked=False) == [old.name]
    assert fresh.exists() and other.exists()
    assert build.clean_stale_staging(tmp_path, locked=True) == [fresh.name]


# ---- the first run ------------------------------------------------------------------------------
@pytest.mark.slow  # rebuilds or relinks in a subprocess
def test_ccdyn_build_builds_everything_simulate_needs(built_cache, tmp_path):
    """`ccdyn build` links the three modules from the object files into a cache at a longer
    path than the suite's, and each is the suite's module byte for byte (the cffi modules' C
    files name themselves, not the staging folder's path, in __FILE__: a build does not
    depend on where the cache is; a rebuilt module of another size once failed the
    truncation test's size check); then simulate compiles nothing."""
    cache = copy_cache(built_cache, tmp_path / ("a-longer-folder-name-" * 4) / "cache",
                       names=["objects"])  # links only
    env = {**os.environ, "CCDYN_CACHE_DIR": str(cache)}
    made = subprocess.run([sys.executable, "-m", "ccdyn_gen", "build"], capture_output=True,
                          text=True, env=env)
    assert made.returncode == 0, made.stderr
    for label in ("C kernels: ", "thin Python entry: ", "CVODE loop: "):
        assert label + str(cache) in made.stdout, made.stdout
    for name in build.ARTEFACTS:
        theirs = next(p for p in built_cache[name].iterdir() if p.name != build.MANIFEST)
        assert module_file(cache, built_cache, name).read_bytes() == theirs.read_bytes(), name
    run = subprocess.run([sys.executable, "-m", "ccdyn_gen", "simulate", "--no-figures",
                          "--duration", "0.05", "--out", str(tmp_path / "out")],
                         capture_output=True, text=True, env=env)
    assert run.returncode == 0, run.stderr
    assert "compiling" not in run.stderr and "compile (once)" not in run.stdout


# ---- pruning earlier builds -------------------------------------------------------------------
@pytest.mark.slow  # the command line in a subprocess
def test_prune_removes_only_the_builds_these_sources_do_not_use(built_cache, tmp_path):
    """`ccdyn build --prune` on a cache holding the current builds, two earlier ones (another
    key) and things of other kinds: the earlier two go (said with their size), the rest
    stays, and the current modules still load without a compile."""
    cache = copy_cache(built_cache, tmp_path / "cache")
    old = [cache / "_ccdyn_c_0123456789abcdef", cache / "_ccdyn_objects_fedcba9876543210"]
    for folder in old:
        folder.mkdir()
        (folder / "stale.so").write_bytes(b"x" * 1000)
    others = [cache / "mine", cache / "_ccdyn_c_not-a-key", cache / "_ccdyn_fast_0123456789abcdef"]
    others[0].mkdir()
    others[1].mkdir()
    others[2].write_text("a file, not a build folder")
    current = sorted(p.name for p in cache.iterdir() if p.name.startswith("_ccdyn_")
                     and p not in old and p not in others)
    made = subprocess.run([sys.executable, "-m", "ccdyn_gen", "build", "--prune"],
                          capture_output=True, text=True,
                          env={**os.environ, "CCDYN_CACHE_DIR": str(cache)})
    assert made.returncode == 0, made.stderr
    assert f"pruned 2 earlier build folders from {cache} (0.0 MB)" in made.stdout, made.stdout
    assert "compiling" not in made.stderr
    assert not any(folder.exists() for folder in old)
    assert all(p.exists() for p in others)
    assert sorted(p.name for p in cache.iterdir() if p.name.startswith("_ccdyn_")
                  and p not in others) == current
    out = run_python(LOADERS["library"], cache)
    assert out.returncode == 0 and out.stderr == "" and out.stdout.startswith("dof")
    assert build.prune(cache) == [] and build.prune(tmp_path / "absent") == []


def test_prune_reports_what_it_removed(built_cache, tmp_path):
    cache = copy_cache(built_cache, tmp_path / "cache", names=())
    folder = cache / "_ccdyn_cvode_0123456789abcdef"
    folder.mkdir()
    (folder / "a.so").write_bytes(b"x" * 1234)
    assert build.prune(cache) == [(folder.name, 1234)]


def test_the_native_bench_reports_medians_and_whether_the_builds_agree(monkeypatch):
    """python -m ccdyn_gen.bench.native's table from stubbed rounds (the real ones take
    minutes): medians per build, their ratio, and "no" when a digest differs."""
    import io
    from ccdyn_gen.bench import native
    rounds = iter([dict(release_ms=10.0, fd_4=4.0, fd_16=16.0, fdd_4=20.0, fdd_16=250.0,
                        digest=d) for d in ("a", "a", "a", "b")])
    monkeypatch.setattr(native, "run", lambda is_native: next(rounds))
    out = io.StringIO()
    assert native.main(rounds=2, file=out) == 0
    text = out.getvalue()
    assert "| forward dynamics, N = 16 (us) | 16 | 16 | 1.00 |" in text
    assert text.rstrip().endswith("bit for bit (trajectory, dynamics, derivatives): no")

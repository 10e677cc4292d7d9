"""The README's Python example runs as written."""
import re
import subprocess
import sys
from pathlib import Path

README = Path(__file__).resolve().parent.parent / "README.md"


def test_readme_python_example_runs(tmp_path):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert blocks, "README has no Python example"
    script = tmp_path / "example.py"
    script.write_text("\n".join(blocks))
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         cwd=tmp_path, timeout=300)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "run.npz").exists()


def test_readme_c_example_compiles_and_runs(tmp_path):
    import shutil

    import pytest

    import ccdyn_kernels
    if shutil.which("gcc") is None:
        pytest.skip("needs gcc")
    (block,) = re.findall(r"```c\n(.*?)```", README.read_text(), flags=re.S)
    source = tmp_path / "example.c"
    source.write_text(block)
    exe = tmp_path / "example"
    from ccdyn_gen.backends.c.build import c_include_dirs, c_sources
    build = subprocess.run(["gcc", "-std=c99", "-O2", "-Wall", "-Werror",
                            *[f"-I{d}" for d in c_include_dirs()], str(source),
                            *map(str, c_sources()), "-lm", "-o", str(exe)],
                           capture_output=True, text=True)
    assert build.returncode == 0, build.stderr
    run = subprocess.run([str(exe)], capture_output=True, text=True)
    assert run.returncode == 0 and run.stdout.startswith("status 0, tyddot_1 = ")
    from ccdyn_gen import Robot
    u = [0.0, 0.0, 0.24] * 2
    want = Robot.paper(backend="numpy", coordinates="bending").forward_dynamics(
        u, [0] * 6, [0] * 6)[1]
    got = float(run.stdout.split("=")[1])
    assert abs(got - want) <= 1e-5 * abs(want)

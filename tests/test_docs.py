"""The code of the README and of every docs page runs, and what the pages name exists.

Per page (README.md and docs/*.md): the ```python blocks run, in order, as one script; the
```c blocks compile with the C library and run; the ```toml blocks are robot files; the
commands of the ```sh blocks and the inline `ccdyn ...` / `python -m ...` commands parse or
name what exists; relative links and quoted repository paths exist. Blocks not meant to run
are marked ```python-norun (or ```text). docs/testing.md describes this."""
import json
import re
import shutil
import subprocess

import pytest

from .docs_blocks import (PAGES, ROOT, blocks, check_command, inline_commands, missing_links,
                          missing_paths, name, run_python, shell_commands)

PYTHON_PAGES = [p for p in PAGES if blocks(p, "python")]
C_PAGES = [p for p in PAGES if blocks(p, "c")]


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
@pytest.mark.parametrize("page", PYTHON_PAGES, ids=name)
def test_python_blocks_run(page, tmp_path):
    out = run_python(page, tmp_path)
    assert out.returncode == 0, f"{name(page)}:\n{out.stderr}"


@pytest.mark.parametrize("page", PAGES, ids=name)
def test_links_and_paths_exist(page):
    assert missing_links(page) == [], name(page)
    assert missing_paths(page) == [], name(page)


@pytest.mark.parametrize("page", PAGES, ids=name)
def test_commands_exist(page):
    commands = [argv for body in blocks(page, "sh") for argv in shell_commands(body)]
    commands += inline_commands(page)
    problems = [(" ".join(argv), why) for argv in commands
                if (why := check_command(argv)) is not None]
    assert problems == [], name(page)


@pytest.mark.parametrize("page", PAGES, ids=name)
def test_no_issue_numbers(page):
    text = page.read_text()
    assert not re.search(r"(?<![\w&/])#\d+\b|\bissue \d+", text, flags=re.I), name(page)


def test_toml_blocks_are_robot_files(tmp_path):
    from ccdyn_gen import Robot
    found = 0
    for page in PAGES:
        for k, body in enumerate(blocks(page, "toml")):
            path = tmp_path / f"{page.stem}_{k}.toml"
            path.write_text(body)
            Robot.from_file(path)
            found += 1
    assert found


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
@pytest.mark.parametrize("page", C_PAGES, ids=name)
def test_c_blocks_compile_and_run(page, tmp_path):
    if shutil.which("gcc") is None:
        pytest.skip("needs gcc")
    from ccdyn_gen.backends.c.build import c_include_dirs, c_sources
    for k, body in enumerate(blocks(page, "c")):
        source = tmp_path / f"example{k}.c"
        source.write_text(body)
        exe = tmp_path / f"example{k}"
        # -O0: a check of the example, not of its speed (the generated kernels compile
        # several times faster)
        build = subprocess.run(["gcc", "-std=c99", "-O0", "-Wall", "-Werror",
                                *[f"-I{d}" for d in c_include_dirs()], str(source),
                                *map(str, c_sources()), "-lm", "-o", str(exe)],
                               capture_output=True, text=True)
        assert build.returncode == 0, build.stderr
        run = subprocess.run([str(exe)], capture_output=True, text=True, timeout=60)
        assert run.returncode == 0, run.stdout + run.stderr
        if "tyddot_1 = " in run.stdout:   # c-api.md: the straight robot, against Python
            from ccdyn_gen import Robot
            want = Robot.paper(backend="numpy", coordinates="bending").forward_dynamics(
                [0.0, 0.0, 0.24] * 2, [0] * 6, [0] * 6)[1]
            assert run.stdout.startswith("status 0, tyddot_1 = ")
            got = float(run.stdout.split("=")[1])
            assert abs(got - want) <= 1e-5 * abs(want)


def test_cosserat_tables_are_the_stored_results():
    """docs/cosserat.md shows the tables of docs/cosserat_results.json as written."""
    results = json.loads((ROOT / "docs" / "cosserat_results.json").read_text())
    page = (ROOT / "docs" / "cosserat.md").read_text()
    for variant in results["variants"].values():
        assert variant["table"] in page and variant["damping_table"] in page
        assert variant["label"] in page


def test_speed_page_is_bench_output():
    """docs/speed.md is one run of `ccdyn bench --markdown docs/speed.md`."""
    page = (ROOT / "docs" / "speed.md").read_text()
    assert re.search(r"^Written by `ccdyn bench [^`]*--markdown docs/speed\.md` in one run on "
                     r".+ \d+ CPUs, Python \d", page, flags=re.M), page[:300]
    for heading in ("## Dynamics, paper chart", "## Simulation", "## Derivatives"):
        assert heading in page

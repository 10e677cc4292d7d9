"""The README is a front door: short, its example runs, its command table is complete and
its two commands for a fresh machine are the ones CI relies on. (tests/test_docs.py runs the
code of every page, the README included, and checks what the pages name.)"""
import argparse

import pytest

from .docs_blocks import README, blocks, run_python


def test_readme_is_short():
    assert len(README.read_text().splitlines()) <= 300


def test_readme_fresh_machine_commands():
    (first, *_), text = blocks(README, "sh"), README.read_text()
    assert 'pip install -e ".[dev]" && ccdyn simulate' in first
    assert "make test" in first
    assert "MODEL" + ".md" not in text   # the model document is docs/model.md


@pytest.mark.slow  # over a second of CPU (docs/testing.md)
def test_readme_python_example_runs(tmp_path):
    assert blocks(README, "python"), "README has no Python example"
    out = run_python(README, tmp_path)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "run.npz").exists()


def test_readme_lists_every_command_and_option():
    from ccdyn_gen.cli.main import parser
    text = README.read_text()
    sub = next(a for a in parser()._actions if isinstance(a, argparse._SubParsersAction))
    missing = []
    for command, p in sub.choices.items():
        if f"`ccdyn {command}" not in text:
            missing.append(command)
        for action in p._actions:
            for option in action.option_strings:
                if option not in ("-h", "--help") and f"`{option}" not in text \
                        and f" {option}`" not in text and f", `{option}`" not in text:
                    missing.append(f"{command} {option}")
    for option in ("--json", "--strict"):   # check-appendix parses its own options
        if f"`{option}" not in text:
            missing.append(f"check-appendix {option}")
    assert missing == [], f"README's command table lacks {missing}"

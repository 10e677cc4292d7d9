"""What the documentation tests share: the pages, their fenced code blocks, and checks of the
commands, modules and paths they name (tests/test_docs.py, tests/test_readme.py)."""
import glob
import importlib.util
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
PAGES = [README] + sorted((ROOT / "docs").glob("*.md"))

#: Pages another branch is writing; a link to one of them may precede the page. Empty this
#: once they are merged.
PENDING = set()

FENCE = re.compile(r"^```([\w-]*)[^\n]*\n(.*?)^```", re.S | re.M)


def name(page):
    return str(Path(page).relative_to(ROOT))


def blocks(page, info):
    """The fenced blocks of `page` whose info string is `info`, in order."""
    return [body for kind, body in FENCE.findall(Path(page).read_text()) if kind == info]


def prose(page):
    """The page without its fenced blocks."""
    return FENCE.sub("", Path(page).read_text())


def run_python(page, cwd, timeout=600):
    """Run the page's ```python blocks, in order, as one script in `cwd`."""
    script = Path(cwd) / "page_example.py"
    script.write_text("\n\n".join(blocks(page, "python")))
    env = {**os.environ, "MPLBACKEND": "Agg"}
    return subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout, env=env)


# --- shell commands -------------------------------------------------------------------------

def shell_commands(text):
    """The simple commands of a shell block: continuation lines joined, comments dropped,
    split at &&, ||, ; and |."""
    text = text.replace("\\\n", " ")
    out = []
    for line in text.splitlines():
        line = re.sub(r"(^|\s)#.*$", "", line).strip()
        for part in re.split(r"&&|\|\||;|\|", line):
            if part.strip():
                out.append(shlex.split(part))
    return out


def _makefile_targets():
    return set(re.findall(r"^([\w-]+):", (ROOT / "Makefile").read_text(), flags=re.M))


def _extras():
    import tomllib
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())
    return set(data["project"].get("optional-dependencies", {}))


def check_ccdyn(argv):
    """None if `ccdyn argv...` parses with the command line's parser, else the reason."""
    from ccdyn_gen.cli.main import parser
    if argv and argv[0] == "check-appendix":
        bad = [a for a in argv[1:] if a not in ("--json", "--strict", "-h", "--help")]
        return f"unknown options {bad}" if bad else None
    if argv and argv[0] == "latex" and len(argv) > 1 and not argv[1].startswith("-"):
        from ccdyn_gen import latex_names
        if argv[1].split("[")[0] not in latex_names():
            return f"no LaTeX term {argv[1]!r}"
    import contextlib
    import io
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err):
            parser().parse_args(argv)
    except SystemExit as exc:
        return f"does not parse ({exc.code}): {err.getvalue().strip()}"
    return None


def check_command(argv):
    """None if the command names what exists (a ccdyn command that parses, an importable
    module, a Makefile target, a pyproject extra), else the reason; other programs pass."""
    if not argv:
        return None
    if argv[0] == "ccdyn":
        return check_ccdyn(argv[1:])
    if argv[0] in ("python", "python3") and len(argv) > 2 and argv[1] == "-m":
        if argv[2] == "ccdyn_gen":
            return check_ccdyn(argv[3:])
        if argv[2] == "pytest":
            return None
        return None if importlib.util.find_spec(argv[2]) else f"no module {argv[2]}"
    if argv[0] == "make":
        missing = [t for t in argv[1:] if "=" not in t and t not in _makefile_targets()]
        return f"no Makefile target {missing}" if missing else None
    if argv[0] == "pip" and "install" in argv:
        for arg in argv:
            m = re.fullmatch(r"\.\[([\w,-]+)\]", arg)
            if m and not set(m.group(1).split(",")) <= _extras():
                return f"no extra {m.group(1)} in pyproject.toml"
    return None


def inline_commands(page):
    """Commands quoted inline (`ccdyn ...`, `python -m ...`) without placeholders."""
    out = []
    for span in re.findall(r"`([^`\n]+)`", prose(page)):
        if not re.match(r"(ccdyn|python3? -m) ", span) or re.search(r"[\[\]|<>]|\.\.\.", span):
            continue
        argv = shlex.split(span)
        if any(re.fullmatch(r"[A-Z][A-Z0-9_,]*", a) for a in argv):   # FILE, KG, FX,FY,FZ
            continue
        out.append(argv)
    return out


# --- paths ----------------------------------------------------------------------------------

def missing_links(page):
    """Relative links and images of the page whose target does not exist."""
    page = Path(page)
    out = []
    for target in re.findall(r"\]\(([^)\s]+)\)", prose(page)):
        if re.match(r"[a-z]+:", target) or target.startswith("#"):
            continue
        path = (page.parent / target.split("#")[0]).resolve()
        rel = os.path.relpath(path, ROOT)
        if not path.exists() and rel not in PENDING:
            out.append(target)
    return out


def missing_paths(page):
    """Repository paths quoted in backticks (`derive/charts.py`, `docs/figures/*.png`) that
    do not exist; a path counts when its first component is a top-level directory."""
    top = {p.name for p in ROOT.iterdir() if p.is_dir() and not p.name.startswith(".")
           and p.name not in ("out", "build", "dist") and not p.name.endswith(".egg-info")}
    out = []
    for span in re.findall(r"`([^`\n]+)`", prose(page)):
        for token in span.split():
            token = token.strip("(),;:")
            if "/" not in token or token.split("/")[0] not in top:
                continue
            if not re.fullmatch(r"[\w./*-]+", token):
                continue
            if token in PENDING:
                continue
            if not glob.glob(str(ROOT / token)):
                out.append(token)
    return out

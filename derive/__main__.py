"""`python -m ccdyn_derive` (`make derive`): derive, print and write generated/."""
import argparse
import os
import subprocess
import sys
import time
from pathlib import Path


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m ccdyn_derive",
                                     description="Regenerate the kernels in generated/.")
    parser.add_argument("--out", type=Path, default=None,
                        help="output directory (default: the repository's generated/)")
    args = parser.parse_args(argv)
    if os.environ.get("PYTHONHASHSEED") != "0":
        # SymPy's internal ordering can depend on string hashing: pin it so that two runs
        # give identical bytes.
        env = dict(os.environ, PYTHONHASHSEED="0")
        forwarded = sys.argv[1:] if argv is None else list(argv)
        return subprocess.call([sys.executable, "-m", "ccdyn_derive", *forwarded], env=env)
    from . import codegen, latex, specs

    start = time.perf_counter()
    kernel_specs = specs.all_specs()
    files = codegen.render_all(kernel_specs, latex.latex_terms())
    target = args.out or codegen.GENERATED
    codegen.write_generated(files, target)
    print(f"wrote {len(files)} files to {target} in {time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""What the real robot's model can do on val when val is allowed into the fit (docs/
validation.md, "What the model can do on val"). A diagnostic, not a result: the page's val
RMSE is the prediction of a fit on train alone, and stays that. Two refits of the page's
model (ROBOT_MODEL, 61 numbers), each from the page's fit (docs/figures/
validation_results.json):

- **on val alone** (every 2nd sample of val, VAL_ONLY_EVALUATIONS evaluations): the RMSE on
  the fitted (even) samples and on the others (odd; next to fitted ones in time, so a weak
  hold-out) and on train. Whether the model's form, without a memory of the path, can
  follow val's patterns at all;
- **on train and val together** (every 8th sample of train as the page's fit, every 2nd of
  val, each split's own mean offset subtracted, JOINT_EVALUATIONS evaluations): whether one
  set of numbers serves both splits, and at what cost on train;
- and, for comparison, **on more of train** (every 4th sample, TRAIN_EVALUATIONS
  evaluations; train only, so its val is a prediction): whether more of train moves val.

    python -m ccdyn_studies.validation_capacity [--parts val,joint,train] [results.json]
    # about 1, 1.5 and 1 minutes on the project's idle 2-core machine (5 times as long
    # under the load of a test run)

Reads ../shared/ref at run time (validation.reference_dir); skips with a message without it.
"""
import json
import sys
import time
from pathlib import Path

import numpy as np

from . import validation

RESULTS = Path(__file__).resolve().parents[1] / "figures" / "validation_results.json"
#: every k-th sample of each split that a fit sees (train's as in the page's fit)
EVERY = {"train": 8, "val": 2}
VAL_ONLY_EVALUATIONS = 10
JOINT_EVALUATIONS = 12
TRAIN_EVERY = 4
TRAIN_EVALUATIONS = 10
PARTS = ("val", "joint", "train")


class SplitsModel(validation.TDCRModel):
    """The page's model whose residual is the concatenation of the residuals of several splits
    (each with its own mean offset and its own kept solutions), for fit_tdcr: the u and tip
    fit_tdcr passes are ignored. splits: {name: (labels, u, tip, times)}."""

    def __init__(self, config, splits, every, **options):
        super().__init__(config, **options)
        self.splits, self.every = splits, every

    def residual(self, x, u=None, tip=None, key=None, every=1, times=None, labels=None):
        return np.concatenate([
            super(SplitsModel, self).residual(x, su, stip, key=name, every=self.every[name],
                                              times=stimes, labels=slabels)
            for name, (slabels, su, stip, stimes) in self.splits.items()])

    def keep(self, x, u=None, key=None, every=1, times=None, labels=None):
        for name, (slabels, su, _, stimes) in self.splits.items():
            super().keep(x, su, name, self.every[name], stimes, slabels)


def split_rmse(model, x, data, split, part=slice(None)):
    """The tip RMSE (mm) of split (its samples `part`, their own mean offset subtracted) at x."""
    labels, u, tip, times = data[split]
    e = (validation.predict_samples(model, x, u, times, labels) - tip)[part]
    return 1e3 * validation.tip_rmse(e - e.mean(axis=0))


def refit(config, results, data, splits, evaluations, every=EVERY):
    """The page's model refitted on `splits` (every: {split: k}) from the page's fit:
    (x, seconds)."""
    model = SplitsModel(config, {s: data[s] for s in splits}, every, **results["model"])
    start = time.perf_counter()
    _, u, tip, _ = data[splits[0]]   # fit_tdcr's own arguments; SplitsModel reads its splits
    fit = validation.fit_tdcr(model, u, tip, max_nfev=evaluations,
                              x0=np.asarray(results["x"], float))
    return fit.x, time.perf_counter() - start


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    if {"-h", "--help"} & set(argv):
        print(__doc__)
        return 0
    parts = PARTS
    if "--parts" in argv:
        k = argv.index("--parts")
        parts = tuple(argv[k + 1].split(",")) if k + 1 < len(argv) else ()
        del argv[k:k + 2]
        bad = [p for p in parts if p not in PARTS]
        if bad or not parts:
            raise SystemExit(f"--parts: choose from {','.join(PARTS)} (got {bad or 'none'})")
    ref = validation.reference_dir()
    if ref is None:
        print("skipped: ../shared/ref (the reference data) is not here")
        return 0
    results = json.loads(Path(argv[0] if argv else RESULTS).read_text())["robot"]
    config = validation.load_tdcr_config(ref)
    data = {s: (*validation.load_tdcr(ref, s), validation.load_tdcr_times(ref, s))
            for s in ("tendon_pull", "train", "val")}
    plain = validation.TDCRModel(config, **results["model"])
    page = np.asarray(results["x"], float)
    even, odd = slice(0, None, 2), slice(1, None, 2)
    print("| fit | evaluations | s | tendon_pull (mm) | train (mm) | val (mm) | val, fitted "
          "samples (mm) | val, the others (mm) |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")

    def row(name, x, evaluations, seconds):
        cells = [split_rmse(plain, x, data, s) for s in ("tendon_pull", "train", "val")]
        cells += [split_rmse(plain, x, data, "val", even), split_rmse(plain, x, data, "val", odd)]
        print(f"| {name} | {evaluations} | {seconds:.0f} | "
              + " | ".join(f"{c:.2f}" for c in cells) + " |", flush=True)

    row("the page's fit (train only)", page, "", 0.0)
    if "val" in parts:
        x, seconds = refit(config, results, data, ["val"], VAL_ONLY_EVALUATIONS)
        row("refitted on val alone (every 2nd)", x, VAL_ONLY_EVALUATIONS, seconds)
    if "joint" in parts:
        x, seconds = refit(config, results, data, ["train", "val"], JOINT_EVALUATIONS)
        row("refitted on train (every 8th) and val (every 2nd)", x, JOINT_EVALUATIONS, seconds)
    if "train" in parts:
        x, seconds = refit(config, results, data, ["train"], TRAIN_EVALUATIONS,
                           every={"train": TRAIN_EVERY})
        row(f"refitted on train alone (every {TRAIN_EVERY}th)", x, TRAIN_EVALUATIONS, seconds)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Where the real robot's held-out error comes from (docs/validation.md, "What train does not
tell about val"): the page's fit (docs/figures/validation_results.json) replayed on train and
val, then

- a correction learned from train's residuals as a function of the nine servo values (ridge
  least squares on polynomial features: linear, 10 numbers per coordinate, or quadratic,
  55), applied to val: whether val's error is a smooth function of the drives that train
  shows; and the linear one with each tendon's last direction of motion (history_features):
  whether it is one of the drives and the way they last moved;
- how far val's servo values are from train's, and val's error by whether they stay within
  train's range, per section;
- the RMSE by pattern group (the files' pattern labels) on both splits;
- the measured tips of samples (train and val together) whose nine servo readings agree
  within SAME_DRIVE mm (Euclidean): how far apart the robot is at the same drive, which
  bounds what any model of the tip as a function of the drive alone can reach.

    python -m ccdyn_studies.validation_residuals [results.json]

Reads ../shared/ref at run time (validation.reference_dir); skips with a message without it.
"""
import collections
import json
import sys
from pathlib import Path

import numpy as np

from . import validation

RESULTS = Path(__file__).resolve().parents[1] / "figures" / "validation_results.json"
#: the ridge weights tried (on servo values in mm)
RIDGE = (0.0, 1.0, 100.0)
#: servo readings this close (mm, Euclidean over the nine) count as the same drive: three
#: steps of the readings' resolution (0.0153 mm)
SAME_DRIVE = 0.05


def servo_features(u, degree):
    """[1, u_i, (u_i u_j for i <= j if degree 2)] per sample; u (n, 9) in mm."""
    cols = [np.ones(len(u))]
    if degree >= 1:
        cols += [u[:, i] for i in range(u.shape[1])]
    if degree >= 2:
        cols += [u[:, i] * u[:, j] for i in range(u.shape[1]) for j in range(i, u.shape[1])]
    return np.array(cols).T


def last_motion(labels, u, threshold=0.02):
    """Per sample and tendon, the sign of its last motion (+1 hauled in, -1 let out, 0 none
    yet) within the sample's pattern: steps under threshold (mm) leave it as it was."""
    u = np.asarray(u, float)
    out = np.zeros_like(u)
    pattern = ["_".join(label.split("_")[1:]).replace("_hold", "") for label in labels]
    last = np.zeros(u.shape[1])
    for t in range(len(u)):
        if t == 0 or pattern[t] != pattern[t - 1]:
            last = np.zeros(u.shape[1])
        else:
            step = u[t] - u[t - 1]
            last = np.where(np.abs(step) > threshold, np.sign(step), last)
        out[t] = last
    return out


def history_features(labels, u):
    """[1, u_i, s_i, u_i s_i] per sample, s the sign of each tendon's last motion
    (last_motion): a correction that may differ on a pull's way out and way back."""
    s = last_motion(labels, u)
    return np.hstack([servo_features(u, 1), s, u * s])


def ridge_fit(a, error, ridge):
    """The weights W of error ~ a W, ridge-regularized (the constant column too)."""
    return np.linalg.solve(a.T @ a + ridge * np.eye(a.shape[1]), a.T @ error)


def ridge_correction(u, error, degree, ridge):
    """The weights W (features x 3) of error ~ servo_features(u, degree) W, ridge-regularized
    (the constant too: the offset is subtracted afterwards anyway)."""
    return ridge_fit(servo_features(u, degree), error, ridge)


def rmse(e):
    """The tip RMSE with the mean offset subtracted (the source's convention), e (n, 3)."""
    return validation.tip_rmse(np.asarray(e) - np.mean(e, axis=0))


def replay(ref, results):
    """{split: (labels, u in mm (n, 9), predicted - measured in mm (n, 3))} at the fit."""
    model = validation.TDCRModel(validation.load_tdcr_config(ref), **results["model"])
    x = np.asarray(results["x"], float)
    out = {}
    for split in ("train", "val"):
        labels, u, tip = validation.load_tdcr(ref, split)
        pred = validation.predict_samples(model, x, u, validation.load_tdcr_times(ref, split),
                                          labels)
        out[split] = (labels, 1e3 * u, 1e3 * (pred - tip))
    return out


def by_group(labels, error):
    """{pattern group: (samples, RMS of the tip error)}, the split's mean offset subtracted
    (not each group's own)."""
    centred = np.asarray(error) - np.mean(error, axis=0)
    groups = collections.defaultdict(list)
    for label, e in zip(labels, centred):
        groups["_".join(label.split("_")[1:3])].append(float(e @ e))
    return {k: (len(v), float(np.sqrt(np.mean(v)))) for k, v in sorted(groups.items())}


def same_drive_pairs(u, tip, delta=SAME_DRIVE):
    """[(i, j, distance of the tips)] for the pairs i < j whose servo readings u (n, 9, mm)
    are within delta (Euclidean); tip (n, 3) in mm."""
    out = []
    for i in range(len(u) - 1):
        close = np.linalg.norm(u[i + 1:] - u[i], axis=1) < delta
        for j in np.nonzero(close)[0] + i + 1:
            out.append((i, int(j), float(np.linalg.norm(tip[j] - tip[i]))))
    return out


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    ref = validation.reference_dir()
    if ref is None:
        print("skipped: ../shared/ref (the reference data) is not here")
        return 0
    results = json.loads(Path(argv[0] if argv else RESULTS).read_text())["robot"]
    data = replay(ref, results)
    (labels_tr, u_tr, e_tr), (labels_va, u_va, e_va) = data["train"], data["val"]
    print(f"the page's fit: train {rmse(e_tr):.2f} mm, val {rmse(e_va):.2f} mm\n")
    print("| correction learned on train | ridge | train (mm) | val (mm) |")
    print("| --- | ---: | ---: | ---: |")
    for degree, name in ((1, "linear in the servo values"), (2, "quadratic")):
        for ridge in RIDGE:
            w = ridge_correction(u_tr, e_tr, degree, ridge)
            print(f"| {name} | {ridge:g} | {rmse(e_tr - servo_features(u_tr, degree) @ w):.2f} | "
                  f"{rmse(e_va - servo_features(u_va, degree) @ w):.2f} |")
    h_tr, h_va = history_features(labels_tr, u_tr), history_features(labels_va, u_va)
    for ridge in RIDGE:
        w = ridge_fit(h_tr, e_tr, ridge)
        print(f"| linear, with each tendon's last direction of motion | {ridge:g} | "
              f"{rmse(e_tr - h_tr @ w):.2f} | {rmse(e_va - h_va @ w):.2f} |")
    nearest = np.array([np.linalg.norm(u_tr - u, axis=1).min() for u in u_va])
    neighbour = np.array([np.partition(np.linalg.norm(u_tr - u, axis=1), 1)[1] for u in u_tr])
    print(f"\nthe median distance in servo space (mm) from a val sample to the nearest train "
          f"sample: {np.median(nearest):.2f}; from a train sample to its nearest other: "
          f"{np.median(neighbour):.2f}")
    top = np.array([u_tr[:, 3 * k:3 * k + 3].max() for k in range(3)])
    print("the largest servo value per section (mm), train:", np.round(top, 2).tolist(),
          "val:", np.round([u_va[:, 3 * k:3 * k + 3].max() for k in range(3)], 2).tolist())
    inside = np.all([u_va[:, 3 * k:3 * k + 3].max(axis=1) <= top[k] for k in range(3)], axis=0)
    centred = e_va - e_va.mean(axis=0)
    norms = np.linalg.norm(centred, axis=1)
    for name, keep in (("within train's range", inside), ("beyond it", ~inside)):
        print(f"val samples {name}: {int(keep.sum())}, RMSE "
              f"{float(np.sqrt(np.mean(norms[keep] ** 2))):.2f} mm")
    for split, (labels, _, e) in data.items():
        print(f"\n{split} by pattern group (samples, RMSE mm, the split's offset):",
              {k: (n, round(r, 2)) for k, (n, r) in by_group(labels, e).items()})
    labels, u, tip = [], [], []
    for split in ("train", "val"):
        l_s, u_s, tip_s = validation.load_tdcr(ref, split)
        labels += l_s
        u.append(1e3 * u_s)
        tip.append(1e3 * tip_s)
    u, tip = np.vstack(u), np.vstack(tip)
    pairs = same_drive_pairs(u, tip)
    pattern = ["_".join(label.split("_")[1:]).replace("_hold", "") for label in labels]
    print(f"\nsamples of train and val whose servo readings agree within {SAME_DRIVE} mm: "
          f"{len(pairs)} pairs")
    for name, keep in (("all", lambda i, j, d: True),
                       ("in one pattern, not next to each other", lambda i, j, d:
                        pattern[i] == pattern[j] and j - i > 1),
                       ("next to each other in one pattern", lambda i, j, d:
                        pattern[i] == pattern[j] and j - i == 1),
                       ("in different patterns", lambda i, j, d: pattern[i] != pattern[j])):
        d = np.array([d for i, j, d in pairs if keep(i, j, d)])
        if d.size:
            print(f"  {name}: {d.size} pairs, their tips {np.sqrt(np.mean(d ** 2)):.2f} mm "
                  f"apart (RMS; median {np.median(d):.2f}, largest {d.max():.2f})")
    for i, j, d in pairs:
        if pattern[i] != pattern[j]:
            print(f"    {labels[i]} and {labels[j]}: {d:.2f} mm")
    return 0


if __name__ == "__main__":
    sys.exit(main())

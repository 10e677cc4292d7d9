"""The converged Cosserat rod's tip over the release of the comparison (docs/cosserat.md), made
once and stored as package data (``rod_reference.json``), so that ``ccdyn bench`` does not
rerun the rod:

    python -m ccdyn_gen.bench.comparison_reference ccdyn_gen/bench/rod_reference.json

It runs the study's PyElastica rods (ccdyn_studies.cosserat.rod_transient: 100 and 200
elements, G = E, PositionVerlet at 0.8 of the stable step, the study's Kelvin-Voigt damper)
for 1 s at both dampings and stores the first-order Richardson extrapolation 2 X(200) - X(100)
of the tip's x, y, z every 5 ms (the study's "rod, n -> inf"; its tip y is the one stored in
docs/cosserat_results.json), and the rod's static sag and first two bending frequencies from
there. Needs PyElastica (the cosserat extra) and the studies of an
editable install; a few minutes on 2 cores.
"""
import json
import sys
import time

ELEMENTS = (100, 200)
EVERY = 5   # keep every 5th 1 ms sample


def make(path, elements=ELEMENTS, duration=1.0, log=print):
    from ccdyn_studies import cosserat as study
    EI = study.VARIANTS["paper"]["EI"]
    study._warm_up()
    out = dict(description=(
        "tip (x, y, z) of the converged Cosserat rod (first-order Richardson extrapolation "
        f"2 X({elements[1]}) - X({elements[0]}) of PyElastica rods, G = E, the Kelvin-Voigt "
        "damper of docs/studies/cosserat.py) on the release of docs/cosserat.md: the paper's "
        "robot (EI = K/L0) straight and horizontal along z, at rest, gravity along -y"),
        command="python -m ccdyn_gen.bench.comparison_reference " + str(path),
        pyelastica=study.pyelastica_version(), elements=list(elements), duration=duration,
        sample=study.SAMPLE * EVERY, dampings={})
    # the converged rod's statics, as the study stored them (to check the MuJoCo chain)
    limit = json.loads(study.RESULTS.read_text())["variants"]["paper"]["rod_limit"]
    out["statics"] = dict(source="docs/cosserat_results.json, variants.paper.rod_limit",
                          tip_y=limit["tip_y"], tip_z=limit["tip_z"], f_bend=limit["f_bend"][:2])
    for name, c in study.TRANSIENT_DAMPING.items():
        tips = {}
        for n in elements:
            dt = study._time_step(study.rod_stable_step(n, EI))
            sim, rod = study.rod_simulation(n, EI, dt, c,
                                            shear_modulus=study.TRANSIENT_SHEAR_MODULUS)
            t, tip, wall = study.run_rod(sim, rod, duration, dt)
            tips[n] = tip[::EVERY]
            log(f"{name} (c = {c}): rod of {n} elements, dt {dt:.3g} s, {wall:.1f} s wall")
        limit = 2.0 * tips[elements[1]] - tips[elements[0]]
        out["dampings"][name] = dict(damping_section=c, t=[round(float(x), 6) for x in t[::EVERY]],
                                     tip=[[float(f"{v:.9g}") for v in p] for p in limit])
    with open(path, "w", encoding="utf-8") as f:
        json.dump(out, f, indent=1)
        f.write("\n")
    return out


if __name__ == "__main__":
    t0 = time.perf_counter()
    make(sys.argv[1] if len(sys.argv) > 1 else "rod_reference.json")
    print(f"{time.perf_counter() - t0:.0f} s")

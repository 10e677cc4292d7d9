"""Studies behind the docs (installed as ``ccdyn_studies``; not part of the runtime): the
Cosserat-rod comparison (cosserat.py, needs the ``cosserat`` extra), the rotating-slice
study (disk_effect.py) and the docs figures (figures.py)."""

"""Studies behind the docs (installed as ``ccdyn_studies``; not part of the runtime): the
Cosserat-rod comparison (cosserat.py, needs the ``cosserat`` extra), the rotating-slice
study (disk_effect.py), the validation against SoRoSim's rods and a real tendon-driven robot
(validation.py, its data read from ../shared/ref at run time) and the docs figures
(figures.py)."""

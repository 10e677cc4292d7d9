"""The parameter layout every backend shares: one flat vector ``p`` per robot (as in ccdyn.h).

    p[0:3]    gravity acceleration vector g, world coordinates (m/s^2)
    p[3:12]   base rotation R_base, row-major (world <- base frame of segment 1)
    p[12:15]  base position p_base (m)
    p[15]     mass model: 0 consistent (dm = M dx), 1 paper's Eq. 5 (dm = M/L dx)
    p[16]     coordinate chart: 0 paper (theta, r, phi), 1 bending (tx, ty, L)
    p[17]     damping model: 0 paper (Eq. 30), 1 isotropic
    p[18]     slice inertia model: 0 none (A5), 1 disk (rotating slices, thin disks of radius R)
    p[19 + 7 i + k], k = 0..6: segment i's radius, rest_length, youngs_modulus,
              bending_stiffness, mass, damping, axial_damping (SEGMENT_PARAMS = 7, the
              generated kernels' SEGMENT_PARAMETER_NAMES)
    p[19 + 7 N + k], k = 0..3: tip payload mass m_p (0: none) and offset o (tip frame, m)

``ext`` (per state, 15 doubles, world frame): the base frame's angular velocity, angular
acceleration and base-point acceleration (a moving base), then a wrench (force, moment) on
the robot at the tip point. The model's conventions are in docs/model.md.
"""
from ccdyn_kernels import kernels as _kernels

GLOBAL_PARAMS = 19
SEGMENT_PARAMS = len(_kernels.SEGMENT_PARAMETER_NAMES)
TIP_PARAMS = 4        # after the segments: payload mass m_p and offset o (tip frame)
EXT_SIZE = 15         # per state: base motion (9), tip wrench (6), world frame
P_GRAVITY = slice(0, 3)
P_BASE_ROTATION = slice(3, 12)
P_BASE_POSITION = slice(12, 15)
P_MASS_MODEL, P_CHART, P_DAMPING_MODEL, P_SLICE_INERTIA = 15, 16, 17, 18

#: the model flags: name -> value in p
MASS_MODELS = {"consistent": 0.0, "paper": 1.0}
COORDINATES = {"paper": 0.0, "bending": 1.0}
DAMPING_MODELS = {"paper": 0.0, "isotropic": 1.0}
SLICE_INERTIA = {"none": 0.0, "disk": 1.0}

#: forward-dynamics methods: "direct" (H from Q_vv, Cholesky; the C library takes "aba" for
#: longer chains), "paper" (Eqs. 39-41), "aba" (articulated bodies, O(N), no H), "cholesky"
#: (H from Q_vv, Cholesky, at every N)
FD_METHODS = {"direct": 0, "paper": 1, "aba": 2, "cholesky": 3}


def param_size(n_segments):
    """Length of p for a robot of n_segments arcs."""
    return GLOBAL_PARAMS + SEGMENT_PARAMS * n_segments + TIP_PARAMS

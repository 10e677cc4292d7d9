"""SymPy symbols of the model. Names say what they are; the paper's symbols are in comments.

Everything a per-segment kernel sees is expressed in the *base frame of that segment*
(frame i: columns x_i, y_i, z_i of R_i), so the kernels never see R_i itself.
"""
import sympy as sp

# integral variable x in [0, 1] along the segment (paper: x)
x = sp.Symbol("x", real=True)

# generalized coordinates of one segment (docs/model.md, Generalized coordinates and charts:
# theta_i, r_i, phi_i)
bending_angle = theta = sp.Symbol("theta", positive=True)      # theta_i
curvature_radius = r = sp.Symbol("r", positive=True)           # r_i
plane_angle = phi = sp.Symbol("phi", real=True)                # phi_i
q = sp.Matrix([theta, r, phi])

# their rates and accelerations
dtheta, dr, dphi = sp.symbols("thetadot rdot phidot", real=True)
ddtheta, ddr, ddphi = sp.symbols("thetaddot rddot phiddot", real=True)
qd = sp.Matrix([dtheta, dr, dphi])
qdd = sp.Matrix([ddtheta, ddr, ddphi])

# motion of the segment's base frame, components in the base frame
base_angular_velocity = omega = sp.Matrix(sp.symbols("omega_x omega_y omega_z", real=True))
base_angular_acceleration = alpha = sp.Matrix(sp.symbols("alpha_x alpha_y alpha_z", real=True))
# linear acceleration of the base point p_i (gravity enters as -g here, as in RNEA)
base_acceleration = accel = sp.Matrix(sp.symbols("a_x a_y a_z", real=True))
base_velocity = velocity = sp.Matrix(sp.symbols("v_x v_y v_z", real=True))
gravity_local = gvec = sp.Matrix(sp.symbols("g_x g_y g_z", real=True))

# slice mass per unit x: M (consistent model) or M / (theta r) (paper's Eq. 5)
slice_mass = m = sp.Symbol("m", positive=True)

# segment parameters (Table 1)
radius = sp.Symbol("R", positive=True)             # R: actuator circle / cross-section radius
rest_length = sp.Symbol("L_0", positive=True)      # L_{i,0}
youngs_modulus = sp.Symbol("E", positive=True)     # E
bending_stiffness = sp.Symbol("K", positive=True)  # K
mass = sp.Symbol("M", positive=True)               # M_i
damping = sp.Symbol("c_dmp", nonnegative=True)     # c_{i,dmp}
# not in the paper: Kelvin-Voigt damping of the axial strain, c_a = eta A (N s), the axial force
# per unit strain rate (docs/model.md, Damping models: axial damping). Appended last, so that the
# indices of the paper's parameters stay what they were.
axial_damping = sp.Symbol("c_ax", nonnegative=True)  # c_{i,a}
segment_parameters = [radius, rest_length, youngs_modulus, bending_stiffness, mass, damping,
                      axial_damping]
SEGMENT_PARAMETER_NAMES = ["radius", "rest_length", "youngs_modulus",
                           "bending_stiffness", "mass", "damping", "axial_damping"]
# parameters added to the model after the paper's, each defaulting to 0, in whose terms every
# kernel is linear: codegen prints their terms as a separate sum, so that with them 0 the
# kernels compute bit for bit what they computed before (derive/codegen.py, print_kernel)
ADDED_PARAMETERS = (axial_damping,)

# which scalar becomes which when differentiated in time (d/dt of the base-frame components)
TIME_RATES = {theta: dtheta, r: dr, phi: dphi,
              dtheta: ddtheta, dr: ddr, dphi: ddphi,
              **{omega[k]: alpha[k] for k in range(3)}}

# ---- bending-vector chart (docs/model.md, Generalized coordinates and charts) -----------------
# u_i = (tx_i, ty_i, L_i) = (theta cos phi, theta sin phi, theta r)
bend_x = tx = sp.Symbol("t_x", real=True)                       # tx_i
bend_y = ty = sp.Symbol("t_y", real=True)                       # ty_i
arc_length = L = sp.Symbol("L", positive=True)                 # L_i = theta_i r_i
u = sp.Matrix([tx, ty, L])
dtx, dty, dL = sp.symbols("tdot_x tdot_y Ldot", real=True)
ddtx, ddty, ddL = sp.symbols("tddot_x tddot_y Lddot", real=True)
ud = sp.Matrix([dtx, dty, dL])
udd = sp.Matrix([ddtx, ddty, ddL])
# the argument of the entire basis functions: sigma = theta^2 = tx^2 + ty^2
bend_angle_squared = sigma = sp.Symbol("sigma", nonnegative=True)

BENDING_TIME_RATES = {tx: dtx, ty: dty, L: dL, dtx: ddtx, dty: ddty, dL: ddL,
                      **{omega[k]: alpha[k] for k in range(3)}}

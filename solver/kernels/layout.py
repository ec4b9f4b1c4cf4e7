"""The layout of the arrays the time stepper takes: named rows and slots.

The caller (:class:`solver.simulate.Problem`) allocates every array once and
the kernel writes into them; these names are the only way either side
indexes them.
"""

from collections import namedtuple

# The state u[NVAR, n + 4]: n cells along the bed and two ghost cells at each end.
DEPTH = 0        # h, flow depth normal to the bed (m)
MOMENTUM = 1     # q = h v, depth-averaged momentum per unit width (m2/s)
TRACER = 2       # lam h, the pore-pressure tracer of the material frame (m)
NVAR = 3

# The bed bed[NBED, n + 4], with ghost cells.
B_X = 0          # cell centre along the bed (m)
B_SIN = 1        # sine of the bed slope (-)
B_COS = 2        # cosine of the bed slope (-)
B_KAPPA = 3      # bed curvature -d(theta)/dx (1/m); 0 where curvature is off
NBED = 4

#: the scene's numbers the kernel needs, unpacked once (a numba named tuple)
Constants = namedtuple("Constants", [
    "dx",             # cell size (m)
    "g",              # gravity (m/s2)
    "tan_phi",        # tan(phi_bed) (-)
    "k_a", "k_p",     # active and passive earth-pressure coefficients (-)
    "nu",             # viscous coefficient v_f (m + 2) mu / rho (m2/s)
    "lam_head", "lam_body", "head_fraction", "ramp_fraction",  # flow-frame profile (-)
    "h_dry",          # depth at or below which a cell is dry (m)
    "cfl",            # Courant number (-)
    "threshold",      # a gauge's arrival depth (m)
    "hyd_dt",         # hydrograph sampling interval (s)
    "early_stop",     # end the run when the flow is at rest for good (bool)
    "consolidation_rate",  # (pi^2 / 4) D, D the hydraulic diffusivity (m2/s); 0 when off
    "lam_hydrostatic",     # lam of hydrostatic pore pressure, rho_f / rho (-); 0 when off
    "gate_face",      # the face at the gate, x = 0 (ghosted index, int); 0 without a gate
    "gate_start",     # the gate's opening start (s); 0 without a gate
    "gate_duration",  # ... and its duration (s, 0: at once); 0 without a gate
])

# Work rows w[NWORK, n + 4].
W_V = 0      # velocity (m/s)
W_LAM = 1    # pore-pressure ratio (-)
W_BETA = 2   # pressure coefficient g cos(th) K (m/s2)
W_K = 3      # earth-pressure coefficient (-)
W_FH = 4     # mass flux at face i (between cells i-1 and i) (m2/s)
W_FADV = 5   # advective momentum flux (m3/s2)
W_PW = 6     # pressure weight (m2)
W_FM = 7     # tracer flux lam * h v (m2/s)
W_C = 8      # signal speed of cell i, |v| + 2 sqrt(beta h) (m/s), for the speed cap
W_H1 = 9     # stage states: depth, momentum, tracer of stage 2 ...
W_Q1 = 10
W_M1 = 11
W_H2 = 12    # ... and of stage 1, the spare state a one-stage step swaps with
W_Q2 = 13
W_M2 = 14
W_DLAM = 15  # the neighbour-weighted lam differences of cell i, (lam_x) 2 dx (-)
W_EPA = 16   # the earth-pressure ramp's stress per unit strain rate, d(sigma)/d(-v_x) (m4/s)
W_TA = 17    # the implicit ramp step's tridiagonal system: sub-diagonal,
W_TB = 18    # diagonal,
W_TC = 19    # super-diagonal,
W_TR = 20    # right-hand side, then solution
W_VCAP = 21  # the speed cap of cell i over the stage (m/s)
W_HW = 22    # depth (m) and velocity (m/s) at the west face of cell i,
W_VW = 23
W_HE = 24    # ... and at its east face (reconstructed, predicted by the Hancock step)
W_VE = 25
W_S = 26     # the largest wave speed at face i (m/s)
W_CS = 27    # the cell speed |v| + sqrt(beta h) of cell i (m/s), for the Hancock step's dt
W_GATE = 28  # the gate's momentum-flux correction of cell i (m3/s2); 0 but at the two gate cells
NWORK = 29

# Gauge rows gst[NGAUGE, n_gauges].
G_ARRIVAL = 0    # arrival time (s), NaN until the depth first exceeds the threshold
G_PEAK = 1       # largest depth so far (m)
G_PREV = 2       # depth at the last step (m)
G_NEW = 3        # depth at this step (m)
NGAUGE = 4

# Slots of the integer and float status arrays st_i[NI], st_f[NF].
I_STEPS = 0      # steps taken in this call
I_STATUS = 1     # ST_* below
I_LO = 2         # first wet cell (ghosted index)
I_HI = 3         # last wet cell
I_HYD = 4        # next hydrograph sample
I_FAIL = 5       # cell where the run failed (ghosted index)
I_CELLS = 6      # cells actually updated, summed over steps
I_SNAP = 7       # next snapshot
NI = 8
F_T = 0          # time (s)
F_OUT = 1        # mass out of the downslope end (m2)
F_DT = 2         # last time step (s)
F_CLIP = 3       # depth clipped from round-off negatives (m2)
NF = 4

# Run status (st_i[I_STATUS]).
ST_TIME = 0      # reached t_stop
ST_STEPS = 1     # reached max_steps
ST_STOPPED = 2   # every cell at rest and held by friction: a fixed point
ST_FAILED = 3    # a non-finite or negative value
ST_EMPTY = 4     # all material has left the domain

# What a stage reports (update).
STAGE_OK = 0
STAGE_NEGATIVE = 1   # a depth below -NEG_TOL * max h: the step was too long
STAGE_NONFINITE = 2  # a non-finite depth or momentum

EXTENT_FRACTION = 1.0e-3  # the flow's extent: this fraction of the mass lies beyond each end

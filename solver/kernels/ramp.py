"""The earth-pressure ramp's stress response, taken implicitly.

Inside the ramp of :func:`solver.kernels.physics.earth_k` the longitudinal
stress grows with the compression rate: a stiff diffusion of the velocity
that an explicit stage cannot take at the Courant step.  These two pieces
take it by linearised backward Euler, one tridiagonal solve per run of
coupled cells; :mod:`solver.kernels.stepper` calls them where a scene has
earth pressure, in the pass that also applies friction.
"""

from numba import njit

from solver.kernels import grid
from solver.kernels.layout import W_EPA, W_TA, W_TB, W_TC, W_TR, W_V
from solver.kernels.physics import JIT


@njit(**JIT)
def run_end(hn, w, i, b, h_dry):
    """The last cell of the run of coupled cells that starts at cell i (i itself if none).

    Inside the ramp (k_a < k < k_p, solver.kernels.physics.earth_k) the
    longitudinal stress depends on the strain rate, d(sigma)/d(-v_x) = A =
    g cos(th) (1 - lam) h^2 (k_p - k_a) / (2 EP_RATE): a diffusion of v with
    coefficient A / h, 10-30 m2/s in the flume's deep part, 6-9 times beyond
    what the explicit stage can take at the Courant step at 600 cells, and
    more as dx falls (taken explicitly, the outputs depended on the time
    step, and the two second-order schemes converged to different values).
    The stage took the stress at k(v_x^n); :func:`ramp_run` adds the change
    of k over the stage by backward Euler, linearised.  Only faces with both
    cells in the ramp's window (A > 0, row W_EPA) and wet couple anything, so
    the system falls apart into runs of coupled cells, each solved on its
    own; every other cell keeps its explicit momentum untouched (most cells,
    most steps).  The stepper walks the cells a..b once, asking at each cell
    that no run holds where the next run ends.
    """
    epa = w[W_EPA]
    if i >= b or not (epa[i] > 0.0 and epa[i + 1] > 0.0 and hn[i] > h_dry and hn[i + 1] > h_dry):
        return i
    e = i + 1
    while e < b and epa[e + 1] > 0.0 and hn[e + 1] > h_dry:
        e += 1
    return e


@njit(**JIT)
def ramp_run(hn, qn, w, s, e, r2):
    """The earth-pressure ramp's stress, taken implicitly over a stage, on one run s..e.

    By backward Euler, linearised (run_end says why):

        hn u - dt / dx^2 [A_+ (u_+ - u) - A_- (u - u_-)] = hn u*,

    r2 = dt / dx^2, u = v^new - v^n, u* = qn / hn - v^n (qn the stage's
    momentum before friction and drag, v^n the stage's starting velocity,
    which the stepper's cell coefficients leave in row W_V of w), A at a face
    the smaller of its two cells' (a film beside a deep cell is not slaved to
    it).  A is weighted by physics.ramp_window, continuous in the strain
    rate and 0 at rest.

    The matrix is diag(hn) plus a graph Laplacian: each u is a convex
    combination of the u*, so the step is stable at any dt and adds no
    extremum; the face terms cancel in pairs, so momentum is conserved.  A
    cell at or below h_dry is not coupled.  Every face inside the run couples
    its two cells; the faces at its ends couple nothing.  Thomas algorithm
    (the matrix is diagonally dominant: no pivoting); overwrites qn[s..e].
    The linearisation and the window add an error of order dt (backward
    Euler) where the ramp is active.
    """
    epa = w[W_EPA]
    v = w[W_V]
    ta = w[W_TA]
    tb = w[W_TB]
    tc = w[W_TC]
    tr = w[W_TR]
    # v^n is the stage's velocity q / h (0 where dry: physics.desingularise),
    # which the stepper's cell coefficients left in W_V.  The matrix is set up
    # and eliminated in one sweep (row i needs only row i - 1).
    for i in range(s, e + 1):
        grid.assume(i >= 2)  # s >= 2, a real cell (see grid.assume)
        hi_ = hn[i]
        tr[i] = qn[i] - hi_ * v[i]
        af = r2 * min(epa[i], epa[i + 1]) if i < e else 0.0
        tc[i] = -af
        tb[i] = hi_ + af
        if i > s:
            ta[i] = tc[i - 1]
            tb[i] -= tc[i - 1]
            f = ta[i] / tb[i - 1]
            tb[i] -= f * tc[i - 1]
            tr[i] -= f * tr[i - 1]
        else:
            ta[i] = 0.0
    tr[e] /= tb[e]
    for i in range(e - 1, s - 1, -1):
        grid.assume(i >= 2)
        tr[i] = (tr[i] - tc[i] * tr[i + 1]) / tb[i]
    for i in range(s, e + 1):
        qn[i] = hn[i] * (v[i] + tr[i])

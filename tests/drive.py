"""Drive the compiled stepper directly from a state, without solver.simulate.run."""

import numpy as np

from solver.kernels import layout as L


def advance(p, h, q, m, t_stop, max_steps):
    """Advance (h, q, m), in place, with the stepper of Problem ``p`` to t_stop or max_steps.

    No snapshots, one gauge (cell 10, unused), the early stop off.  Returns
    (w, st_i, st_f): the work rows and the status slots after the call.
    """
    u = np.array([h, q, m], dtype=float)
    w = p.new_work()
    st_i = np.zeros(L.NI, dtype=np.int64)
    st_f = np.zeros(L.NF)
    wet = np.nonzero(u[L.DEPTH, 2:-2] > 0)[0]
    st_i[L.I_LO], st_i[L.I_HI] = wet[0] + 2, wet[-1] + 2
    st_i[L.I_HYD] = 1
    gst = np.zeros((L.NGAUGE, 1))
    gst[L.G_ARRIVAL] = np.nan
    c = p.constants._replace(early_stop=False, threshold=0.01, hyd_dt=1.0)
    p.kernel.advance(u, w, p.bed, c, float(t_stop), int(max_steps),
                     np.array([10], dtype=np.int64), np.zeros(1), gst, np.zeros((1, 1)),
                     np.zeros(0), np.zeros((L.NVAR, 0, p.n + 4)), st_i, st_f)
    h[:], q[:], m[:] = u[L.DEPTH], u[L.MOMENTUM], u[L.TRACER]
    return w, st_i, st_f

"""Two studies' Sobol indices side by side: where the indices move when a study changes.

    python benchmarks/compare_studies.py results/diffusivity-none results/diffusivity \\
        [--plot docs/figures/diffusivity_indices.png]

Reads each study's ``sobol.zarr`` (the ``analyze`` step's output) and prints, for
every output, gauge and parameter, S1 and ST with their bootstrap half-widths in
both studies and the change of ST; a parameter that only one study varies shows as
"-" in the other.  With ``--plot``, one panel per output and gauge: ST of each
parameter in both studies, with the intervals as error bars.  For example,
the study over the hydraulic diffusivity (config/examples/diffusivity.yaml)
against its baseline without drainage (config/examples/diffusivity-none.yaml).
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np
import xarray as xr


def load(path):
    """The study's sobol.zarr as a Dataset (its name: the folder's)."""
    return xr.open_zarr(os.path.join(path, "sobol.zarr"), consolidated=False).load()


def table(a, b, name_a, name_b):
    params = list(a.parameter.values) + [p for p in b.parameter.values
                                         if p not in a.parameter.values]
    lines = []
    for out in a.output.values:
        for g in a.gauge.values:
            lines.append(f"\n{out} at {g:g} m   ({name_a} | {name_b}: S1 +- conf, ST +- conf; "
                         "dST = ST_b - ST_a)")
            for p in params:
                cells = []
                st = []
                for ds in (a, b):
                    if p in ds.parameter.values:
                        sel = ds.sel(output=out, gauge=g, parameter=p)
                        cells.append(f"{float(sel.S1):6.3f} +-{float(sel.S1_conf):5.3f} "
                                     f"{float(sel.ST):6.3f} +-{float(sel.ST_conf):5.3f}")
                        st.append(float(sel.ST))
                    else:
                        cells.append(f"{'-':>29s}")
                        st.append(np.nan)
                d = st[1] - st[0]
                lines.append(f"  {p:32s} {cells[0]} | {cells[1]}   dST "
                             + ("    -" if np.isnan(d) else f"{d:+6.3f}"))
    return "\n".join(lines)


def plot(a, b, name_a, name_b, out_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    params = list(a.parameter.values) + [p for p in b.parameter.values
                                         if p not in a.parameter.values]
    outs, gauges = list(a.output.values), list(a.gauge.values)
    fig, axes = plt.subplots(len(outs), len(gauges), figsize=(4.2 * len(gauges),
                                                              3.6 * len(outs)), squeeze=False)
    x = np.arange(len(params))
    for i, out in enumerate(outs):
        for j, g in enumerate(gauges):
            ax = axes[i, j]
            for k, (ds, name, color) in enumerate(((a, name_a, "C0"), (b, name_b, "C3"))):
                st = [float(ds.sel(output=out, gauge=g, parameter=p).ST)
                      if p in ds.parameter.values else np.nan for p in params]
                ci = [float(ds.sel(output=out, gauge=g, parameter=p).ST_conf)
                      if p in ds.parameter.values else np.nan for p in params]
                ax.bar(x + (k - 0.5) * 0.38, st, 0.38, yerr=ci, color=color, capsize=2,
                       label=name)
            ax.set_xticks(x)
            ax.set_xticklabels([p.split(".")[-1] for p in params], rotation=40, ha="right",
                               fontsize=7)
            ax.set_ylim(0, 1.05)
            ax.set_title(f"{out} at {g:g} m", fontsize=9)
            ax.set_ylabel("total index ST (-)")
            ax.grid(True, axis="y", lw=0.3)
            if i == 0 and j == 0:
                ax.legend(fontsize=7)
    fig.suptitle(f"total Sobol indices: {name_a} and {name_b} (95% bootstrap intervals)",
                 fontsize=10)
    fig.tight_layout()
    os.makedirs(os.path.dirname(out_path) or ".", exist_ok=True)
    fig.savefig(out_path, dpi=110)
    print(f"wrote {out_path}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("study_a", help="a study's results folder, e.g. results/diffusivity-none")
    ap.add_argument("study_b", help="another study's results folder")
    ap.add_argument("--plot", default=None, help="write the figure here (PNG)")
    a = ap.parse_args(argv)
    na, nb = (os.path.basename(os.path.normpath(p)) for p in (a.study_a, a.study_b))
    da, db = load(a.study_a), load(a.study_b)
    if list(da.output.values) != list(db.output.values) or \
            list(da.gauge.values) != list(db.gauge.values):
        raise SystemExit("the two studies have different outputs or gauges: nothing to compare")
    print(table(da, db, na, nb))
    if a.plot:
        plot(da, db, na, nb, a.plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())

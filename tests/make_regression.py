"""Regenerate tests/data/regression_*.npz after a deliberate change of the numerics.

    python tests/make_regression.py
"""

from pathlib import Path

import numpy as np
from test_dataset import REGRESSION_SCENES

from solver.scene import load_scene
from solver.simulate import run

if __name__ == "__main__":
    out = Path(__file__).parent / "data"
    out.mkdir(exist_ok=True)
    for name, ov in REGRESSION_SCENES.items():
        r = run(load_scene(name, ov), progress=lambda m: None)
        np.savez_compressed(out / f"regression_{name}.npz", depth=r.depth, peak=r.peak,
                            arrival=r.arrival, times=r.times)
        print(f"wrote regression_{name}.npz: {r.summary['steps']} steps")

"""Render, cache and import one time-stepping kernel per (effects, scheme).

This is the one place where effects and schemes are chosen by name: the
template's ``# @if`` blocks of effects that are off are cut out of the source
before numba sees it, so they are not compiled in.  Rendered modules are
written once to the kernel cache (``$DEBRISFLOW_CACHE_DIR``, default
``~/.cache/debrisflow/kernels``) under a name that hashes the template, the
physics plug-ins and the choice, and numba caches their machine code beside
them, so a fresh process loads a compiled kernel in well under a second.
"""

from __future__ import annotations

import hashlib
import importlib
import os
import re
import sys
import tempfile
from pathlib import Path

EFFECTS = ("bed_friction", "pore_pressure", "earth_pressure", "viscous", "curvature")

#: scheme name -> (second order in space?, limiter plug-in, time integrator)
SCHEMES = {
    # piecewise constant; face velocities moved half a step by gravity and
    # friction (a Hancock step with zero slopes), so the mass flux sees the
    # mid-step momentum: forward Euler's lagging flux gained energy on slopes
    "hll1": (False, "zero", "hancock"),
    "hll2": (True, "minmod", "hancock"),         # MUSCL-Hancock, one stage (the default)
    "hll2-rk2": (True, "minmod", "rk2"),         # MUSCL with SSP-RK2, two stages
}
DEFAULT_SCHEME = "hll2"

_HERE = Path(__file__).resolve().parent
_MARK = re.compile(r"^\s*# @(if|elif|else|end)\b\s*(.*)$")
_loaded: dict = {}


def cache_dir() -> Path:
    """The folder that holds rendered kernels and numba's cache of them."""
    root = os.environ.get("DEBRISFLOW_CACHE_DIR")
    base = Path(root) if root else Path.home() / ".cache" / "debrisflow"
    return base / "kernels"


def render(effects, scheme: str, frame: str = "flow") -> str:
    """Return the kernel source for ``effects`` (an iterable of names) and ``scheme``.

    ``frame`` is the pore-pressure frame, ``"flow"`` or ``"material"``.
    """
    effects = frozenset(effects)
    unknown = effects.difference(EFFECTS)
    if unknown:
        raise ValueError(f"unknown effects {sorted(unknown)}; allowed: {list(EFFECTS)}")
    order2, limiter, stepper = SCHEMES[scheme]
    names = {e: (e in effects) for e in EFFECTS}
    pore = names["pore_pressure"]
    names.update(order2=order2, rk2=stepper == "rk2", hancock=stepper == "hancock",
                 frame_material=pore and frame == "material",
                 frame_flow=pore and frame != "material")
    out = []
    stack = []  # per open @if: [a branch was taken, the enclosing block is kept]
    keep = True
    src = (_HERE / "template.py").read_text()
    for line in src.splitlines():
        m = _MARK.match(line)
        if m:
            kind, expr = m.groups()
            if kind == "if":
                cond = bool(eval(expr, {"__builtins__": {}}, names))  # names are ours
                stack.append([cond, keep])
                keep = keep and cond
            elif kind == "elif":
                taken, parent = stack[-1]
                cond = not taken and bool(eval(expr, {"__builtins__": {}}, names))
                stack[-1][0] = taken or cond
                keep = parent and cond
            elif kind == "else":
                taken, parent = stack[-1]
                keep = parent and not taken
            else:
                _, keep = stack.pop()
            continue
        if keep:
            out.append(line)
    if stack:
        raise RuntimeError("unbalanced @if in template.py")
    body = "\n".join(out).replace("LIMITER(", f"{limiter}(")
    head = (f"# Rendered from solver/kernels/template.py: scheme {scheme}, "
            f"effects {sorted(effects)}, frame {frame}. Do not edit.\n")
    return head + body + "\n"


def _digest(source: str) -> str:
    h = hashlib.sha256(source.encode())
    h.update((_HERE / "physics.py").read_bytes())
    return h.hexdigest()[:16]


def build_kernel(effects, scheme: str, frame: str = "flow"):
    """Import (rendering if needed) the kernel module for this choice.

    Returns the module; its ``advance`` is the compiled time stepper.
    """
    key = (frozenset(effects), scheme, frame if "pore_pressure" in effects else "flow")
    if key in _loaded:
        return _loaded[key]
    source = render(*key)
    name = f"debrisflow_kernel_{_digest(source)}"
    folder = cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.py"
    if not path.exists() or path.read_text() != source:
        # Atomic: several dask workers may render the same kernel at once.
        fd, tmp = tempfile.mkstemp(dir=folder, suffix=".tmp")
        with os.fdopen(fd, "w") as fh:
            fh.write(source)
        os.replace(tmp, path)
    if str(folder) not in sys.path:
        sys.path.append(str(folder))
    module = importlib.import_module(name)
    _loaded[key] = module
    return module

"""Scenes: load, override, validate, and derive the grid, bed and release.

A scene is a YAML file (keys in :mod:`solver.schema`, INTERFACE.md).  Loading
validates it once; a :class:`Scene` then holds the checked values and
everything derived from them: the grid along the bed, the bed slope and
curvature at every cell, the initial depth, and the effects the run will
compute (:mod:`solver.effects`).  Nothing is computed before validation ends.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from solver import effects as fx
from solver.errors import InputError
from solver.schema import check_friction_angles, validate

SCENES_DIR = Path(__file__).resolve().parent.parent / "config" / "scenes"


def scenes_dir() -> Path:
    """The folder of named scenes (``config/scenes`` of the project)."""
    return SCENES_DIR


def list_scenes():
    """[(name, description)] for the scenes in :func:`scenes_dir`."""
    out = []
    for p in sorted(scenes_dir().glob("*.yaml")):
        try:
            d = yaml.safe_load(p.read_text()) or {}
        except yaml.YAMLError:
            d = {}
        out.append((p.stem, d.get("description", "") if isinstance(d, dict) else ""))
    return out


def resolve_scene_path(scene: str) -> Path:
    p = Path(scene)
    if p.suffix in (".yaml", ".yml") or p.exists():
        if not p.exists():
            raise InputError("SCENE", scene, "an existing YAML file or a scene name from "
                             f"`debrisflow scenes` ({', '.join(n for n, _ in list_scenes())})",
                             "no such file")
        return p
    cand = scenes_dir() / f"{scene}.yaml"
    if not cand.exists():
        raise InputError("SCENE", scene, "a YAML file or one of: "
                         + ", ".join(n for n, _ in list_scenes()), "no such scene")
    return cand


def parse_yaml(text: str, what: str):
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise InputError(what, f"<YAML{where}>", "valid YAML",
                         str(getattr(e, "problem", e))) from None


def apply_overrides(data: dict, overrides) -> dict:
    """Apply ``KEY=VALUE`` strings (dotted keys, YAML values) to a scene dict."""
    data = copy.deepcopy(data)
    for item in overrides or ():
        if isinstance(item, str):
            if "=" not in item:
                raise InputError("--set", item, "KEY=VALUE with a dotted scene key")
            key, text = item.split("=", 1)
            value = parse_yaml(text, f"--set {key}")
        else:
            key, value = item
        set_dotted(data, key.strip(), value)
    return data


def set_dotted(data: dict, key: str, value):
    parts = key.split(".")
    if not key or any(not p for p in parts):
        raise InputError("--set", key, "a dotted scene key such as material.phi_bed_deg")
    node = data
    for p in parts[:-1]:
        nxt = node.get(p)
        if nxt is None:
            nxt = node[p] = {}
        if not isinstance(nxt, dict):
            raise InputError(key, value, f"a key inside a mapping; '{p}' is not one")
        node = nxt
    node[parts[-1]] = value


def load_scene(scene, overrides=()) -> "Scene":
    """Load a scene by file path or name (or from a dict), apply overrides, validate.

    Parameters
    ----------
    scene : str, Path or dict
        A YAML file, the name of a file in ``config/scenes`` or a parsed scene.
    overrides : iterable of str or (key, value)
        ``"material.phi_bed_deg=30"`` style overrides.
    """
    if isinstance(scene, dict):
        data, default_name = copy.deepcopy(scene), scene.get("name", "scene")
    else:
        path = resolve_scene_path(str(scene))
        try:
            text = path.read_text()
        except OSError as e:
            raise InputError("SCENE", str(scene), "a readable YAML file", str(e)) from None
        data = parse_yaml(text, f"SCENE {path}")
        default_name = path.stem
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise InputError("SCENE", str(scene), "a YAML mapping of scene keys")
    data = apply_overrides(data, overrides)
    checked = validate(data)
    if checked.get("name") is None:
        checked["name"] = default_name
    return Scene(checked)


def bed_profile(slope_deg, segments):
    """Piecewise description of the bed downslope of the gate.

    Returns a list of (x_start, x_end, theta_start, theta_end) in m and rad;
    straight segments have theta_start == theta_end, bends vary linearly.
    """
    out = []
    x = 0.0
    th = math.radians(slope_deg)
    for seg in segments:
        th1 = math.radians(seg["slope_deg"])
        if seg["length"] is not None:
            L = seg["length"]
            out.append((x, x + L, th1, th1))
        else:
            L = seg["bend_radius"] * abs(th1 - th)
            if L > 0:
                out.append((x, x + L, th, th1))
        x += L
        th = th1
    return out


@dataclass
class Grid:
    """The finite-volume grid and bed along it (real cells only)."""

    x: np.ndarray       # cell centres (m)
    dx: float           # cell size (m)
    theta: np.ndarray   # bed slope (rad)
    kappa: np.ndarray   # bed curvature -dtheta/dx (1/m), > 0 where concave
    x_min: float
    x_max: float


@dataclass
class Scene:
    """A validated scene and what follows from it."""

    data: dict
    effects: tuple = field(init=False)
    reasons: dict = field(init=False)
    term_scales: dict = field(init=False)

    def __post_init__(self):
        d = self.data
        self.release_length, self.release_height = release_size(d["release"])
        self.effects, self.reasons, self.term_scales = fx.choose(d, self)
        check_friction_angles(d["material"], "earth_pressure" in self.effects)
        x0, x1 = -self.release_length, self.bed_end
        for i, gx in enumerate(d["gauges"]):
            if not (x0 <= gx <= x1):
                raise InputError(f"gauges[{i}]", gx, f"a position in [{x0:g}, {x1:g}] m "
                                 "(the bed, from the back of the release to its end)")

    @property
    def name(self) -> str:
        return self.data["name"]

    @property
    def bed_end(self) -> float:
        b = self.data["bed"]
        prof = bed_profile(b["slope_deg"], b["segments"])
        return prof[-1][1] if prof else b["length"]

    @property
    def has_bend(self) -> bool:
        b = self.data["bed"]
        return any(t0 != t1 for _, _, t0, t1 in bed_profile(b["slope_deg"], b["segments"]))

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.data, sort_keys=False)

    def grid(self) -> Grid:
        d = self.data
        n = d["numerics"]["cells"]
        x_min, x_max = -self.release_length, self.bed_end
        dx = (x_max - x_min) / n
        x = x_min + dx * (np.arange(n) + 0.5)
        th0 = math.radians(d["bed"]["slope_deg"])
        theta = np.full(n, th0)
        kappa = np.zeros(n)
        for xs, xe, ts, te in bed_profile(d["bed"]["slope_deg"], d["bed"]["segments"]):
            sel = (x >= xs) & (x < xe)
            if ts == te:
                theta[sel] = ts
            else:
                theta[sel] = ts + (te - ts) * (x[sel] - xs) / (xe - xs)
                kappa[sel] = -(te - ts) / (xe - xs)
        theta[x >= x_max] = theta[x < x_max][-1] if np.any(x < x_max) else th0
        return Grid(x=x, dx=dx, theta=theta, kappa=kappa, x_min=x_min, x_max=x_max)

    def initial_depth(self, grid: Grid) -> np.ndarray:
        """Cell averages of the release shape (exact integrals of the shape)."""
        r = self.data["release"]
        L, H = self.release_length, self.release_height
        xl = grid.x - 0.5 * grid.dx
        xr = grid.x + 0.5 * grid.dx
        shape = r["shape"]

        def prim(xx):
            s = np.clip(xx, -L, 0.0) + L  # 0 at the back, L at the gate
            if shape == "rectangle":
                return H * s
            if shape == "wedge":
                return H * s * s / (2.0 * L)
            u = 2.0 * s / L - 1.0  # parabola, -1 .. 1
            return 0.5 * L * H * (u - u ** 3 / 3.0 + 2.0 / 3.0)

        return (prim(xr) - prim(xl)) / grid.dx


def release_size(release: dict):
    """(length L, height H) in m of the release from its volume, width and eps = H / L."""
    area = release["volume"] / release["width"]
    eps = release["aspect_ratio"]
    factor = {"rectangle": 1.0, "wedge": 0.5, "parabola": 2.0 / 3.0}[release["shape"]]
    L = math.sqrt(area / (factor * eps))
    return L, eps * L

"""Scenes: load, override, validate, and derive the grid, bed and release.

A scene is a YAML file (keys in :mod:`solver.schema`, docs/interface.md).  Loading
validates it once; a :class:`Scene` then holds the checked values and
everything derived from them: the grid along the bed, the bed slope and
curvature at every cell, the initial depth, and the effects the run will
compute (:mod:`solver.effects`).  Nothing is computed before validation ends.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
import yaml

from solver import effects as fx
from solver.errors import InputError
from solver.memory import check_memory
from solver.schema import MAX_DOMAIN_LENGTH, MAX_RELEASE_HEIGHT, SceneSpec, typed, validate

#: the named scenes: package data (``solver/data/scenes``, which ``config/scenes`` of a
#: checkout links to), so a plain install finds them from any folder
SCENES_DIR = Path(str(resources.files("solver") / "data" / "scenes"))


#: the largest scene file read (bytes): a scene is a few hundred bytes; reading
#: stops here, so ``debrisflow run /dev/zero`` or a stray binary fails at once
MAX_SCENE_BYTES = 1 << 20
#: the largest YAML document, counted as the nodes it would have with every
#: alias copied out (a scene has about 60): limits "billion laughs" alias bombs
#: before anything is built or echoed
MAX_YAML_NODES = 100_000
#: the most alias (``*name``) uses in one document
MAX_YAML_ALIASES = 1_000
#: the deepest nesting of YAML collections (a scene nests 4 deep); deeper
#: input would exhaust the Python stack of the recursive composer
MAX_YAML_DEPTH = 50

_MERGE_TAG = "tag:yaml.org,2002:merge"


def _line(mark):
    return f"line {mark.line + 1}, column {mark.column + 1}"


class StrictLoader(yaml.SafeLoader):
    """A :class:`yaml.SafeLoader` for input from users (scenes, ``--set`` values, configs).

    On top of the safe loader it refuses, with :class:`InputError` naming the
    key (the dotted path, e.g. ``material.phi_bed_deg``):

    * a key given twice in one mapping (both lines named; ``<<`` merges may
      still be overridden, as YAML defines);
    * more than :data:`MAX_YAML_ALIASES` alias uses, nesting deeper than
      :data:`MAX_YAML_DEPTH`, a recursive alias, and a document that would
      expand to more than :data:`MAX_YAML_NODES` nodes with its aliases copied
      out; all of it checked on the composed node graph, before any Python
      object is built.

    Use :func:`load_yaml_text` or :func:`read_yaml_file` rather than this class.
    """

    _df_source = "YAML"
    _df_prefix = ""

    def __init__(self, stream, source="YAML", prefix=""):
        super().__init__(stream)
        self._df_source, self._df_prefix = source, prefix
        self._aliases = 0
        self._depth = 0
        self._paths = {}

    def _refuse(self, key, value, allowed, why):
        raise InputError(key or self._df_source, value, allowed, f"{why}, in {self._df_source}")

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            self._aliases += 1
            if self._aliases > MAX_YAML_ALIASES:
                ev = self.peek_event()
                self._refuse(None, f"*{ev.anchor}", f"at most {MAX_YAML_ALIASES:,} alias uses",
                             f"too many YAML aliases at {_line(ev.start_mark)}")
        self._depth += 1
        try:
            if self._depth > MAX_YAML_DEPTH:
                ev = self.peek_event()
                self._refuse(None, "<nested collections>",
                             f"collections nested at most {MAX_YAML_DEPTH} deep",
                             f"nested too deep at {_line(ev.start_mark)}")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def get_single_node(self):
        node = super().get_single_node()
        if node is not None:
            self._check_expansion(node)
        return node

    def _check_expansion(self, root):
        """Count the nodes of the document with aliases copied out; name paths of mappings."""
        size = {}
        active = set()
        stack = [(root, self._df_prefix, False)]
        while stack:
            node, path, done = stack.pop()
            nid = id(node)
            kids = self._children(node, path)
            if done:
                active.discard(nid)
                total = 1 + sum(size[id(c)] for c, _ in kids)
                size[nid] = total
                if total > MAX_YAML_NODES:
                    self._refuse(path, f"<YAML of more than {MAX_YAML_NODES:,} nodes>",
                                 f"at most {MAX_YAML_NODES:,} YAML nodes with aliases expanded",
                                 f"the value starting at {_line(node.start_mark)} expands to "
                                 f"{total:,} nodes")
                continue
            if nid in size:
                continue
            if nid in active:
                self._refuse(path, "<recursive alias>", "a value that does not contain itself",
                             f"a recursive YAML alias at {_line(node.start_mark)}")
            active.add(nid)
            if isinstance(node, yaml.MappingNode):
                self._paths.setdefault(nid, path)
            stack.append((node, path, True))
            for c, cpath in kids:
                if id(c) in active:
                    self._refuse(cpath, "<recursive alias>", "a value that does not contain "
                                 "itself", f"a recursive YAML alias at {_line(c.start_mark)}")
                if id(c) not in size:
                    stack.append((c, cpath, False))

    @staticmethod
    def _children(node, path):
        def join(k):
            return f"{path}.{k}" if path else str(k)
        if isinstance(node, yaml.SequenceNode):
            return [(c, f"{path}[{i}]") for i, c in enumerate(node.value)]
        if isinstance(node, yaml.MappingNode):
            out = []
            for k, v in node.value:
                name = k.value if isinstance(k, yaml.ScalarNode) else "?"
                out += [(k, join(name)), (v, join(name))]
            return out
        return []

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            path = self._paths.get(id(node), self._df_prefix)
            seen = {}
            for key_node, _ in node.value:
                if key_node.tag == _MERGE_TAG or not isinstance(key_node, yaml.ScalarNode):
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.get(key)
                except TypeError:
                    continue
                full = f"{path}.{key}" if path else str(key)
                if first is not None:
                    self._refuse(full, key, "each key once in a mapping",
                                 f"duplicate key: first at {_line(first)}, again at "
                                 f"{_line(key_node.start_mark)}")
                seen[key] = key_node.start_mark
        return super().construct_mapping(node, deep=deep)


# YAML 1.1 (PyYAML) reads 1e3 as the string '1e3' (its floats need a dot); scientists write
# 1e3, and YAML 1.2 reads it as a number: so does this loader (1e3, -2.5E-4, 5e-324).
StrictLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"))


def load_yaml_text(text: str, source: str = "YAML", prefix: str = ""):
    """Parse user YAML with :class:`StrictLoader`; every failure is an :class:`InputError`.

    Parameters
    ----------
    text : str
        The YAML text (at most :data:`MAX_SCENE_BYTES` of UTF-8).
    source : str
        What the text is, for messages: ``"SCENE path/to/s.yaml"``, ``"--set material"``.
    prefix : str
        The dotted key the document sits at (``--set material={...}``: ``"material"``),
        so that duplicate keys are named in full.
    """
    if len(text) > MAX_SCENE_BYTES or len(text.encode("utf-8", "replace")) > MAX_SCENE_BYTES:
        raise InputError(source, text, f"at most {MAX_SCENE_BYTES:,} bytes of YAML", "too long")
    loader = None
    try:
        loader = StrictLoader(text, source, prefix)  # refuses unprintable characters here
        return loader.get_single_data()
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(e, "problem", None) or str(e)
        raise InputError(source, f"<YAML{where}>", "valid YAML", problem) from None
    except (ValueError, OverflowError, RecursionError) as e:  # e.g. an int of 5000 digits
        raise InputError(source, "<YAML>", "valid YAML of values a scene can hold",
                         f"{type(e).__name__}: {e}") from None
    finally:
        if loader is not None:
            loader.dispose()


def read_yaml_file(path, key: str = "SCENE"):
    """Read and parse a YAML file from a user: at most :data:`MAX_SCENE_BYTES`, strict UTF-8.

    Every failure (unreadable, too large, not UTF-8, bad YAML, duplicate key,
    alias bomb) is an :class:`InputError` naming ``key`` and the file.
    """
    p = Path(path)
    what = f"{key} {p}"
    try:
        with open(p, "rb") as f:
            raw = f.read(MAX_SCENE_BYTES + 1)
    except OSError as e:
        raise InputError(key, str(p), "a readable YAML file", e.strerror or str(e)) from None
    if len(raw) > MAX_SCENE_BYTES:
        raise InputError(key, str(p), f"a YAML file of at most {MAX_SCENE_BYTES:,} bytes "
                         f"({MAX_SCENE_BYTES >> 20} MiB)", "the file is larger")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = raw[:e.start].count(b"\n") + 1
        raise InputError(key, str(p), "a UTF-8 text file (YAML)",
                         f"byte 0x{raw[e.start]:02x} at offset {e.start} (line {line}) is not "
                         "UTF-8") from None
    return load_yaml_text(text, what)


def list_scenes():
    """[(name, description)] for the scenes in :data:`SCENES_DIR`."""
    out = []
    for p in sorted(SCENES_DIR.glob("*.yaml")):
        try:
            d = read_yaml_file(p) or {}
        except InputError:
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
    cand = SCENES_DIR / f"{scene}.yaml"
    if not cand.exists():
        raise InputError("SCENE", scene, "a YAML file or one of: "
                         + ", ".join(n for n, _ in list_scenes()), "no such scene")
    return cand


def apply_overrides(data: dict, overrides) -> dict:
    """Apply ``KEY=VALUE`` strings (dotted keys, YAML values) to a scene dict.

    A key given twice as a string (``--set a=1 --set a=2``), or with the mapping that holds
    it (``--set a.b=1 --set a={b: 2}``), is refused rather than the last one silently
    winning; a ``(key, value)`` pair after the strings overrides them (the
    accuracy study sets its own ``numerics.cells`` over the user's this way).
    """
    data = copy.deepcopy(data)
    given = {}
    for item in overrides or ():
        if isinstance(item, str):
            if "=" not in item:
                raise InputError("--set", item, "KEY=VALUE with a dotted scene key")
            key, text = item.split("=", 1)
            k = key.strip()
            # the same key twice, or a key and a mapping that holds it (release.gate.start
            # and release.gate): either way one would silently replace the other
            clash = next((g for g in given if g == k or g.startswith(k + ".")
                          or k.startswith(g + ".")), None)
            if clash is not None:
                raise InputError("--set", item, "each scene key once, and not both a key and "
                                 "the mapping that holds it",
                                 f"{k} is also set by --set {given[clash]}")
            given[k] = item
            value = load_yaml_text(text, f"--set {key.strip()}", key.strip())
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


def load_scene(scene, overrides=()) -> Scene:
    """Load a scene by file path or name (or from a dict), apply overrides, validate.

    Parameters
    ----------
    scene : str, Path or dict
        A YAML file, the name of a shipped scene (``config/scenes``) or a parsed scene.
    overrides : iterable of str or (key, value)
        ``"material.phi_bed_deg=30"`` style overrides.
    """
    if isinstance(scene, dict):
        # not copied here: apply_overrides copies it, and nothing before changes it (a
        # second deepcopy was 38 us of the 0.3-0.4 ms a study sample's scene takes)
        data, default_name = scene, scene.get("name", "scene")
    else:
        path = resolve_scene_path(str(scene))
        data = read_yaml_file(path, "SCENE")
        default_name = path.stem
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise InputError("SCENE", str(scene), "a YAML mapping of scene keys")
    data = apply_overrides(data, overrides)
    checked = validate(data)
    if checked.get("name") is None:
        checked["name"] = default_name
    return Scene(typed(checked))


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
    """A validated scene (:class:`solver.schema.SceneSpec`, frozen) and what follows from it.

    The sections are attributes (``scene.material.phi_bed_deg``); ``effects``,
    ``reasons`` and ``term_scales`` are what :mod:`solver.effects` chose.
    """

    spec: SceneSpec
    effects: tuple = field(init=False)
    reasons: dict = field(init=False)
    term_scales: dict = field(init=False)

    def __post_init__(self):
        s = self.spec
        self.release_length, self.release_height = s.release.size()
        self._check_extent()
        self.effects, self.reasons, self.term_scales = fx.choose(self)
        if "earth_pressure" in self.effects:
            fx.check_friction_angles(s.material.phi_bed_deg, s.material.phi_int_deg)
        x0, x1 = -self.release_length, self.bed_end
        for i, gx in enumerate(s.gauges):
            if not (x0 <= gx <= x1):
                raise InputError(f"gauges[{i}]", gx, f"a position in [{x0:g}, {x1:g}] m "
                                 "(the bed, from the back of the release to its end)")

    def _check_extent(self):
        """The release and the bed a 1-D grid can hold; what the run's arrays need.

        Each key has its own range (:mod:`solver.schema`); this checks what
        follows from several: the release's length and height (from volume,
        width and aspect ratio), the bed's total length (segments and bends),
        that the release is deeper than ``numerics.h_dry`` on the grid (else
        there is nothing to simulate), and the memory the run will allocate
        (:func:`solver.memory.check_memory`).
        """
        r = self.release
        L, H = self.release_length, self.release_height
        combo = (f"release.volume = {r.volume:g} m3, release.width = {r.width:g} m and "
                 f"release.aspect_ratio = {r.aspect_ratio:g} make a {r.shape} "
                 f"{L:.3g} m long and {H:.3g} m high")
        if not L <= MAX_DOMAIN_LENGTH:
            raise InputError("release.volume", r.volume, f"a release at most "
                             f"{MAX_DOMAIN_LENGTH:g} m long", combo)
        if not H <= MAX_RELEASE_HEIGHT:
            raise InputError("release.volume", r.volume, f"a release at most "
                             f"{MAX_RELEASE_HEIGHT:g} m high", combo)
        b = self.bed
        end = self.bed_end
        if not end <= MAX_DOMAIN_LENGTH:
            if b.segments:
                key, value = "bed.segments", [dataclasses.asdict(g) for g in b.segments]
            else:
                key, value = "bed.length", b.length
            raise InputError(key, value, f"a bed at most "
                             f"{MAX_DOMAIN_LENGTH:g} m long downslope of the gate",
                             f"this one is {end:.3g} m long")
        check_memory(self.spec)
        grid = self.grid()
        deepest = float(np.max(self.initial_depth(grid)))
        h_dry = self.numerics.h_dry
        if not deepest > h_dry:
            raise InputError("release.volume", r.volume,
                             f"a release deeper than numerics.h_dry = {h_dry:g} m in at least "
                             f"one of the {grid.x.size} cells",
                             f"{combo}; its deepest cell average is {deepest:.3g} m on cells of "
                             f"{grid.dx:.3g} m: raise the volume or numerics.cells")

    # the scene's sections, read by attribute
    name = property(lambda self: self.spec.name)
    bed = property(lambda self: self.spec.bed)
    material = property(lambda self: self.spec.material)
    pore_pressure = property(lambda self: self.spec.pore_pressure)
    release = property(lambda self: self.spec.release)
    gauges = property(lambda self: self.spec.gauges)
    numerics = property(lambda self: self.spec.numerics)
    output = property(lambda self: self.spec.output)

    @property
    def bed_end(self) -> float:
        return self.bed.end

    @property
    def has_bend(self) -> bool:
        return self.bed.has_bend

    def to_dict(self) -> dict:
        """The scene as plain data (what a scene file holds, defaults filled in)."""
        return self.spec.to_dict()

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.to_dict(), sort_keys=False)

    def grid(self) -> Grid:
        """The grid, laid from the gate with a cell size that the aspect ratio does not set.

        See :meth:`SceneSpec.grid_layout <solver.schema.SceneSpec.grid_layout>`: a face
        at the gate (x = 0) and at the bed's end, ``dx`` fixed by the bed, the release
        volume, width and shape and ``numerics.cells``, and as many cells behind the gate
        as the release needs, so the cells, the gate and the gauges stay where they are
        while a study moves ``release.aspect_ratio``.
        """
        n_r, n_b, dx = self.spec.grid_layout()
        x_max = self.bed_end
        if n_r is None:  # laid from the wall at the release's back
            n, x_min = n_b, -self.release_length
        else:
            n, x_min = n_r + n_b, -n_r * dx
        x = x_min + dx * (np.arange(n) + 0.5)
        th0 = math.radians(self.bed.slope_deg)
        theta = np.full(n, th0)
        kappa = np.zeros(n)
        for xs, xe, ts, te in self.bed.profile:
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
        L, H = self.release_length, self.release_height
        xl = grid.x - 0.5 * grid.dx
        xr = grid.x + 0.5 * grid.dx
        shape = self.release.shape

        def prim(xx):
            s = np.clip(xx, -L, 0.0) + L  # 0 at the back, L at the gate
            if shape == "rectangle":
                return H * s
            if shape == "wedge":
                return H * s * s / (2.0 * L)
            u = 2.0 * s / L - 1.0  # parabola, -1 .. 1
            return 0.5 * L * H * (u - u ** 3 / 3.0 + 2.0 / 3.0)

        return (prim(xr) - prim(xl)) / grid.dx

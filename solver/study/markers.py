"""The files that tell Snakemake a store is finished.

A ``directory()`` output gets Snakemake's ``.snakemake_timestamp`` file inside it, and
inside a zarr store that file is an object zarr does not know (a ``ZarrUserWarning`` at
every open).  So the study's rules do not declare the stores as outputs: each declares a
marker file beside its store -- ``study.zarr.done`` beside ``study.zarr`` -- written by
``python -m solver.study.markers STORE MARKER [STORE MARKER ...]`` once the store is, and
the next rules take the marker as input and the store's path as a param.  The stores keep
the paths of docs/interface.md; the marker is the Snakemake target (``snakemake -j2
results/<study>/study.zarr.done``, or the rule's name, ``snakemake -j2 simulate``).

The marker holds the SHA-256 of the store's root ``zarr.json`` -- its consolidated
metadata: every array's metadata and every attribute, the ``history`` with the time of
writing among them -- not nothing: Snakemake reruns a job whose input is newer than its
outputs only where the input's checksum also differs from the one it recorded, and every
empty file has the same one.

A marker whose store is gone (deleted by hand) or was written anew outside the workflow
would tell Snakemake the store is what the workflow made: :func:`drop_stale` deletes such
markers when the workflow is read, so the job runs again, as it did when the store itself
was the output.  A sample's run dataset (``samples/sample_<N>.zarr``) has no marker of its
own: its rule's output is the sample's summary, ``samples/sample_<N>.json``, written with
it.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

SUFFIX = ".done"


def marker(store) -> str:
    """The marker file of ``store`` (a path): ``<store>.done`` beside it."""
    return f"{store}{SUFFIX}"


def store_of(path) -> str:
    """The store a marker ``path`` marks (``<store>.done`` -> ``<store>``)."""
    path = str(path)
    if not path.endswith(SUFFIX):
        raise ValueError(f"{path}: not a store marker (it ends in {SUFFIX})")
    return path[: -len(SUFFIX)]


def store_digest(store) -> str | None:
    """SHA-256 of ``store``'s root ``zarr.json``; None where there is none."""
    try:
        return hashlib.sha256((Path(store) / "zarr.json").read_bytes()).hexdigest()
    except OSError:
        return None


def write(store, path) -> None:
    """Write the marker ``path`` of the finished ``store``."""
    digest = store_digest(store)
    if digest is None:
        raise SystemExit(f"markers: {store} is not a zarr store (no zarr.json): no marker "
                         "written")
    Path(path).write_text(json.dumps({"store": str(store), "zarr_json_sha256": digest})
                          + "\n")


def is_current(path, store) -> bool:
    """True if the marker ``path`` names the store as it is now."""
    try:
        recorded = json.loads(Path(path).read_text()).get("zarr_json_sha256")
    except (OSError, ValueError, AttributeError):
        return False
    return recorded is not None and recorded == store_digest(store)


def drop_stale(markers) -> list[str]:
    """Delete each ``(marker, store)`` of ``markers`` whose marker exists but does not name
    the store as it is now (gone, or rewritten); return the markers deleted."""
    out = []
    for path, store in markers:
        if Path(path).is_file() and not is_current(path, store):
            Path(path).unlink()
            out.append(str(path))
    return out


def drop_orphan_summaries(samples_dir) -> list[str]:
    """Delete each ``sample_<N>.json`` in ``samples_dir`` whose run dataset
    ``sample_<N>.zarr`` is gone; return the files deleted."""
    out = []
    for j in sorted(Path(samples_dir).glob("sample_*.json")):
        if not (j.with_suffix(".zarr") / "zarr.json").is_file():
            j.unlink()
            out.append(str(j))
    return out


def main(argv=None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if not args or len(args) % 2:
        print("usage: python -m solver.study.markers STORE MARKER [STORE MARKER ...]",
              file=sys.stderr)
        return 2
    for store, path in zip(args[0::2], args[1::2], strict=False):
        write(store, path)
    return 0


if __name__ == "__main__":
    sys.exit(main())

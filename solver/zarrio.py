"""How every zarr store of the project is written and opened.

A *finished* store -- ``run.zarr``, ``study.zarr``, ``noise.zarr``, ``sobol.zarr``, a
study sample's ``samples/sample_<N>.zarr`` -- has its metadata consolidated into its root
``zarr.json``, so ``xarray.open_zarr(path)`` and ``zarr.open_group(path)`` open it with
one read and without xarray's "Failed to open Zarr store with consolidated metadata"
warning.  A store that is still being written (the study's work store,
``.study.zarr.partial``) is never consolidated: its writers and readers say
``consolidated=False`` / ``use_consolidated=False``, so no region write can leave stale
consolidated metadata behind.  Nothing here lets xarray or zarr guess.

Importing this module sets zarr's codec pipeline to batch :data:`CHUNK_BATCH` chunks
(where the batch size is zarr's default, 1; a batch size the user configured is kept).
An array takes the setting when it is opened, so every store opened after this import
reads and writes in batches.

zarr 3 warns, when metadata is consolidated, that consolidated metadata is not yet part
of the zarr 3 specification; the project has chosen it (zarr-python and xarray read it),
so :func:`consolidate` and :func:`write_dataset` say it once here instead of at every
write.  Opening a consolidated store warns of nothing.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import xarray as xr
import zarr

#: zarr 3's warning that consolidated metadata is not in the zarr 3 specification (yet)
_NOT_IN_SPEC = "Consolidated metadata is currently not part in the Zarr format 3 specification"
#: chunks that zarr's codec pipeline reads or writes as one batch.  zarr's default, 1, pays
#: the pipeline's overhead once per chunk: 0.8 ms for each 16-sample chunk of a study
#: store, so a 6144-run study.zarr loaded in 1.9 s, and in 1.2 s with 32.  The same bytes
#: are read and written, every chunk still checked against its CRC32C.
CHUNK_BATCH = 32

if zarr.config.get("codec_pipeline.batch_size") == 1:
    zarr.config.set({"codec_pipeline.batch_size": CHUNK_BATCH})


def consolidate(path) -> None:
    """Consolidate the metadata of the finished zarr 3 store at ``path``."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=_NOT_IN_SPEC)
        zarr.consolidate_metadata(str(path), zarr_format=3)


def write_dataset(ds, path, **kw) -> None:
    """``ds.to_zarr(path, consolidated=True, **kw)``: a finished store, written once."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=_NOT_IN_SPEC)
        ds.to_zarr(str(path), consolidated=True, **kw)


def is_consolidated(path) -> bool:
    """True if the zarr 3 store at ``path`` has consolidated metadata in its root
    ``zarr.json`` (False for a store without it, or one that is not a zarr 3 store)."""
    try:
        meta = json.loads((Path(path) / "zarr.json").read_text())
    except (OSError, ValueError):
        return False
    return isinstance(meta, dict) and isinstance(meta.get("consolidated_metadata"), dict)


def open_dataset(path, consolidated=None):
    """Open the store at ``path`` lazily with xarray, saying ``consolidated=`` explicitly.

    ``consolidated=None``: as the store was written (:func:`is_consolidated`), so a finished
    store opens through its consolidated metadata, and a store written without it (an older
    one, or a work store) through its own, both without warnings.

    The variables are xarray's lazily indexed arrays, not dask arrays (``chunks=None``):
    reading one reads exactly its zarr chunks (each checked against its CRC32C by the
    codec), without building a dask graph -- 0.1 s against 1.0 s to load a 768-run
    study.zarr, and no task sent to a dask cluster that happens to be the
    default scheduler (the runner's status reads went to its workers: 2.4 s).
    ``xarray.open_zarr(path)`` by hand still gives dask arrays, as always.
    """
    if consolidated is None:
        consolidated = is_consolidated(path)
    return xr.open_zarr(str(path), consolidated=bool(consolidated), chunks=None)

"""Every file hydrocli writes or reads besides the manifest.

Its modules, lowest first: ``digests`` (canonical JSON, hashes), ``files`` (atomic writes,
plain reads, writes confined to the output folder), ``folders`` (bounded walks, reads of
regular files inside a folder only), ``hdf5`` (stage artefacts), ``recording`` (bench
recordings) and ``lock`` (the output-folder lock), used through this package
(``artefacts.read(path)``); and, imported by name because they load heavy libraries that
``status`` does not need, ``tables`` (imported recordings, CSV and MAT exports: pandas,
scipy.io) and ``figures`` (figure bytes: matplotlib).
"""

from __future__ import annotations

from hydrocli.artefacts.digests import (
    canonical_json,
    digest,
    json_default,
    params_hash,
)
from hydrocli.artefacts.files import (
    confine,
    io_message,
    read_json,
    read_text,
    read_yaml,
    remove,
    write_bytes,
    write_json,
    write_text,
)
from hydrocli.artefacts.folders import (
    TMP_GLOB,
    check_inside,
    copy_folder,
    read_inside,
    read_pngs,
    walk,
)
from hydrocli.artefacts.hdf5 import (
    FORMAT,
    RESULTS_DATASET,
    Artefact,
    PendingArtefact,
    hdf5_format,
    is_valid,
    provenance,
    read,
    read_once,
    write,
)
from hydrocli.artefacts.lock import (
    OutputLock,
    clear_lock,
    lock_owner,
)
from hydrocli.artefacts.recording import (
    Recording,
    keep_real_bench_artefact,
    read_recording,
)

__all__ = [
    "Artefact",
    "canonical_json",
    "params_hash",
    "digest",
    "write",
    "read",
    "read_once",
    "provenance",
    "is_valid",
    "write_text",
    "write_bytes",
    "remove",
    "write_json",
    "read_json",
    "OutputLock",
    "lock_owner",
    "clear_lock",
    "io_message",
    "Recording",
    "keep_real_bench_artefact",
    "read_recording",
    "read_pngs",
    "read_yaml",
    "read_text",
    "hdf5_format",
    "PendingArtefact",
    "confine",
    "FORMAT",
    "RESULTS_DATASET",
    "TMP_GLOB",
    "walk",
    "check_inside",
    "read_inside",
    "copy_folder",
    "json_default",
]

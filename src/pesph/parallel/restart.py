"""Restart sets of runs on several ranks: one restart file per rank plus a small index.

Layout, in the run's ``restart/`` directory::

    ranks/index.json           format, number of ranks P, the driver's bookkeeping, the
                               decomposition (top-level cubes and their domains), the YAML
                               configuration, the particle count of each file
    ranks/restart.R.hdf5       R = 0..P-1: the engine state of domain R
                               (:func:`pesph.io.restart.write_restart`, every array by name)
    ranks.bak/                 the previous complete set
    ranks.new/                 a set being written

A set is written into ``ranks.new/``; rank 0 writes the index only after every rank's file is
complete (a collective call), then renames ``ranks`` to ``ranks.bak`` and ``ranks.new`` to
``ranks``. A set without an index is incomplete and ignored, so a rank that dies while writing
leaves the last complete set in place. :func:`latest_restart_set` finds the newest complete one.

A restart on the same number of ranks gives each rank its own file back (bit for bit); on another
number Q, rank q reads the files ``k`` with ``k Q // P == q`` (contiguous groups; ranks without
a file start empty), their particle arrays are concatenated (:func:`merge_states`) and the run is
decomposed again and the particles migrated. A single-rank run's ``restart/restart.hdf5`` is a
one-file set.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pesph.errors import InputError

SET_NAME = "ranks"
INDEX_NAME = "index.json"
FORMAT = "pesph-restart-set"
FORMAT_VERSION = 1
#: state entries that are not per-particle arrays (the tree is rebuilt on a merged state)
_NOT_PARTICLE = ("tree_topology", "tree_leaves")


def rank_file(directory, rank: int) -> Path:
    return Path(directory) / f"restart.{rank}.hdf5"


def read_index(directory) -> dict | None:
    """The index of a complete set in ``directory`` (every file present), else None."""
    directory = Path(directory)
    path = directory / INDEX_NAME
    if not path.is_file():
        return None
    try:
        index = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if index.get("format") != FORMAT:
        return None
    if int(index.get("format_version", 0)) > FORMAT_VERSION:
        raise InputError(f"{path}: restart-set format {index.get('format_version')} is newer than "
                         f"this pesph understands ({FORMAT_VERSION})")
    if not all(rank_file(directory, r).is_file() for r in range(int(index["ranks"]))):
        return None
    return index


def latest_restart_set(restart_dir) -> tuple[Path, dict] | None:
    """(directory, index) of the newest complete set in ``restart_dir`` (``ranks.new``, complete
    but left before its rename, then ``ranks``, then ``ranks.bak``), or None."""
    restart_dir = Path(restart_dir)
    for name in (SET_NAME + ".new", SET_NAME, SET_NAME + ".bak"):
        index = read_index(restart_dir / name)
        if index is not None:
            return restart_dir / name, index
    return None


def write_index(directory, ranks: int, meta: dict, config_yaml: str, counts, decomposition=None) -> None:
    """Write the index of a set whose rank files are complete (atomically: a temporary name
    renamed into place)."""
    directory = Path(directory)
    index = {"format": FORMAT, "format_version": FORMAT_VERSION, "ranks": int(ranks),
             "meta": dict(meta), "config_yaml": config_yaml,
             "counts": [int(c) for c in counts],
             "decomposition": None if decomposition is None else decomposition_to_json(decomposition)}
    tmp = directory / (INDEX_NAME + ".tmp")
    tmp.write_text(json.dumps(index))
    tmp.replace(directory / INDEX_NAME)


def decomposition_to_json(dec) -> dict:
    return {"start": [int(x) for x in dec.start], "level": [int(x) for x in dec.level],
            "domain": [int(x) for x in dec.domain], "work": [float(x) for x in dec.work],
            "count": [int(x) for x in dec.count], "n_domains": int(dec.n_domains),
            "lower": [float(x) for x in dec.lower], "size": float(dec.size),
            "memory_cap_met": bool(dec.memory_cap_met)}


def decomposition_from_json(d: dict):
    from pesph.parallel.decomposition import Decomposition

    return Decomposition(np.asarray(d["start"], dtype=np.uint64), np.asarray(d["level"], dtype=np.int64),
                         np.asarray(d["domain"], dtype=np.int64), np.asarray(d["work"], dtype=np.float64),
                         np.asarray(d["count"], dtype=np.int64), int(d["n_domains"]),
                         np.asarray(d["lower"], dtype=np.float64), float(d["size"]),
                         bool(d["memory_cap_met"]))


def files_of_rank(n_files: int, rank: int, size: int) -> list[int]:
    """The files of a set of ``n_files`` that ``rank`` of ``size`` reads (contiguous groups)."""
    return [k for k in range(n_files) if k * size // n_files == rank]


def merge_states(states: list[dict], template: dict | None = None) -> dict:
    """One engine state holding the particles of several (files of one restart set): the
    per-particle arrays concatenated in order, the timeline and counters of the first (the same
    in every file of a set), the tree left to be rebuilt, ``next_id`` the largest, the subgrid
    modules' extensive state summed (:func:`pesph.subgrid.merge_module_states`). With no
    states, ``template``'s structure with zero particles (and zero module sums)."""
    from pesph.subgrid import merge_module_states

    if not states:
        if template is None:
            raise ValueError("merge_states: no states and no template")
        n0 = int(template["n"])
        out = {k: (v[:0] if isinstance(v, np.ndarray) and v.ndim and len(v) == n0 else v)
               for k, v in template.items() if k not in _NOT_PARTICLE}
        out["n"] = 0
        if "subgrid" in template:
            out["subgrid"] = merge_module_states([], template["subgrid"])
        return out
    first = states[0]
    out = {k: v for k, v in first.items() if k not in _NOT_PARTICLE}
    full = [s for s in states if int(s["n"]) > 0]
    ref = full[0] if full else first
    for key, value in ref.items():
        if key in _NOT_PARTICLE or not isinstance(value, np.ndarray) or not value.ndim:
            continue
        if len(value) == int(ref["n"]) > 0:  # a per-particle array this run uses
            out[key] = np.concatenate([s[key] for s in full])
    out["n"] = sum(int(s["n"]) for s in states)
    if "subgrid" in first:  # the modules' sums (energies, masses, counts) over the files
        out["subgrid"] = merge_module_states([s.get("subgrid", {}) for s in states])
    if "next_id" in first:
        out["next_id"] = max(s["next_id"] for s in states)
    return out


__all__ = ["SET_NAME", "latest_restart_set", "read_index", "write_index", "rank_file",
           "files_of_rank", "merge_states", "decomposition_to_json", "decomposition_from_json"]

"""HDF5 catalogues of haloes and galaxies, written atomically, and their reader.

Layout::

    Header     attrs: Snapshot, Redshift, ScaleFactor, BoxSize (comoving kpc), HubbleParam,
                      Omega0, OmegaLambda, OmegaBaryon, Preset, pesph_version
    Haloes/    one dataset per column (pesph.analysis.haloes.HALO_UNITS; attrs "units"), group
               attrs: how the haloes were found (centre, Delta_c, b, ...)
    Galaxies/  one dataset per column (pesph.analysis.galaxies.GALAXY_UNITS), plus the member
               particle IDs as CSR lists: GasIDs / GasOffsets and StarIDs / StarOffsets
               (members of galaxy i: IDs[Offsets[i]:Offsets[i+1]])
"""

from __future__ import annotations

import os

import h5py
import numpy as np

from pesph import __version__
from pesph.errors import InputError
from pesph.io.atomic import atomic_path


def _attrs(obj, values: dict) -> None:
    for k, v in values.items():
        if v is None:
            continue
        obj.attrs[k] = np.bytes_(v) if isinstance(v, str) else v


def write_catalogue(path, snap, haloes=None, galaxies=None, overwrite: bool = False) -> None:
    """Write ``haloes`` (:class:`HaloCatalogue`) and/or ``galaxies`` (:class:`GalaxyCatalogue`)
    of ``snap`` to ``path`` atomically (an existing file only with ``overwrite``)."""
    from pesph.analysis.galaxies import GALAXY_UNITS
    from pesph.analysis.haloes import HALO_UNITS

    with atomic_path(path, overwrite=overwrite) as tmp:
        with h5py.File(tmp, "w") as f:
            h = f.create_group("Header")
            _attrs(h, {"Snapshot": os.path.abspath(snap.path), "Redshift": snap.z,
                       "ScaleFactor": snap.a, "BoxSize": snap.box, "HubbleParam": snap.h,
                       "Omega0": snap.Omega_m, "OmegaLambda": snap.Omega_L,
                       "OmegaBaryon": snap.Omega_b, "Preset": snap.preset or "",
                       "pesph_version": __version__})
            if haloes is not None:
                g = f.create_group("Haloes")
                _attrs(g, {k: v for k, v in haloes.attrs.items()})
                g.attrs["count"] = len(haloes)
                for name, col in haloes.as_columns().items():
                    ds = g.create_dataset(name, data=np.asarray(col))
                    ds.attrs["units"] = np.bytes_(HALO_UNITS.get(name, "Msun (gas in that phase)"))
            if galaxies is not None:
                g = f.create_group("Galaxies")
                _attrs(g, {k: (int(v) if isinstance(v, (bool, np.bool_)) else v)
                           for k, v in galaxies.attrs.items()})
                g.attrs["count"] = len(galaxies)
                for name, col in galaxies.columns.items():
                    ds = g.create_dataset(name, data=np.asarray(col))
                    ds.attrs["units"] = np.bytes_(GALAXY_UNITS.get(name, ""))
                for kind, key, id_key in (("Gas", "gas", "gas_ids"), ("Star", "stars", "star_ids")):
                    # members found on tiles carry their IDs (the snapshot is not in memory)
                    lists = [m[id_key] if id_key in m else getattr(snap, key).ids[m[key]]
                             for m in galaxies.members]
                    offsets = np.r_[0, np.cumsum([len(x) for x in lists])].astype(np.int64)
                    g.create_dataset(f"{kind}IDs", data=np.concatenate(lists).astype(np.int64)
                                     if lists else np.zeros(0, np.int64))
                    g.create_dataset(f"{kind}Offsets", data=offsets)


def read_catalogue(path) -> dict:
    """{"Header": {...}, "Haloes": {column: array} | None, "Galaxies": {...} | None}, with each
    group's attributes under the key "attrs"."""
    from pesph.analysis.snapshot_data import open_hdf5

    with open_hdf5(path, "HDF5 catalogue") as f:
        if "Header" not in f:
            raise InputError(f"{path}: no Header group (not a pesph catalogue)")
        out = {"Header": {k: (v.decode() if isinstance(v, bytes) else v)
                          for k, v in f["Header"].attrs.items()}}
        for grp in ("Haloes", "Galaxies"):
            if grp in f:
                d = {k: f[grp][k][()] for k in f[grp]}
                d["attrs"] = {k: (v.decode() if isinstance(v, bytes) else v)
                              for k, v in f[grp].attrs.items()}
                out[grp] = d
            else:
                out[grp] = None
    return out


def galaxy_members(cat: dict, kind: str = "Gas") -> list[np.ndarray]:
    """Member IDs of every galaxy of a catalogue read by :func:`read_catalogue`."""
    g = cat["Galaxies"]
    ids, off = g[f"{kind}IDs"], g[f"{kind}Offsets"]
    return [ids[off[i]:off[i + 1]] for i in range(len(off) - 1)]

"""Multi-species HDF5 writer/reader for cosmological ICs (GADGET-4/SWIFT layout).

``pesph.io.write_snapshot`` writes gas only (PartType0); cosmological ICs also need dark matter
(PartType1), so this small private writer exists until the front end's writer takes several
particle types (then this module should delegate to it; see docs/cosmology.md).

Layout: ``Header`` attributes (BoxSize, Time, Redshift, Omega0, OmegaLambda, OmegaBaryon,
HubbleParam, MassTable, NumPart_ThisFile, NumPart_Total, NumPart_Total_HighWord, Flag_*),
a SWIFT-style ``Units`` group (cgs values of kpc, 1e10 Msun, km/s; lengths and masses are in
units/h as the GADGET convention implies, with HubbleParam in the header), and one group
per particle type with Coordinates, Velocities, ParticleIDs, Masses (and InternalEnergy for gas).
"""

from __future__ import annotations

import os

import h5py
import numpy as np

from pesph.units import DEFAULT_UNITS


def write_ics(path: str | os.PathLike, particles: dict, header: dict, overwrite: bool = False) -> None:
    """Write ``particles`` ({"PartType1": {name: array}, ...}) and ``header`` to an HDF5 file,
    atomically (a temporary name renamed when complete; missing parent directories are created).

    Raises :class:`pesph.errors.OutputExistsError` if ``path`` exists and not ``overwrite``."""
    from pesph.io.atomic import atomic_path

    with atomic_path(path, overwrite=overwrite) as tmp, h5py.File(tmp, "w") as f:
        g = f.create_group("Header")
        for key, value in header.items():
            g.attrs[key] = np.bytes_(value) if isinstance(value, str) else value
        u = f.create_group("Units")
        u.attrs["Unit length in cgs (U_L)"] = DEFAULT_UNITS.length_cm
        u.attrs["Unit mass in cgs (U_M)"] = DEFAULT_UNITS.mass_g
        u.attrs["Unit time in cgs (U_t)"] = DEFAULT_UNITS.time_s
        u.attrs["Unit current in cgs (U_I)"] = 1.0
        u.attrs["Unit temperature in cgs (U_T)"] = 1.0
        p = f.create_group("Parameters")
        p.attrs["UnitLength_in_cm"] = DEFAULT_UNITS.length_cm
        p.attrs["UnitMass_in_g"] = DEFAULT_UNITS.mass_g
        p.attrs["UnitVelocity_in_cm_per_s"] = DEFAULT_UNITS.velocity_cm_per_s
        for ptype, fields in sorted(particles.items()):
            grp = f.create_group(ptype)
            for name, arr in fields.items():
                grp.create_dataset(name, data=np.asarray(arr))


def read_particles(path: str | os.PathLike, types=("PartType0", "PartType1")):
    """Read particle groups and the header of a GADGET/SWIFT-layout HDF5 file.

    Returns (particles, header): particles maps each present type to {dataset: array}; a missing
    Masses dataset is filled from Header/MassTable.
    """
    with h5py.File(path, "r") as f:
        header = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f["Header"].attrs.items()}
        out = {}
        for t in types:
            if t not in f:
                continue
            grp = f[t]
            out[t] = {name: grp[name][...] for name in grp}
            if "Masses" not in out[t]:
                mt = np.asarray(header.get("MassTable", np.zeros(6)))
                out[t]["Masses"] = np.full(len(out[t]["Coordinates"]), mt[int(t[-1])])
    return out, header

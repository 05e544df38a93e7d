"""A cosmological snapshot read for the galaxy and halo analysis, in astronomers' units.

:func:`load_snapshot` reads a pesph (GADGET-4/SWIFT layout) snapshot and returns a
:class:`Snapshot`: per particle kind (``gas``, ``dm``, ``stars``) the comoving positions [kpc, no
h], masses [Msun], peculiar velocities [km/s] and IDs, plus for gas the physical hydrogen number
density n_H [cm^-3], the temperature at the kernel density [K] (Huang et al. 2019 §4.2: every
analysis uses the kernel density, never PESPH's entropy-weighted one), the star-formation rate
[Msun/yr] and whatever optional fields the run wrote (maximum past temperature, oxygen
abundance, wind times). Optional fields that are absent are ``None``; every analysis says which
it lacks instead of guessing.

Only the datasets the analysis needs are read, each in chunks into its final array (the read
buffers stay within ``max_memory_mb``, :mod:`pesph.analysis.stream`); the catalogue steps hold
O(N) arrays of the kinds they need, or run on spatial tiles (:mod:`pesph.analysis.tiles`). :func:`iter_chunks` streams one kind in row chunks (the
passes that only add up, phases and projections, hold one chunk at a time) and
:func:`read_header` reads the header alone.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import h5py
import numpy as np

from pesph.analysis.stream import Progress, chunk_rows, iter_rows, read_scaled
from pesph.errors import InputError
from pesph.units import K_BOLTZMANN, KPC, M_PROTON, MSUN

#: hydrogen mass fraction of primordial gas (the cooling default), for n_H = X_H rho / m_p
X_HYDROGEN = 0.76
#: mean molecular weight of the Temperature fields when the snapshot does not record it
DEFAULT_MU = 0.588

#: names other modules of the subgrid seam may write (the first present is used)
OXYGEN_NAMES = ("ElementAbundance/O", "OxygenAbundance", "ElementAbundance/Oxygen", "Oxygen")
METALLICITY_NAMES = ("Metallicity", "MetalMassFraction", "MetalMassFractions")
#: per-element datasets (N, n_elements): oxygen is read when an attribute names the elements
ELEMENT_DATASETS = ("ElementAbundance", "ElementAbundances", "ElementMassFractions")
ELEMENT_NAME_ATTRS = ("Elements", "ElementNames", "element_names")
WIND_NAMES = ("WindLaunchTime", "WindLaunchScaleFactor", "LastWindLaunchTime")
TMAX_NAMES = ("MaximumTemperature",)
#: the on-the-fly accretion fields of the tracking module (pesph.subgrid.tracking), gas and stars
ACCRETION_NAMES = (("accretion_time", ("AccretionTime",)), ("accretion_count", ("AccretionCount",)),
                   ("accretion_tmax", ("AccretionMaximumTemperature",)))


@dataclass
class Kind:
    """Particles of one kind: comoving positions [kpc], masses [Msun], velocities [km/s], IDs."""

    pos: np.ndarray
    mass: np.ndarray
    vel: np.ndarray
    ids: np.ndarray
    extra: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.mass)

    @classmethod
    def empty(cls) -> "Kind":
        return cls(np.zeros((0, 3)), np.zeros(0), np.zeros((0, 3)), np.zeros(0, dtype=np.int64))


@dataclass
class Background:
    """The cosmology of a snapshot: scale factor, box and parameters, and what follows."""

    path: str
    a: float
    box: float                      #: comoving box edge [kpc]
    h: float
    Omega_m: float
    Omega_L: float
    Omega_b: float

    @property
    def z(self) -> float:
        return 1.0 / self.a - 1.0

    def hubble(self) -> float:
        """H(z) [km/s/Mpc] (flat or curved LambdaCDM, no radiation)."""
        om, ol = self.Omega_m, self.Omega_L
        a = self.a
        return 100.0 * self.h * np.sqrt(om / a**3 + (1 - om - ol) / a**2 + ol)

    def rho_crit(self) -> float:
        """Critical density 3 H(z)^2 / (8 pi G) [Msun / physical kpc^3]."""
        from pesph.units import G_CGS

        H = self.hubble() * 1e5 / (1e3 * KPC)   # s^-1
        return 3.0 * H**2 / (8.0 * np.pi * G_CGS) * KPC**3 / MSUN

    def mean_baryon_density(self) -> float:
        """Mean physical baryon density Omega_b rho_crit,0 / a^3 [Msun / kpc^3]."""
        from pesph.units import G_CGS

        H0 = 100.0 * self.h * 1e5 / (1e3 * KPC)
        return self.Omega_b * 3.0 * H0**2 / (8.0 * np.pi * G_CGS) * KPC**3 / MSUN / self.a**3

    def omega_m_z(self) -> float:
        """Omega_m(z) = Omega_m a^-3 / E(z)^2 (Bryan & Norman 1998 use x = Omega_m(z) - 1)."""
        E2 = (self.hubble() / (100.0 * self.h)) ** 2
        return self.Omega_m / self.a**3 / E2



@dataclass
class Snapshot(Background):
    """One snapshot in analysis units (see the module docstring)."""

    gas: Kind = None
    dm: Kind = None
    stars: Kind = None
    preset: str = ""
    gamma: float = 5.0 / 3.0

    def all_matter(self):
        """Positions, masses and a kind code (0 gas, 1 dm, 4 stars) of every particle."""
        kinds = [(0, self.gas), (1, self.dm), (4, self.stars)]
        pos = np.concatenate([k.pos for _, k in kinds])
        mass = np.concatenate([k.mass for _, k in kinds])
        code = np.concatenate([np.full(len(k), t, dtype=np.int8) for t, k in kinds])
        return pos, mass, code


def _attr(attrs, key, default=None):
    if key not in attrs:
        return default
    v = attrs[key]
    if isinstance(v, bytes):
        return v.decode()
    v = np.asarray(v)
    if v.dtype.kind in "SO":
        return v.reshape(-1)[0].decode() if isinstance(v.reshape(-1)[0], bytes) else str(v.reshape(-1)[0])
    return v.reshape(-1)[0].item() if v.size else default


def _first(grp, names, select=None, rows=None):
    for n in names:
        if n in grp:
            return read_scaled(grp[n], 1.0, rows, select=select)
    return None


def open_hdf5(path, what: str = "HDF5 file") -> h5py.File:
    """``h5py.File(path, "r")`` with one-line :class:`InputError` messages."""
    if not os.path.exists(path):
        raise InputError(f"{path}: no such file")
    try:
        return h5py.File(path, "r")
    except OSError as exc:
        raise InputError(f"{path}: not an {what} ({exc})") from None


KINDS = ((0, "gas"), (1, "dm"), (4, "stars"))
#: bytes of read buffer per row and dataset column (a chunk and h5py's conversion buffer)
_READ_BYTES_PER_VALUE = 16


@dataclass
class Header(Background):
    """What a snapshot's header says, with the conversions to analysis units."""

    length: float = 1.0       #: code length -> comoving kpc
    mass: float = 1.0           #: code mass -> Msun
    velocity: float = 1.0       #: code velocity -> peculiar km/s
    unit_length_cm: float = KPC
    unit_mass_g: float = 1e10 * MSUN
    unit_velocity_cms: float = 1e5
    h_scale: float = 1.0        #: h of h-scaled units (1 otherwise)
    gamma: float = 5.0 / 3.0
    mu: float = DEFAULT_MU
    preset: str = ""
    kernel: str = ""
    counts: dict = field(default_factory=dict)  #: particles of each kind ("gas", "dm", "stars")


def read_header(path: str | os.PathLike, f: h5py.File | None = None) -> Header:
    """The :class:`Header` of a cosmological snapshot without reading particle data (a
    one-line :class:`InputError` when it is not one)."""
    path = str(path)
    if f is None:
        with open_hdf5(path, "HDF5 file") as f:
            return read_header(path, f)
    if "Header" not in f:
        raise InputError(f"{path}: no Header group (not a GADGET/SWIFT snapshot)")
    hd = f["Header"].attrs
    om = float(_attr(hd, "Omega0", 0.0) or 0.0)
    if om <= 0:
        raise InputError(f"{path}: not a cosmological snapshot (Header/Omega0 is 0)")
    a = float(_attr(hd, "Time"))
    par = f["Parameters"].attrs if "Parameters" in f else {}
    ul = float(_attr(par, "UnitLength_in_cm", KPC))
    um = float(_attr(par, "UnitMass_in_g", 1e10 * MSUN))
    uv = float(_attr(par, "UnitVelocity_in_cm_per_s", 1e5))
    h = float(_attr(hd, "HubbleParam", 1.0))
    # h-scaled files: the Units group holds U_L / h (pesph.io.snapshot)
    hs = 1.0
    if "Units" in f and "Unit length in cgs (U_L)" in f["Units"].attrs:
        hs = ul / float(_attr(f["Units"].attrs, "Unit length in cgs (U_L)"))
    if abs(hs - 1.0) > 1e-6 and abs(hs - h) > 1e-6 * h:
        raise InputError(f"{path}: unit length {ul:g} cm / Units U_L is {hs:g}, neither 1 nor h")
    L = ul / KPC / hs          # code length -> kpc (comoving)
    box = float(np.max(np.atleast_1d(_attr(hd, "BoxSize")))) * L
    if box <= 0:
        raise InputError(f"{path}: Header/BoxSize is 0 (the analysis needs a periodic box)")
    counts = {}
    for t, name in KINDS:
        grp = f.get(f"PartType{t}")
        counts[name] = 0 if grp is None or "Coordinates" not in grp else len(grp["Coordinates"])
    return Header(path, a, box, h, om, float(_attr(hd, "OmegaLambda", 0.0)),
                  float(_attr(hd, "OmegaBaryon", 0.0)), L, um / MSUN / hs,
                  uv / 1e5 * np.sqrt(a), ul, um, uv, hs,
                  float(_attr(par, "Hydro:gamma", 5.0 / 3.0)),
                  float(_attr(par, "Snapshots:mean_molecular_weight", DEFAULT_MU)),
                  _preset(par),
                  str(_attr(par, "Kernel:name", "") or ""), counts)


def _preset(par) -> str:
    """The run's label: its Table 1 row (Run.preset) when it has one, else its numerics
    (Hydro.preset), else empty."""
    for key in ("Run:preset", "Hydro:preset"):
        value = str(_attr(par, key, "") or "")
        if value and value.lower() != "none":
            return value
    return ""


def load_snapshot(path: str | os.PathLike, kinds=None, select: dict | None = None,
                  max_memory_mb: float | None = None) -> Snapshot:
    """Read ``path`` (see the module docstring); a one-line :class:`InputError` when it is not a
    cosmological pesph/GADGET snapshot or lacks a required dataset.

    Parameters
    ----------
    kinds
        The kinds to read ("gas", "dm", "stars"; default all); the others are empty.
    select
        ``{kind: (start, stop)}``: read only these rows of a kind (a chunk of a streamed pass,
        :func:`iter_chunks`).
    max_memory_mb
        Bound of the read buffers [MiB] (:mod:`pesph.analysis.stream`): every dataset is read
        in chunks into its final array, so the peak is the arrays returned plus one chunk.
    """
    path = str(path)
    wanted = {n for _, n in KINDS} if kinds is None else set(kinds)
    unknown = wanted - {n for _, n in KINDS}
    if unknown:
        raise ValueError(f"unknown particle kinds {sorted(unknown)} (gas, dm, stars)")
    select = select or {}
    with open_hdf5(path, "HDF5 file") as f:
        hd = read_header(path, f)
        a, L, M = hd.a, hd.length, hd.mass
        h_scale = hd.h if hd.h_scale != 1.0 else 1.0
        out = {}
        for t, name in KINDS:
            grp = f.get(f"PartType{t}")
            if name not in wanted or grp is None or "Coordinates" not in grp \
                    or len(grp["Coordinates"]) == 0:
                out[name] = Kind.empty()
                continue
            for need in ("Coordinates", "Masses", "Velocities", "ParticleIDs"):
                if need not in grp:
                    raise InputError(f"{path}: PartType{t} has no {need} dataset")
            sel = select.get(name)
            rows = chunk_rows(3 * _READ_BYTES_PER_VALUE, max_memory_mb)
            ids_ds = grp["ParticleIDs"]
            lo, hi = (0, ids_ds.shape[0]) if sel is None else sel
            k = Kind(read_scaled(grp["Coordinates"], L, rows, select=sel),
                     read_scaled(grp["Masses"], M, rows, select=sel),
                     read_scaled(grp["Velocities"], hd.velocity, rows, select=sel),
                     np.asarray(ids_ds[lo:hi]).astype(np.int64))
            if "Potential" in grp:
                k.extra["potential"] = read_scaled(grp["Potential"], 1.0, rows, select=sel)
            if t == 0:
                _gas_fields(path, grp, k, a, h_scale, hd.unit_length_cm, hd.unit_mass_g,
                            hd.unit_velocity_cms, hd.gamma, hd.mu, sel, rows)
                if "SmoothingLength" in grp:
                    k.extra["hsml"] = read_scaled(grp["SmoothingLength"], L, rows, select=sel)
            if t == 4:
                for key, names in (("formation_time", ("StellarFormationTime",)),
                                   ("tmax", TMAX_NAMES), ("oxygen", OXYGEN_NAMES),
                                   ("wind_time", WIND_NAMES), *ACCRETION_NAMES):
                    v = _first(grp, names, sel, rows)
                    if v is not None:
                        k.extra[key] = v
                if "InitialMass" in grp:
                    k.extra["initial_mass"] = read_scaled(grp["InitialMass"], M, rows, select=sel)
            out[name] = k
    return Snapshot(path, a, hd.box, hd.h, hd.Omega_m, hd.Omega_L, hd.Omega_b, out["gas"],
                    out["dm"], out["stars"], preset=hd.preset, gamma=hd.gamma)


#: bytes per gas particle of a chunk that :func:`iter_chunks` holds (the arrays of a Snapshot
#: with every optional field, plus the temporaries of the phase and projection passes)
CHUNK_BYTES_PER_PARTICLE = {"gas": 400, "dm": 120, "stars": 160}


def iter_chunks(path: str | os.PathLike, kind: str, max_memory_mb: float | None = None,
                progress: str | None = None):
    """Snapshots holding consecutive row chunks of one ``kind`` of ``path`` (the other kinds
    empty), each within ``max_memory_mb`` MiB; with ``progress`` (a description) long passes
    print :class:`pesph.analysis.stream.Progress` lines."""
    hd = read_header(path)
    n = hd.counts[kind]
    rows = chunk_rows(CHUNK_BYTES_PER_PARTICLE[kind], max_memory_mb)
    bar = Progress(progress, n) if progress else None
    for start, stop in iter_rows(n, rows):
        yield load_snapshot(path, kinds=(kind,), select={kind: (start, stop)},
                            max_memory_mb=max_memory_mb)
        if bar is not None:
            bar.update(stop)
    if bar is not None:
        bar.close()


def _gas_fields(path, grp, k, a, h_scale, ul, um, uv, gamma, mu, sel=None, rows=None) -> None:
    """n_H [cm^-3], T [K] at the kernel density, SFR [Msun/yr], optional fields (see above)."""
    if "Density" not in grp:
        raise InputError(f"{path}: PartType0 has no Density dataset (needed for n_H and phases)")
    rho_code = read_scaled(grp["Density"], 1.0 / a**3, rows, select=sel)  # physical, code units
    rho_cgs = rho_code * (um / ul**3 * h_scale**2)
    k.extra["nH"] = X_HYDROGEN * rho_cgs / M_PROTON
    k.extra["rho_phys"] = rho_cgs / (MSUN / KPC**3)     # Msun / physical kpc^3
    del rho_cgs
    if "KernelTemperature" in grp:
        T = read_scaled(grp["KernelTemperature"], 1.0, rows, select=sel)
    elif "Entropy" in grp:
        # u = A rho_phys^(gamma-1)/(gamma-1) in code units (Huang et al. 2019 eq. 6)
        T = read_scaled(grp["Entropy"], mu * M_PROTON * uv**2 / K_BOLTZMANN, rows, select=sel)
        T *= rho_code ** (gamma - 1.0)
    elif "Temperature" in grp:
        T = read_scaled(grp["Temperature"], 1.0, rows, select=sel)
    else:
        raise InputError(f"{path}: PartType0 has neither KernelTemperature nor Entropy nor "
                         "Temperature")
    k.extra["T"] = T
    sfr = _first(grp, ("StarFormationRate",), sel, rows)
    if sfr is not None:
        k.extra["sfr"] = sfr
    for key, names in (("tmax", TMAX_NAMES), ("oxygen", OXYGEN_NAMES),
                       ("metallicity", METALLICITY_NAMES), ("wind_time", WIND_NAMES),
                       *ACCRETION_NAMES):
        v = _first(grp, names, sel, rows)
        if v is not None:
            k.extra[key] = v
    if "oxygen" not in k.extra:
        k.extra.update(_oxygen_from_elements(grp, sel))


def _oxygen_from_elements(grp, sel=None) -> dict:
    """{"oxygen": O mass fraction} from a per-element dataset whose attribute names the
    elements ("O" or "Oxygen"); {} when there is none (the analysis then reports no oxygen)."""
    for name in ELEMENT_DATASETS:
        if name not in grp or grp[name].ndim != 2:
            continue
        ds = grp[name]
        for attr in ELEMENT_NAME_ATTRS:
            if attr not in ds.attrs:
                continue
            raw = np.atleast_1d(ds.attrs[attr])
            names = [n.decode() if isinstance(n, bytes) else str(n) for n in raw]
            if len(names) == 1 and "," in names[0]:
                names = [n.strip() for n in names[0].split(",")]
            for key in ("O", "Oxygen", "oxygen"):
                if key in names:
                    lo, hi = (0, ds.shape[0]) if sel is None else sel
                    col = names.index(key)
                    return {"oxygen": np.asarray(ds[lo:hi, col], float)}
    return {}

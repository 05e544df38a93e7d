"""Spherical-overdensity (SO) haloes with their baryons by phase (Huang et al. 2019 §5.1-5.2).

Algorithm (after Kereš et al. 2005 §2.3 and H19 §5.1, with the centres from FoF groups):

1. Friends-of-friends groups of the dark matter (:mod:`pesph.analysis.fof`, b = 0.2 of the mean
   dark-matter spacing, Davis et al. 1985) with at least ``min_members`` particles seed the
   haloes. H19 start from the most bound particle of each SKID galaxy instead; seeding from FoF
   haloes also finds dark haloes without a galaxy.
2. Centre: the dark-matter member of lowest gravitational potential when the snapshot has
   the ``Potential`` dataset (``centre = "potential"``; the tree part in TreePM runs, the
   long-range part is smooth on halo scales), otherwise the dark-matter
   member of highest density, estimated from its 32 nearest dark-matter neighbours
   (``centre = "densest"``). The catalogue records which.
3. The virial radius R_vir is where the mean density of all matter inside the sphere falls to
   Delta_c rho_crit(z), with Bryan & Norman's (1998, eq. 6) fit for a flat universe,
   Delta_c = 18 pi^2 + 82 x - 39 x^2, x = Omega_m(z) - 1 (18 pi^2 + 60 x - 32 x^2 without a
   cosmological constant): the outward scan of the sorted particle distances stops at the first
   particle where the enclosed density drops below the threshold; between particle shells the
   enclosed mass is constant, so R_vir = (3 M / (4 pi Delta_c rho_crit))^(1/3) exactly and
   M_vir = M(< R_vir). Densities and radii are physical (R_vir in physical kpc).
4. A halo whose centre lies within R_vir of a more massive halo is merged into it (dropped; H19
   §5.1).
5. Its content: dark matter, gas, stars inside R_vir; the gas in the Davé et al. (2010) phases of
   :mod:`pesph.analysis.phases`; hot gas T > 5e5 K (H19 Fig. 6), whose fraction ``f_hot`` is
   of the halo's baryons (gas + stars) inside R_vir; the SFR of its gas.

Overlapping spheres that survive step 4 both count the particles they share.

:func:`find_haloes` works on a snapshot in memory; :func:`find_haloes_file` reads a snapshot
file within a memory bound, in memory when it fits, otherwise on spatial tiles with a buffer
(:mod:`pesph.analysis.tiles`), with the same catalogue.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from pesph.analysis.fof import friends_of_friends
from pesph.analysis.phases import PHASE_NAMES, T_HOT_HALO, gas_phases

N_DENSITY_NGB = 32


def bryan_norman_delta(omega_m_z: float, flat: bool = True) -> float:
    """Virial overdensity relative to the critical density (Bryan & Norman 1998, eq. 6)."""
    x = omega_m_z - 1.0
    if flat:
        return 18.0 * np.pi**2 + 82.0 * x - 39.0 * x**2
    return 18.0 * np.pi**2 + 60.0 * x - 32.0 * x**2


def periodic_offset(x, c, box):
    """Minimum-image offsets x - c in a periodic box of edge ``box``."""
    return (np.asarray(x) - c + 0.5 * box) % box - 0.5 * box


@dataclass
class HaloCatalogue:
    """SO haloes sorted by decreasing M_vir (arrays of equal length; masses in Msun, ``centre``
    comoving kpc, ``r_vir`` physical kpc, velocities km/s peculiar)."""

    centre: np.ndarray
    velocity: np.ndarray
    m_vir: np.ndarray
    r_vir: np.ndarray
    m_dm: np.ndarray
    m_gas: np.ndarray
    m_star: np.ndarray
    m_gas_phase: dict
    m_hot: np.ndarray
    sfr: np.ndarray
    fof_mass: np.ndarray
    attrs: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.m_vir)

    @property
    def f_hot(self) -> np.ndarray:
        """Hot (T > 5e5 K) gas mass over the halo's baryon mass inside R_vir."""
        bar = self.m_gas + self.m_star
        return np.divide(self.m_hot, bar, out=np.zeros_like(bar), where=bar > 0)

    def as_columns(self) -> dict[str, np.ndarray]:
        cols = {"Centre": self.centre, "Velocity": self.velocity, "MVir": self.m_vir,
                "RVir": self.r_vir, "MDarkMatter": self.m_dm, "MGas": self.m_gas,
                "MStars": self.m_star, "MHotGas": self.m_hot, "HotFraction": self.f_hot,
                "SFR": self.sfr, "MFoF": self.fof_mass}
        for name, v in self.m_gas_phase.items():
            cols[f"MGas_{name}"] = v
        return cols


#: units of the catalogue columns (HDF5 attribute "units")
HALO_UNITS = {"Centre": "comoving kpc", "Velocity": "km/s (peculiar)", "MVir": "Msun",
              "RVir": "physical kpc", "MDarkMatter": "Msun", "MGas": "Msun", "MStars": "Msun",
              "MHotGas": "Msun (T > 5e5 K)", "HotFraction": "M_hot / (M_gas + M_stars)",
              "SFR": "Msun/yr", "MFoF": "Msun (seed FoF group)"}


def _densest(pos_dm, mass_dm, box):
    """Mass density of every dark-matter particle from its N_DENSITY_NGB nearest neighbours."""
    k = max(2, min(N_DENSITY_NGB, len(pos_dm)))
    x = np.mod(pos_dm, box)
    x[x >= box] = 0.0
    d, idx = cKDTree(x, boxsize=box).query(x, k=k)
    r = np.maximum(d[:, -1], 1e-30)
    return mass_dm[idx].sum(axis=1) / (4.0 / 3.0 * np.pi * r**3)


def find_haloes(snap, b: float = 0.2, min_members: int = 32, centre: str = "auto",
                progress=None) -> HaloCatalogue:
    """SO haloes of ``snap`` (a :class:`pesph.analysis.snapshot_data.Snapshot`).

    Parameters
    ----------
    b, min_members
        FoF linking parameter (mean dark-matter spacing units) and smallest seed group.
    centre
        ``"potential"``, ``"densest"`` or ``"auto"`` (potential when every kind has it).
    progress
        Optional callable ``progress(done, total)``.
    """
    box = snap.box
    dm = snap.dm
    if len(dm) == 0:
        raise ValueError(f"{snap.path}: no dark matter (PartType1) to seed haloes")
    pos, mass, code = snap.all_matter()
    have_pot = "potential" in dm.extra
    if centre == "auto":
        centre = "potential" if have_pot else "densest"
    if centre == "potential" and not have_pot:
        raise ValueError(f"{snap.path}: centre 'potential' needs the PartType1 Potential "
                         "dataset (runs with Gravity: {output_accelerations: true})")
    cat = friends_of_friends(dm.pos, box, b=b, mass=dm.mass, min_members=min_members)
    if centre == "potential":
        pot_dm = dm.extra["potential"]
    else:
        rho_dm = _densest(dm.pos, dm.mass, box)
    delta = bryan_norman_delta(snap.omega_m_z(), flat=abs(1 - snap.Omega_m - snap.Omega_L) < 1e-6)
    # threshold as a comoving density (Msun / comoving kpc^3): M / (4/3 pi r_c^3) = rho_phys a^3
    thr = delta * snap.rho_crit() * snap.a**3
    wrapped = np.mod(pos, box)
    wrapped[wrapped >= box] = 0.0
    tree = cKDTree(wrapped, boxsize=box)
    gas_phase = gas_phases(snap)
    n_gas, n_dm = len(snap.gas), len(dm)
    T = snap.gas.extra.get("T", np.zeros(0))
    sfr_gas = snap.gas.extra.get("sfr", np.zeros(n_gas))
    vel = np.concatenate([k.vel for k in (snap.gas, snap.dm, snap.stars)])
    view = _Matter(pos, mass, code, vel, T, sfr_gas, gas_phase)

    def gather(c, r):
        return view, np.asarray(tree.query_ball_point(np.mod(c, box), r), dtype=np.int64)

    seeds = []
    for g, members in enumerate(cat.members):
        if centre == "potential":
            c = dm.pos[members[np.argmin(pot_dm[members])]]
        else:
            c = dm.pos[members[np.argmax(rho_dm[members])]]
        seed = _sphere(c, cat.mass[g], thr, box, snap.a, gather)
        if seed is None:
            continue
        seeds.append(seed)
        if progress is not None:
            progress(g + 1, len(cat))
    return _halo_catalogue(seeds, box, snap, delta, {"centre": centre, "b": b,
                                                      "min_members": min_members,
                                                      "n_fof_groups": len(cat)})


@dataclass
class _Matter:
    """Arrays the SO spheres read: every particle's position, mass, kind code (0 gas, 1 dark
    matter, 4 stars) and velocity, and, indexed by the same index (gas first), the gas
    temperature, SFR and phase code."""

    pos: np.ndarray
    mass: np.ndarray
    code: np.ndarray
    vel: np.ndarray
    T: np.ndarray
    sfr: np.ndarray
    phase: np.ndarray


def _sphere(c, m_fof, thr, box, a, gather):
    """The SO sphere around centre ``c`` (step 3 of the module docstring) and its content, from
    ``gather(c, r) -> (matter, indices within r)``, which may return None when it cannot hold
    the sphere of radius r. Returns (M_vir, R_vir comoving, c, content, M_FoF), None without an
    overdense sphere, or ("retry", r) when ``gather`` could not answer."""
    r = 2.0 * (3.0 * m_fof / (4.0 * np.pi * thr)) ** (1.0 / 3.0)
    while True:
        got = gather(c, r)
        if got is None:
            return ("retry", r)
        view, idx = got
        d = np.linalg.norm(periodic_offset(view.pos[idx], c, box), axis=1)
        o = np.argsort(d, kind="stable")
        idx, d = idx[o], d[o]
        cum = np.cumsum(view.mass[idx])
        with np.errstate(divide="ignore"):
            enc = cum / (4.0 / 3.0 * np.pi * np.maximum(d, 1e-300) ** 3)
        below = np.flatnonzero(enc < thr)
        if len(below) or r > 0.5 * box:
            break
        r *= 2.0
    if not len(below) or below[0] == 0:
        return None  # no overdense sphere (or it ends inside the centre particle)
    k = below[0]
    m_vir = cum[k - 1]
    r_vir = min(max((3.0 * m_vir / (4.0 * np.pi * thr)) ** (1.0 / 3.0), d[k - 1]), d[k])
    idx = idx[:k]
    mass = view.mass
    kind = view.code[idx]
    g = idx[kind == 0]
    out = {"vel": np.average(view.vel[idx], axis=0, weights=mass[idx]),
           "m_dm": mass[idx[kind == 1]].sum(), "m_star": mass[idx[kind == 4]].sum(),
           "m_gas": mass[g].sum(), "m_hot": 0.0, "sfr": 0.0,
           "phases": np.zeros(len(PHASE_NAMES[:4]))}
    if len(g):
        out["m_hot"] = mass[g][view.T[g] > T_HOT_HALO].sum()
        out["sfr"] = view.sfr[g].sum()
        for pc in range(len(PHASE_NAMES[:4])):
            out["phases"][pc] = mass[g][view.phase[g] == pc].sum()
    return (m_vir, r_vir, c, out, m_fof)


def _halo_catalogue(seeds, box, bg, delta, attrs) -> HaloCatalogue:
    """Steps 4-5: the seeds by decreasing M_vir, those inside a bigger one's R_vir dropped."""
    seeds = sorted(seeds, key=lambda s: -s[0])
    kept = []
    for s in seeds:
        if any(np.linalg.norm(periodic_offset(s[2], t[2], box)) < t[1] for t in kept):
            continue
        kept.append(s)
    n = len(kept)
    out = {key: np.zeros(n) for key in ("m_vir", "r_vir", "m_dm", "m_gas", "m_star", "m_hot", "sfr", "fof")}
    phases = {name: np.zeros(n) for name in PHASE_NAMES[:4]}
    centres = np.zeros((n, 3))
    vels = np.zeros((n, 3))
    for i, (m_vir, r_vir, c, content, m_fof) in enumerate(kept):
        centres[i] = np.mod(c, box)
        vels[i] = content["vel"]
        out["m_vir"][i], out["r_vir"][i], out["fof"][i] = m_vir, r_vir * bg.a, m_fof
        for key in ("m_dm", "m_star", "m_gas", "m_hot", "sfr"):
            out[key][i] = content[key]
        for pc, name in enumerate(PHASE_NAMES[:4]):
            phases[name][i] = content["phases"][pc]
    return HaloCatalogue(centres, vels, out["m_vir"], out["r_vir"], out["m_dm"], out["m_gas"],
                         out["m_star"], phases, out["m_hot"], out["sfr"], out["fof"],
                         attrs={"centre": attrs["centre"], "Delta_c": delta, "b": attrs["b"],
                                "min_members": attrs["min_members"], "redshift": bg.z,
                                "scale_factor": bg.a, "n_fof_groups": attrs["n_fof_groups"],
                                "rho_crit_msun_kpc3": bg.rho_crit(), **attrs.get("more", {})})


#: bytes per particle of the in-memory halo finder (the snapshot's arrays of every kind, the
#: FoF pairs, the trees; measured on the 2x32^3 boxes tiled 2^3, docs/analysis.md)
IN_MEMORY_BYTES = 600
#: bytes per particle of one SO tile (record, tree, the sorted copy)
SO_TILE_BYTES = 260


def find_haloes_file(path, b: float = 0.2, min_members: int = 32, centre: str = "auto",
                     max_memory_mb: float | None = None, scratch_dir: str | None = None,
                     tiles: int | None = None) -> HaloCatalogue:
    """:func:`find_haloes` of snapshot file ``path`` within ``max_memory_mb`` MiB: in memory when
    the snapshot fits (the same catalogue as ``find_haloes(load_snapshot(path))``), otherwise on
    spatial tiles (:mod:`pesph.analysis.tiles`): the FoF groups on tiles with a buffer of the
    linking length (4 linking lengths for the ``densest`` centre's neighbour search), the SO
    spheres of the centres of each tile with a buffer of the largest first search radius (a
    sphere that grows beyond it is gathered by a pass over all tiles). The same haloes as in
    memory, to round-off. Temporary tile files go to ``scratch_dir`` (default: the system's
    temporary directory) and are removed. ``tiles`` forces n^3 tiles (tests)."""
    from pesph.analysis.snapshot_data import load_snapshot, open_hdf5, read_header
    from pesph.analysis import tiles as T

    path = str(path)
    hd = read_header(path)
    n_all = sum(hd.counts.values())
    n_dm = hd.counts["dm"]
    if n_dm == 0:
        raise ValueError(f"{path}: no dark matter (PartType1) to seed haloes")
    if tiles is None and n_all * IN_MEMORY_BYTES <= T.memory_bytes(max_memory_mb):
        return find_haloes(load_snapshot(path, max_memory_mb=max_memory_mb), b=b,
                           min_members=min_members, centre=centre)
    with open_hdf5(path, "snapshot") as f:
        have_pot = "Potential" in f["PartType1"]
    if centre == "auto":
        centre = "potential" if have_pot else "densest"
    if centre == "potential" and not have_pot:
        raise ValueError(f"{path}: centre 'potential' needs the PartType1 Potential "
                         "dataset (runs with Gravity: {output_accelerations: true})")
    box = hd.box
    kinds = [k for k in ("gas", "dm", "stars") if hd.counts[k]]
    hists = T.position_histograms(path, hd, kinds, max_memory_mb, f"tile counts of {path}")
    link = b * (box**3 / n_dm) ** (1.0 / 3.0)
    k_ngb = max(2, min(N_DENSITY_NGB, n_dm))
    buffer = link if centre == "potential" else 4.0 * link

    def grid_for(hist, buf, per, what):
        if tiles is not None:
            return T.TileGrid(box, int(tiles), buf)
        return T.choose_tiles(hist, box, buf, per, max_memory_mb, what)

    delta = bryan_norman_delta(hd.omega_m_z(), flat=abs(1 - hd.Omega_m - hd.Omega_L) < 1e-6)
    thr = delta * hd.rho_crit() * hd.a**3
    with T.scratch(scratch_dir) as tmp:
        # 1. FoF of the dark matter on tiles; centres: lowest potential or densest member
        grid = grid_for(hists["dm"], buffer, T.FOF_TILE_BYTES, f"the FoF of {path}")
        fields = [("mass", np.float64)] + ([("pot", np.float64)] if centre == "potential" else [])
        spill = T.Spill(os.path.join(tmp), T.record_dtype(fields), "dm")

        def dm_records():
            for a, s in T.snapshot_chunks(path, "dm", n_dm, max_memory_mb):
                rec = np.zeros(len(s.dm), dtype=spill.dtype)
                rec["row"] = np.arange(a, a + len(s.dm))
                rec["pos"], rec["mass"] = s.dm.pos, s.dm.mass
                if centre == "potential":
                    rec["pot"] = s.dm.extra["potential"]
                yield rec

        T.bin_records(grid, spill, dm_records(), T.Progress(f"dark matter of {path} to "
                                                             f"{grid.count} tiles", n_dm),
                      max_memory_mb)
        if centre == "potential":
            def score(tile, rec, cand):
                return -rec["pot"][cand], np.ones(len(cand), dtype=bool)
        else:
            score = T.DensestScore(grid, spill, k_ngb)
        groups = T.tiled_fof(grid, spill, link, min_members, score=score,
                             what=f"FoF of {path}")
        del spill
        for name in os.listdir(tmp):
            os.remove(os.path.join(tmp, name))
        cat = groups.catalogue
        attrs = {"centre": centre, "b": b, "min_members": min_members, "n_fof_groups": len(cat),
                 "more": {"tiles_fof": grid.n}}
        if not len(cat):
            return _halo_catalogue([], box, hd, delta, attrs)
        # 2. SO spheres around the centres, tile by tile
        r0 = 2.0 * (3.0 * cat.mass / (4.0 * np.pi * thr)) ** (1.0 / 3.0)
        sgrid = grid_for(sum(hists.values()), float(r0.max()), SO_TILE_BYTES,
                         f"the SO haloes of {path}")
        attrs["more"]["tiles_so"] = sgrid.n
        seeds = _so_on_tiles(path, hd, kinds, sgrid, groups.centre_pos, cat.mass, thr,
                             max_memory_mb, tmp)
    return _halo_catalogue(seeds, box, hd, delta, attrs)


_SO_FIELDS = [("mass", np.float64), ("vel", np.float64, 3), ("code", np.int8),
              ("T", np.float64), ("sfr", np.float64), ("phase", np.int8)]


def _so_on_tiles(path, hd, kinds, grid, centres, m_fof, thr, max_memory_mb, tmp):
    """Seeds (as :func:`_sphere` returns them, in group order) of the SO spheres around
    ``centres``, each gathered from the tile holding its centre."""
    from pesph.analysis import tiles as T

    box = grid.box
    spill = T.Spill(tmp, T.record_dtype(_SO_FIELDS), "all")
    codes = {"gas": 0, "dm": 1, "stars": 4}

    def fill(rec, kind, s, k):
        rec["vel"], rec["code"] = k.vel, codes[kind]
        if kind == "gas":
            rec["T"] = k.extra.get("T", 0.0)
            rec["sfr"] = k.extra.get("sfr", 0.0)
            rec["phase"] = gas_phases(s)

    def records():
        return T.kind_records(path, hd, kinds, spill.dtype, max_memory_mb, fill)

    n_all = sum(hd.counts[k] for k in kinds)
    T.bin_records(grid, spill, records(), T.Progress(f"particles of {path} to {grid.count} "
                                                     f"tiles", n_all), max_memory_mb)
    where = grid.flat(grid.own(T.wrap(centres, box)))
    seeds, retry = [], []
    bar = T.Progress(f"SO haloes of {path}", len(centres))
    done = 0
    for t in np.unique(where):
        rec = spill.read(t)
        rec = rec[np.argsort(rec["row"], kind="stable")]
        view = _Matter(rec["pos"], rec["mass"], rec["code"], rec["vel"], rec["T"], rec["sfr"],
                       rec["phase"])
        tree = cKDTree(T.wrap(rec["pos"], box), boxsize=box)

        def gather(c, r):
            if not grid.contains(T.wrap(c[None], box), r, t)[0]:
                return None
            idx = np.sort(np.asarray(tree.query_ball_point(np.mod(c, box), r), dtype=np.int64))
            return view, idx

        for g in np.flatnonzero(where == t):
            seed = _sphere(centres[g], m_fof[g], thr, box, hd.a, gather)
            if seed is not None and seed[0] == "retry":
                retry.append(g)
            elif seed is not None:
                seeds.append((g, seed))
            done += 1
            bar.update(done)
        del rec, view, tree
        T.release_memory()
    bar.close()
    for g in retry:          # spheres larger than the buffer: every tile's own particles
        def gather_all(c, r):
            parts = []
            for t in range(grid.count):
                rec = spill.read(t)
                rec = rec[(rec["flags"] & T.OWN) > 0]
                d = np.linalg.norm(periodic_offset(rec["pos"], c, box), axis=1)
                parts.append(rec[d <= r])
            rec = np.concatenate(parts)
            rec = rec[np.argsort(rec["row"], kind="stable")]
            return _Matter(rec["pos"], rec["mass"], rec["code"], rec["vel"], rec["T"],
                           rec["sfr"], rec["phase"]), np.arange(len(rec))

        seed = _sphere(centres[g], m_fof[g], thr, box, hd.a, gather_all)
        if seed is not None:
            seeds.append((g, seed))
    seeds.sort(key=lambda s: s[0])
    return [s for _, s in seeds]

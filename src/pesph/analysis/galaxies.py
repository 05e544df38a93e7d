"""SKID-style galaxies (Huang et al. 2019 §5.1; Kereš et al. 2005 §2.3; Stadel's SKID, "Spline
Kernel Interpolative DENMAX"), implemented from their description.

Steps:

1. **Galaxy particles**: all stars and the cold dense gas, n_H > 0.13 cm^-3 and T < 3e4 K, or
   star-forming (ISM) gas (:func:`pesph.analysis.phases.galaxy_gas`).
2. **Density maxima**: the density field of the galaxy particles alone is the cubic-spline
   (M4) kernel estimate rho(x) = sum_j m_j W(|x - x_j|, H(x)), with the support H(x) the
   distance to the ``n_smooth``-th (64) nearest galaxy particle of x but at least tau (SKID: tau
   "sets the resolution of the density gradients used for sliding the particles"). Every
   particle slides as a test point along grad rho of the initial positions in steps of tau / 2
   (comoving) until it moved less than tau over the last four steps (it oscillates in a
   density well of size tau; SKID stops particles that "move less than eps over several
   iterations"), or ``max_steps`` are made.
3. **Grouping**: friends-of-friends with linking length ``tau`` on the moved positions.
4. **Unbinding**: each group's particles have the specific energy
   E_i = |v_i - v_cm|^2 / 2 + phi_i, v physical (peculiar plus the Hubble flow relative to the
   members' centre of mass), phi_i the Plummer-softened potential (softening ``tau``,
   physical) of the remaining members and of all the other matter (dark matter, gas, stars)
   within 2 r_group + 2 tau of the group's centre of mass (SKID's "scoop", whose default
   radius is 2 tau around the group). While some member has E > 0, the most unbound
   ``unbind_fraction`` of those (at least one) leave the group, and the members' potential
   and v_cm are recomputed; groups left with fewer than ``min_members`` are dropped. The
   potentials are Barnes & Hut (1986) tree sums with monopoles (opening angle ``theta``,
   0.5: within 0.2 % of direct summation, ``tests/test_analysis_galaxies.py``), in the
   engine's C++ (``_engine.skid_unbind``, OpenMP over groups, the GIL released).

Where this differs from SKID: the removal takes a tenth of the unbound per potential evaluation
instead of one particle at a time (``unbind_fraction=0`` does SKID's one at a time; on the
2x32^3 runs of docs/analysis.md both give the same members); the background matter's
potential is computed once per group; the density support is the k-nearest neighbour distance
bounded below by tau; dark matter does not enter the density field; there is no final
micro-stepping; the moved positions are not written. ``h_max`` (not SKID, off by default) caps
the slide's kernel support, so that in coarse boxes, where galaxies have fewer than
``n_smooth`` members, particles do not slide megaparsecs to the nearest big galaxy
(docs/analysis.md, "Known problem").

Galaxy properties (physical units): stellar mass, the gas of the galaxy split into ISM (its
star-forming members), cold (T < 1e5 K, not ISM) and hot (T >= 1e5 K) gas inside the sphere
of the galaxy's outermost member (as H19 App. D sum the gas inside that radius), SFR (its gas
members), sSFR, the SFR-weighted oxygen abundance over the ISM members in solar units (solar
oxygen mass fraction 0.009618, Anders & Grevesse 1989, H19 App. E) when the snapshot has
oxygen, the centre of mass and velocity; the host halo (the most massive SO halo whose R_vir
contains the centre), the central (the most massive galaxy of its halo by stellar plus member
gas mass) and satellites flagged.

:func:`find_galaxies_file` reads a snapshot file within a memory bound: the galaxy particles
selected by a streamed pass, the unbinding's background and the gas around each galaxy from
spatial tiles (:mod:`pesph.analysis.tiles`) when the snapshot does not fit; the same galaxies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from pesph.analysis.haloes import periodic_offset
from pesph.analysis.phases import T_PHASE, galaxy_gas, is_ism

#: G in kpc (km/s)^2 / Msun, from pesph.units (IAU 2015 nominal GM_sun / CODATA 2018 G)
from pesph.units import G_CGS, KPC, MSUN

G_KPC_KMS = G_CGS * MSUN / KPC / 1e10
SOLAR_OXYGEN = 0.009618      #: Anders & Grevesse (1989) O mass fraction (H19 App. E)
N_SMOOTH = 64
THETA = 0.5            #: opening angle of the unbinding's tree potential
UNBIND_FRACTION = 0.1  #: share of the unbound members removed per potential evaluation
BATCH_ENTRIES = 4_000_000  #: background entries (int64) gathered per C++ unbinding call


def _m4(q):
    """Cubic-spline kernel shape w(q) and dw/dq on support 1 (3D normalisation 8/pi)."""
    w = np.where(q < 0.5, 1 - 6 * q**2 + 6 * q**3, np.where(q < 1, 2 * (1 - q) ** 3, 0.0))
    dw = np.where(q < 0.5, -12 * q + 18 * q**2, np.where(q < 1, -6 * (1 - q) ** 2, 0.0))
    return 8 / np.pi * w, 8 / np.pi * dw


def density_gradient(tree, pos_src, mass_src, x, box, n_smooth=N_SMOOTH, h_min=0.0):
    """grad rho at points ``x`` of the kernel density of the sources (comoving units), with the
    kernel support the distance to the ``n_smooth``-th source, at least ``h_min``."""
    k = max(2, min(n_smooth, len(pos_src)))
    d, idx = tree.query(np.mod(x, box) % box, k=k)
    H = np.maximum(d[:, -1], max(h_min, 1e-12))
    if h_min > 0:
        # every source inside the (larger) support: a ball query per point, as CSR lists
        lists = tree.query_ball_point(np.mod(x, box) % box, H)
        counts = np.fromiter(map(len, lists), dtype=np.int64, count=len(lists))
        flat = np.concatenate([np.asarray(v, dtype=np.int64) for v in lists]) if len(lists) \
            else np.zeros(0, np.int64)
        row = np.repeat(np.arange(len(x)), counts)
    else:
        flat = idx.ravel()
        row = np.repeat(np.arange(len(x)), k)
    dx = periodic_offset(x[row], pos_src[flat], box)          # x - x_j
    r = np.linalg.norm(dx, axis=1)
    _, dw = _m4(r / H[row])
    coef = mass_src[flat] * dw / H[row] ** 4 / np.maximum(r, 1e-30)
    return np.stack([np.bincount(row, weights=coef * dx[:, c], minlength=len(x))
                     for c in range(3)], axis=1)


def move_to_maxima(pos, mass, box, tau, max_steps=300, n_smooth=N_SMOOTH, history=4, threads=0,
                   h_max=0.0):
    """Positions slid along the gradient of the initial density field (step 2 of the module
    docstring), by the engine's C++ loop (``_engine.skid_slide``: k-d tree neighbour searches,
    OpenMP over particles). ``h_max`` > 0 caps the kernel support at max(h_max, tau)
    (comoving): a particle with no galaxy particle within it stays where it is."""
    from pesph import _engine

    src = np.ascontiguousarray(np.mod(pos, box), dtype=np.float64)
    src[src >= box] = 0.0
    return _engine.skid_slide(src, np.ascontiguousarray(mass, dtype=np.float64), src, float(box),
                              float(tau), int(n_smooth), int(max_steps), int(history), int(threads),
                              False, float(h_max))


def move_to_maxima_numpy(pos, mass, box, tau, max_steps=300, n_smooth=N_SMOOTH, history=4):
    """NumPy reference of :func:`move_to_maxima` (the same steps; tests compare the two):
    steps of tau/2 until a particle moved less than tau over the last ``history`` steps (it
    oscillates in a density well of size tau) or ``max_steps`` are made."""
    src = np.mod(pos, box)
    src[src >= box] = 0.0
    tree = cKDTree(src, boxsize=box)
    x = src.copy()
    moving = np.ones(len(x), dtype=bool)
    past = [x.copy()]
    for it in range(max_steps):
        idx = np.flatnonzero(moving)
        if not len(idx):
            break
        g = density_gradient(tree, src, mass, x[idx], box, n_smooth, h_min=tau)
        norm = np.linalg.norm(g, axis=1)
        unit = g / np.maximum(norm, 1e-300)[:, None]
        x[idx] = np.mod(x[idx] + 0.5 * tau * unit, box)
        moving[idx[norm <= 0]] = False
        past.append(x.copy())
        if len(past) > history + 1:
            past.pop(0)
            moved = np.linalg.norm(periodic_offset(x, past[0], box), axis=1)
            moving &= moved >= tau
    return np.mod(x, box)


def link_groups(pos, box, link):
    """Friends-of-friends labels 0..n_groups-1 of the slid positions (step 3), from the
    engine's union-find on a cell grid (``_engine.fof_labels``): the slid particles collapse
    onto the maxima, where a pair list (:func:`pesph.analysis.fof.fof_labels`) would grow as the
    square of the galaxy size."""
    from pesph import _engine

    x = np.ascontiguousarray(np.mod(pos, box), dtype=np.float64)
    x[x >= box] = 0.0
    roots = _engine.fof_labels(x, float(box), float(link))
    return np.unique(roots, return_inverse=True)[1].reshape(-1)


def tree_potential(targets, pos, mass, box, a, eps_phys, centre, theta=THETA, threads=0):
    """Plummer-softened potential [(km/s)^2] as :func:`_potential` from the engine's Barnes-Hut
    tree (``_engine.tree_potential``: k-d tree, monopoles, opening angle ``theta``), in the
    frame of minimum-image offsets from ``centre`` (comoving)."""
    from pesph import _engine

    return _engine.tree_potential(np.ascontiguousarray(targets, dtype=np.float64),
                                  np.ascontiguousarray(pos, dtype=np.float64),
                                  np.ascontiguousarray(mass, dtype=np.float64), float(box),
                                  float(a), float(eps_phys), G_KPC_KMS, float(theta),
                                  np.ascontiguousarray(centre, dtype=np.float64), int(threads))


def _potential(targets, pos, mass, box, a, eps_phys, threads=0):
    """Plummer-softened potential [(km/s)^2] at ``targets`` of the particles (pos, mass):
    comoving positions, physical distances and softening; direct summation in the engine's C++
    (``_engine.softened_potential``). A target that is itself a source gets -G m / eps from
    itself (removed by the caller)."""
    from pesph import _engine

    return _engine.softened_potential(np.ascontiguousarray(targets, dtype=np.float64),
                                      np.ascontiguousarray(pos, dtype=np.float64),
                                      np.ascontiguousarray(mass, dtype=np.float64), float(box),
                                      float(a), float(eps_phys), G_KPC_KMS, int(threads))


@dataclass
class GalaxyCatalogue:
    """SKID-style galaxies sorted by decreasing stellar mass (see the module docstring)."""

    columns: dict
    members: list
    attrs: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.columns["MStars"])

    def __getitem__(self, key):
        return self.columns[key]


GALAXY_UNITS = {"Centre": "comoving kpc", "Velocity": "km/s (peculiar)", "MStars": "Msun",
                "MGas": "Msun (members)", "MGasISM": "Msun", "MGasCold": "Msun (T < 1e5 K, not ISM, "
                "inside RMax)", "MGasHot": "Msun (T >= 1e5 K, inside RMax)", "SFR": "Msun/yr",
                "sSFR": "1/Gyr", "OxygenZ": "SFR-weighted O mass fraction / 0.009618",
                "RMax": "physical kpc (outermost member)", "NMembers": "particles",
                "HostHalo": "index into the halo catalogue, -1: none",
                "Central": "1: most massive galaxy of its halo (or no halo)",
                "Satellite": "1: in a halo with a more massive galaxy",
                "Resolved": "1: stellar + gas member mass > 64 initial gas particle masses"}


def find_galaxies(snap, tau: float | None = None, min_members: int = 16, haloes=None,
                  n_smooth: int = N_SMOOTH, max_steps: int = 300, theta: float = THETA,
                  unbind_fraction: float = UNBIND_FRACTION, h_max: float | None = None) -> GalaxyCatalogue:
    """SKID-style galaxies of ``snap`` (:class:`pesph.analysis.snapshot_data.Snapshot`).

    ``tau`` [comoving kpc]: linking length and softening; default 0.04 of the mean
    dark-matter spacing (the galaxy linking length of H19 §4.1). ``haloes``: a
    :class:`pesph.analysis.haloes.HaloCatalogue` for the host assignment (None: no hosts).
    ``theta``: opening angle of the unbinding's tree potential (0: direct summation);
    ``unbind_fraction``: the share of a group's unbound members removed before the potential
    is recomputed (0: one at a time). ``h_max`` [comoving kpc]: cap of the slide's kernel
    support (None: the n_smooth-th neighbour distance however far, as SKID; see
    docs/analysis.md on what that does in coarse boxes).
    """
    box, a = snap.box, snap.a
    gas, stars = snap.gas, snap.stars
    if tau is None:
        if len(snap.dm) == 0:
            raise ValueError(f"{snap.path}: give tau (no dark matter to set the default)")
        tau = 0.04 * box / len(snap.dm) ** (1.0 / 3.0)
    gsel = np.flatnonzero(galaxy_gas(gas))
    pos = np.concatenate([gas.pos[gsel], stars.pos])
    mass = np.concatenate([gas.mass[gsel], stars.mass])
    vel = np.concatenate([gas.vel[gsel], stars.vel])
    is_gas = np.r_[np.ones(len(gsel), bool), np.zeros(len(stars), bool)]
    src = np.r_[gsel, np.arange(len(stars))]       # index in gas or stars
    attrs = _attrs(snap, tau, min_members, n_smooth, theta, unbind_fraction, h_max,
                   "oxygen" in gas.extra, "sfr" in gas.extra)
    info = _GasInfo.of(gas)
    m_gas0 = (gas.mass.sum() + snap.stars.mass.sum()) / max(len(snap.dm), 1)
    if len(pos) == 0:
        return _catalogue([], snap, pos, mass, vel, is_gas, src, haloes, attrs, info, None, m_gas0)
    groups = _groups(pos, mass, box, tau, min_members, n_smooth, max_steps, h_max)
    bound, n_evals = unbind(snap, pos, mass, vel, np.r_[gsel, len(gas) + len(snap.dm) + np.arange(len(stars))],
                            groups, tau, min_members, theta, unbind_fraction)
    attrs["potential_evaluations"] = n_evals
    attrs["n_groups_before_unbinding"] = len(groups)
    return _catalogue(bound, snap, pos, mass, vel, is_gas, src, haloes, attrs, info,
                      _near_gas_of(gas, box), m_gas0)


def _attrs(bg, tau, min_members, n_smooth, theta, unbind_fraction, h_max, oxygen, sfr) -> dict:
    return {"tau_comoving_kpc": tau, "min_members": min_members, "n_smooth": n_smooth,
            "redshift": bg.z, "scale_factor": bg.a, "solar_oxygen": SOLAR_OXYGEN,
            "oxygen": oxygen, "sfr": sfr, "theta": theta,
            "unbind_fraction": unbind_fraction, "h_max_comoving_kpc": h_max or 0.0}


def _groups(pos, mass, box, tau, min_members, n_smooth, max_steps, h_max):
    """Steps 2-3: slide to the density maxima, link with tau; member index arrays of the groups
    of at least ``min_members``."""
    moved = move_to_maxima(pos, mass, box, tau, max_steps, n_smooth, h_max=h_max or 0.0)
    labels = link_groups(moved, box, tau)
    counts = np.bincount(labels)
    order = np.argsort(labels, kind="stable")
    starts = np.r_[0, np.cumsum(counts)]
    return [order[starts[g]:starts[g + 1]] for g in np.flatnonzero(counts >= min_members)]


@dataclass
class _GasInfo:
    """What the catalogue reads of the galaxy gas, indexed as the catalogue's ``src``: mass,
    ISM flag, SFR, oxygen (or None), and the snapshot rows and IDs of those particles."""

    mass: np.ndarray
    ism: np.ndarray
    sfr: np.ndarray
    oxygen: np.ndarray | None
    rows: np.ndarray | None = None     #: None: src are the snapshot rows
    ids: np.ndarray | None = None
    star_ids: np.ndarray | None = None

    @classmethod
    def of(cls, gas) -> "_GasInfo":
        return cls(gas.mass, is_ism(gas) if len(gas) else np.zeros(0, bool),
                   gas.extra.get("sfr", np.zeros(len(gas))), gas.extra.get("oxygen"))


def _near_gas_of(gas, box):
    """(cold, hot) gas mass not in the ISM within r of c, from a tree of all the gas."""
    if not len(gas):
        return None
    gwrap = np.mod(gas.pos, box)
    gwrap[gwrap >= box] = 0.0
    gtree = cKDTree(gwrap, boxsize=box)
    ism = is_ism(gas)

    def near_gas(i, c, r_max):
        near = np.asarray(gtree.query_ball_point(c, max(r_max, 1e-12)), dtype=np.int64)
        near = near[~ism[near]]
        cold = gas.extra["T"][near] < T_PHASE
        return gas.mass[near[cold]].sum(), gas.mass[near[~cold]].sum()

    return near_gas


def unbind(snap, pos, mass, vel, all_index, groups, tau, min_members=16, theta=THETA,
           fraction=UNBIND_FRACTION, threads=0):
    """Step 4 of the module docstring: the bound members of each group (index arrays into
    ``pos``, comoving kpc; ``vel`` peculiar km/s; ``all_index``: each galaxy particle's row in
    ``snap.all_matter()``). The background of a group is all matter within 2 r_group + 2 tau
    of its centre of mass that is not a member; the engine's C++ (``_engine.skid_unbind``,
    OpenMP over groups) computes the tree potentials and removes the unbound. Groups are sent
    in batches of at most ``BATCH_ENTRIES`` background indices, which bounds the memory.
    Returns (bound member arrays of the groups keeping >= min_members, potential evaluations).
    """
    if not groups:
        return [], 0
    box, a = snap.box, snap.a
    all_pos, all_mass, _ = snap.all_matter()
    wrapped = np.mod(all_pos, box)
    wrapped[wrapped >= box] = 0.0
    tree = cKDTree(wrapped, boxsize=box)
    wrapped = np.ascontiguousarray(wrapped, dtype=np.float64)
    all_mass = np.ascontiguousarray(all_mass, dtype=np.float64)
    gpos = np.ascontiguousarray(pos, dtype=np.float64)
    gvel = np.ascontiguousarray(vel, dtype=np.float64)
    gmass = np.ascontiguousarray(mass, dtype=np.float64)
    hubble = snap.hubble() / 1e3                 # km/s per physical kpc
    bound, n_evals = [], 0

    def run(batch, regions):
        nonlocal n_evals
        got, evals = _unbind_batch(gpos, gvel, gmass, batch, regions, wrapped, all_mass, box, a,
                                   hubble, tau, theta, fraction, min_members, threads)
        bound.extend(g for g in got if g is not None)
        n_evals += evals

    batch, regions, entries = [], [], 0
    for grp in groups:
        c, radius = _region_radius(pos, mass, grp, box, tau)
        region = np.asarray(tree.query_ball_point(np.mod(c, box), radius), dtype=np.int64)
        region = np.setdiff1d(region, all_index[grp], assume_unique=True)
        batch.append(grp)
        regions.append(region)
        entries += len(region)
        if entries >= BATCH_ENTRIES:
            run(batch, regions)
            batch, regions, entries = [], [], 0
    if batch:
        run(batch, regions)
    return bound, n_evals


def _unbind_batch(gpos, gvel, gmass, batch, regions, wrapped, all_mass, box, a, hubble, tau,
                  theta, fraction, min_members, threads=0):
    """One ``_engine.skid_unbind`` call for the groups ``batch`` (member indices into the galaxy
    particle arrays) with their backgrounds ``regions`` (indices into ``wrapped``/``all_mass``).
    Returns (for each group its bound members, None when fewer than min_members are left;
    potential evaluations)."""
    from pesph import _engine

    member = np.concatenate(batch).astype(np.int64)
    moff = np.r_[0, np.cumsum([len(g) for g in batch])].astype(np.int64)
    bg = np.concatenate(regions).astype(np.int64)
    boff = np.r_[0, np.cumsum([len(r) for r in regions])].astype(np.int64)
    keep, evals = _engine.skid_unbind(gpos, gvel, gmass, member, moff, wrapped, all_mass, bg, boff,
                                      float(box), float(a), float(hubble), float(tau * a),
                                      G_KPC_KMS, float(theta), float(fraction), int(min_members),
                                      int(threads))
    keep = keep.astype(bool)
    bound = []
    for g, grp in enumerate(batch):
        k = keep[moff[g]:moff[g + 1]]
        bound.append(grp[k] if k.sum() >= min_members else None)
    return bound, int(evals.sum())


def _region_radius(pos, mass, grp, box, tau):
    """Centre of mass of a group and the radius of its unbinding background, 2 r_group +
    2 tau, at most just under half a box (the C++ works in minimum-image offsets)."""
    c = _centre(pos[grp], mass[grp], box)
    r_grp = np.max(np.linalg.norm(periodic_offset(pos[grp], c, box), axis=1))
    return c, min(2 * r_grp + 2 * tau, 0.49 * box)


def _centre(x, m, box):
    ref = x[0]
    return np.mod(ref + np.average(periodic_offset(x, ref, box), axis=0, weights=m), box)


def _catalogue(groups, snap, pos, mass, vel, is_gas, src, haloes, attrs, info, near_gas,
               m_gas0) -> GalaxyCatalogue:
    box, a = snap.box, snap.a
    n = len(groups)
    cols = {k: np.zeros(n) for k in ("MStars", "MGas", "MGasISM", "MGasCold", "MGasHot", "SFR",
                                     "sSFR", "OxygenZ", "RMax")}
    cols["Centre"], cols["Velocity"] = np.zeros((n, 3)), np.zeros((n, 3))
    cols["NMembers"] = np.array([len(g) for g in groups], dtype=np.int64)
    sfr, ism, oxy = info.sfr, info.ism, info.oxygen
    members = []
    for i, g in enumerate(groups):
        c = _centre(pos[g], mass[g], box)
        cols["Centre"][i] = c
        cols["Velocity"][i] = np.average(vel[g], axis=0, weights=mass[g])
        gm = src[g[is_gas[g]]]
        cols["MStars"][i] = mass[g[~is_gas[g]]].sum()
        cols["MGas"][i] = info.mass[gm].sum()
        cols["MGasISM"][i] = info.mass[gm[ism[gm]]].sum()
        cols["SFR"][i] = sfr[gm].sum()
        r_max = np.max(np.linalg.norm(periodic_offset(pos[g], c, box), axis=1))
        cols["RMax"][i] = r_max * a
        if near_gas is not None:
            cols["MGasCold"][i], cols["MGasHot"][i] = near_gas(i, c, r_max)
        w = sfr[gm]
        cols["OxygenZ"][i] = (np.sum(w * oxy[gm]) / np.sum(w) / SOLAR_OXYGEN
                              if oxy is not None and np.sum(w) > 0 else np.nan)
        st = src[g[~is_gas[g]]]
        if info.rows is None:
            members.append({"gas": gm, "stars": st})
        else:
            members.append({"gas": info.rows[gm], "stars": st, "gas_ids": info.ids[gm],
                            "star_ids": info.star_ids[st]})
    cols["sSFR"] = np.divide(cols["SFR"], cols["MStars"] / 1e9, out=np.zeros(n), where=cols["MStars"] > 0)
    # initial gas particle mass: the baryon mass per dark-matter particle (equal numbers per kind)
    cols["Resolved"] = (cols["MStars"] + cols["MGas"] > 64 * m_gas0).astype(np.int8)
    attrs["m_gas_initial_msun"] = m_gas0
    o = np.argsort(-(cols["MStars"] + 1e-30 * cols["MGas"]), kind="stable")
    cols = {k: v[o] for k, v in cols.items()}
    members = [members[j] for j in o]
    host = np.full(n, -1, dtype=np.int64)
    if haloes is not None and len(haloes):
        for i in range(n):
            d = np.linalg.norm(periodic_offset(haloes.centre, cols["Centre"][i], box), axis=1) * a
            inside = np.flatnonzero(d < haloes.r_vir)
            if len(inside):
                host[i] = inside[np.argmax(haloes.m_vir[inside])]
    cols["HostHalo"] = host
    total = cols["MStars"] + cols["MGas"]
    central = np.ones(n, dtype=np.int8)
    for h in np.unique(host[host >= 0]):
        inh = np.flatnonzero(host == h)
        central[inh] = 0
        central[inh[np.argmax(total[inh])]] = 1
    cols["Central"] = central
    cols["Satellite"] = ((host >= 0) & (central == 0)).astype(np.int8)
    return GalaxyCatalogue(cols, members, attrs)


#: bytes per particle of the in-memory galaxy finder with its haloes (the snapshot's arrays,
#: the trees of all matter and of the gas)
IN_MEMORY_BYTES = 650
#: bytes per galaxy particle held in memory (positions, masses, velocities, the slide's tree
#: and moved positions, gas fields)
GALAXY_PARTICLE_BYTES = 400
#: bytes per particle of one unbinding tile (record, tree, wrapped copy)
UNBIND_TILE_BYTES = 220


def find_galaxies_file(path, tau: float | None = None, min_members: int = 16, haloes=None,
                       n_smooth: int = N_SMOOTH, max_steps: int = 300, theta: float = THETA,
                       unbind_fraction: float = UNBIND_FRACTION, h_max: float | None = None,
                       max_memory_mb: float | None = None, scratch_dir: str | None = None,
                       tiles: int | None = None) -> GalaxyCatalogue:
    """:func:`find_galaxies` of snapshot file ``path`` within ``max_memory_mb`` MiB: in memory when
    the snapshot fits, otherwise with the galaxy particles (stars and cold dense gas, selected
    by a streamed pass over the gas) in memory and the unbinding's background and the gas
    around each galaxy gathered tile by tile (:mod:`pesph.analysis.tiles`, buffer: the largest
    background radius 2 r_group + 2 tau). The same galaxies as in memory (members, masses;
    the gas sums around them to round-off). When the galaxy particles alone exceed the bound,
    a one-line InputError names the least ``--max-memory`` (they are not tiled)."""
    from pesph.analysis import tiles as T
    from pesph.analysis.snapshot_data import load_snapshot, read_header
    from pesph.errors import InputError

    path = str(path)
    hd = read_header(path)
    n_all = sum(hd.counts.values())
    budget = T.memory_bytes(max_memory_mb)
    if tiles is None and n_all * IN_MEMORY_BYTES <= budget:
        return find_galaxies(load_snapshot(path, max_memory_mb=max_memory_mb), tau, min_members,
                             haloes, n_smooth, max_steps, theta, unbind_fraction, h_max)
    box, a = hd.box, hd.a
    if tau is None:
        if hd.counts["dm"] == 0:
            raise ValueError(f"{path}: give tau (no dark matter to set the default)")
        tau = 0.04 * box / hd.counts["dm"] ** (1.0 / 3.0)
    # 1. the galaxy particles: a streamed pass over the gas, then the stars
    parts = {k: [] for k in ("pos", "mass", "vel", "row", "ids", "ism", "sfr", "oxygen")}
    gas_mass = star_mass = 0.0
    has = {"sfr": None, "oxygen": None}
    bar = T.Progress(f"galaxy particles of {path}", n_all)
    for a0, s in T.snapshot_chunks(path, "gas", hd.counts["gas"], max_memory_mb):
        g = s.gas
        gas_mass += g.mass.sum()
        sel = np.flatnonzero(galaxy_gas(g))
        for key in ("sfr", "oxygen"):
            has[key] = key in g.extra
        parts["pos"].append(g.pos[sel])
        parts["mass"].append(g.mass[sel])
        parts["vel"].append(g.vel[sel])
        parts["row"].append(a0 + sel)
        parts["ids"].append(g.ids[sel])
        parts["ism"].append(is_ism(g)[sel])
        parts["sfr"].append(g.extra.get("sfr", np.zeros(len(g)))[sel])
        parts["oxygen"].append(g.extra["oxygen"][sel] if "oxygen" in g.extra else np.zeros(len(sel)))
        bar.update(a0 + len(g))
    stars = load_snapshot(path, kinds=("stars",), max_memory_mb=max_memory_mb).stars
    bar.close()
    star_mass = stars.mass.sum()
    cat_ = {k: np.concatenate(v) if v else np.zeros(0) for k, v in parts.items()}
    n_gal = len(cat_["mass"]) + len(stars)
    if n_gal * GALAXY_PARTICLE_BYTES > budget:
        need = math.ceil(n_gal * GALAXY_PARTICLE_BYTES / 2**20)
        raise InputError(f"--max-memory {budget / 2**20:g} MiB cannot hold the {n_gal} galaxy "
                         f"particles (stars and cold dense gas) of {path}; give --max-memory "
                         f"{need} or more")
    ng = len(cat_["mass"])
    pos = np.concatenate([cat_["pos"].reshape(-1, 3), stars.pos])
    mass = np.concatenate([cat_["mass"], stars.mass])
    vel = np.concatenate([cat_["vel"].reshape(-1, 3), stars.vel])
    is_gas = np.r_[np.ones(ng, bool), np.zeros(len(stars), bool)]
    src = np.r_[np.arange(ng), np.arange(len(stars))]
    info = _GasInfo(cat_["mass"], cat_["ism"].astype(bool), cat_["sfr"],
                    cat_["oxygen"] if has["oxygen"] else None, cat_["row"].astype(np.int64),
                    cat_["ids"].astype(np.int64), stars.ids)
    attrs = _attrs(hd, tau, min_members, n_smooth, theta, unbind_fraction, h_max,
                   bool(has["oxygen"]), bool(has["sfr"]))
    m_gas0 = (gas_mass + star_mass) / max(hd.counts["dm"], 1)
    if len(pos) == 0:
        return _catalogue([], hd, pos, mass, vel, is_gas, src, haloes, attrs, info, None, m_gas0)
    groups = _groups(pos, mass, box, tau, min_members, n_smooth, max_steps, h_max)
    all_index = np.r_[cat_["row"].astype(np.int64),
                      hd.counts["gas"] + hd.counts["dm"] + np.arange(len(stars))]
    bound, near, n_evals, n_tiles = _unbind_on_tiles(path, hd, pos, mass, vel, all_index, groups,
                                                     tau, min_members, theta, unbind_fraction,
                                                     info, max_memory_mb, scratch_dir, tiles)
    attrs["potential_evaluations"] = n_evals
    attrs["n_groups_before_unbinding"] = len(groups)
    attrs["tiles"] = n_tiles
    return _catalogue(bound, hd, pos, mass, vel, is_gas, src, haloes, attrs, info,
                      lambda i, c, r: near[i], m_gas0)


def _unbind_on_tiles(path, hd, pos, mass, vel, all_index, groups, tau, min_members, theta,
                     fraction, info, max_memory_mb, scratch_dir, tiles):
    """:func:`unbind` with the background of each group from the tile holding its centre, and
    the (cold, hot) non-ISM gas within the outermost bound member of each bound group.
    Returns (bound groups in group order, their (cold, hot) sums, evaluations, tiles per side)."""
    from pesph.analysis import tiles as T

    box, a = hd.box, hd.a
    if not groups:
        return [], [], 0, 0
    kinds = [k for k in ("gas", "dm", "stars") if hd.counts[k]]
    centres, radii = zip(*(_region_radius(pos, mass, g, box, tau) for g in groups))
    centres, radii = np.array(centres).reshape(-1, 3), np.array(radii)
    hists = T.position_histograms(path, hd, kinds, max_memory_mb)
    grid = (T.TileGrid(box, int(tiles), float(radii.max())) if tiles is not None else
            T.choose_tiles(sum(hists.values()), box, float(radii.max()), UNBIND_TILE_BYTES,
                           max_memory_mb, f"the galaxies of {path}"))
    fields = [("mass", np.float64), ("T", np.float64), ("gas", np.uint8)]
    gpos, gvel, gmass = (np.ascontiguousarray(x, dtype=np.float64) for x in (pos, vel, mass))
    hubble = hd.hubble() / 1e3
    gas_rows = info.rows                      # sorted: the gas galaxy particles' rows
    ism_rows = gas_rows[info.ism]
    out, near, n_evals = {}, {}, 0
    with T.scratch(scratch_dir) as tmp:
        spill = T.Spill(tmp, T.record_dtype(fields), "bg")

        def fill(rec, kind, s, k):
            if kind == "gas":
                rec["T"], rec["gas"] = k.extra["T"], 1

        def records():
            return T.kind_records(path, hd, kinds, spill.dtype, max_memory_mb, fill)

        T.bin_records(grid, spill, records(), T.Progress(
            f"particles of {path} to {grid.count} tiles", sum(hd.counts[k] for k in kinds)),
            max_memory_mb)
        where = grid.flat(grid.own(T.wrap(centres, box)))
        bar = T.Progress(f"unbinding of the galaxies of {path}", len(groups))
        done = 0
        for t in np.unique(where):
            rec = spill.read(t)
            rec = rec[np.argsort(rec["row"], kind="stable")]
            wrapped = np.ascontiguousarray(T.wrap(rec["pos"], box))
            tree = cKDTree(wrapped, boxsize=box)
            mine = np.flatnonzero(where == t)
            regions = []
            for gi in mine:
                region = np.sort(np.asarray(tree.query_ball_point(np.mod(centres[gi], box),
                                                                  radii[gi]), dtype=np.int64))
                keep = ~np.isin(rec["row"][region], all_index[groups[gi]], assume_unique=True)
                regions.append(region[keep])
            start = 0
            while start < len(mine):           # batches of at most BATCH_ENTRIES background rows
                stop, entries = start, 0
                while stop < len(mine) and (stop == start or entries < BATCH_ENTRIES):
                    entries += len(regions[stop])
                    stop += 1
                got, ev = _unbind_batch(gpos, gvel, gmass, [groups[gi] for gi in mine[start:stop]],
                                        regions[start:stop], wrapped,
                                        np.ascontiguousarray(rec["mass"]), box, a, hubble, tau,
                                        theta, fraction, min_members)
                n_evals += ev
                for gi, g in zip(mine[start:stop], got):
                    if g is not None:
                        out[gi] = g
                start = stop
            # gas around the bound groups (non-ISM: ISM gas is flagged by row)
            is_gas = rec["gas"] > 0
            gidx = np.flatnonzero(is_gas)
            gas_ism = np.isin(rec["row"][gidx], ism_rows)
            gtree = cKDTree(wrapped[gidx], boxsize=box) if len(gidx) else None
            for gi in mine:
                if gi not in out or gtree is None:
                    continue
                g = out[gi]
                c = _centre(pos[g], mass[g], box)
                r_max = np.max(np.linalg.norm(periodic_offset(pos[g], c, box), axis=1))
                nb = np.asarray(gtree.query_ball_point(c, max(r_max, 1e-12)), dtype=np.int64)
                nb = nb[~gas_ism[nb]]
                cold = rec["T"][gidx[nb]] < T_PHASE
                near[gi] = (rec["mass"][gidx[nb[cold]]].sum(), rec["mass"][gidx[nb[~cold]]].sum())
            done += len(mine)
            bar.update(done)
            del rec, wrapped, tree, regions
            T.release_memory()
        bar.close()
    order = sorted(out)
    return [out[g] for g in order], [near.get(g, (0.0, 0.0)) for g in order], n_evals, grid.n

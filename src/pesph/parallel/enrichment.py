"""Star-to-gas returns across domains: the delayed SNIa and AGB mass and metals of the star
particles (Oppenheimer & Davé 2008 §2.3, as Huang et al. 2019 §4.1 use them) moved to each
star's ``n_ngb`` nearest gas particles when those may live on other ranks.

On one rank the C++ module ``enrichment`` (cpp/src/subgrid/enrichment.cpp) does the move in
its after_step; in a run across domains (``Engine.distributed``) it calls the exchange there
(stage ``enrichment_returns``), and :func:`return_to_gas` does the same move, collectively, at
the same point of the step (the ghosts are gone by then: only each rank's own particles take
part; the modules after it, e.g. the winds' launches, see the masses the serial run has). The
result is the serial one to round-off:

1. each rank finds, for its stars with a pending return, the ``n_ngb + 1`` nearest of its own
   gas particles (``scipy.spatial.cKDTree``, periodic); the distance ``r_b`` of the last one is
   an upper bound of the global ``(n_ngb + 1)``-th neighbour distance (capped at half the box, as
   the serial search is);
2. the stars go to the domains whose cubes lie within ``r_b`` (``export_targets``), which
   answer with their gas within ``r_b``; with the owner's own gas within ``r_b`` these hold the
   global ``n_ngb + 1`` nearest;
3. the owner of the star orders the candidates by distance (ties by particle ID), takes the
   ``n_ngb`` nearest, sets H = (r_{n_ngb} + r_{n_ngb+1}) / 2 and the normalised kernel weights
   w_j = W(r_j / H) / sum W, as ``Engine::nearest_gas_weights`` does (cpp/src/subgrid/
   neighbours.cpp);
4. the deposits dm_j = w_j dM, w_j dM_el and the star's velocities go to the gas owners, which
   mix them in mass-weighted, X_el <- (m X_el + w dM_el) / (m + dm) and the same for the
   velocities (``Engine.enrichment_deposit``, the serial module's own mixing), so mass, momentum
   and every element are conserved to round-off;
5. the star loses sum_j dm_j and its pending fields are zeroed.

Units: code units throughout, comoving positions in comoving runs (the mass transfer is the same
in comoving and physical coordinates).
"""

from __future__ import annotations

import numpy as np

from pesph.parallel.comm import is_serial
from pesph.parallel.exchange import alltoallv
from pesph.parallel.ghosts import export_targets

#: the mass fractions mixed into the gas (H, He, C, O, Si, Fe, Z; cpp/src/subgrid/enrichment.cpp)
ABUNDANCES = ("ElementAbundance/Hydrogen", "ElementAbundance/Helium", "ElementAbundance/Carbon",
              "ElementAbundance/Oxygen", "ElementAbundance/Silicon", "ElementAbundance/Iron",
              "Metallicity")
PENDING = ("EnrichmentPending/Helium", "EnrichmentPending/Carbon", "EnrichmentPending/Oxygen",
           "EnrichmentPending/Silicon", "EnrichmentPending/Iron", "EnrichmentPending/Metals")
PENDING_MASS = "EnrichmentPendingMass"


def _tree(pos, box):
    from scipy.spatial import cKDTree

    if box is None:
        return cKDTree(pos), pos
    wrapped = np.mod(pos, box)
    wrapped[wrapped >= box] = 0.0  # np.mod can round up to box itself
    return cKDTree(wrapped, boxsize=box), wrapped


def _separation2(a, b, box):
    d = a - b
    if box is not None:
        d -= box * np.round(d / box)
    return np.einsum("ij,ij->i", d, d)


def _candidates(tree, gas_pos, gas_ids, centres, radii, box):
    """(centre index, squared distance, gas ID, index into gas_pos) of every gas particle within
    radii[k] of centres[k] (periodic minimum image; radii widened by 1e-12 so that the particle
    that set a radius is in its list), in centre order."""
    if len(centres) == 0:
        z = np.zeros(0)
        return z.astype(np.int64), z, z.astype(np.uint64), z.astype(np.int64)
    c = np.mod(centres, box) if box is not None else centres
    radii = np.minimum(radii, np.finfo(float).max / 4) * (1.0 + 1e-12)
    lists = tree.query_ball_point(c, radii)
    k = np.repeat(np.arange(len(centres)), [len(x) for x in lists]).astype(np.int64)
    rows = np.concatenate([np.asarray(x, dtype=np.int64) for x in lists]) if len(k) else \
        np.zeros(0, dtype=np.int64)
    r2 = _separation2(gas_pos[rows], centres[k], box)
    keep = r2 <= radii[k] ** 2
    return k[keep], r2[keep], gas_ids[rows][keep], rows[keep]


def return_to_gas(comm, engine, decomposition, box_size: float | None, n_ngb: int,
                  kernel: str) -> dict:
    """Move the pending returns of this rank's stars to their nearest gas over all ranks
    (module docstring). Collective: every rank calls it in every step. Returns this rank's
    ``{"sources": stars that gave, "mass": code mass moved}``."""
    from pesph import _engine

    rank = 0 if is_serial(comm) else comm.Get_rank()
    size = 1 if is_serial(comm) else comm.Get_size()
    typ = np.asarray(engine.type)
    pend_m = np.asarray(engine.field(PENDING_MASS))
    stars = np.flatnonzero((typ != 0) & (pend_m > 0.0))
    n_any = len(stars) if size == 1 else comm.allreduce(len(stars))
    if n_any == 0:
        return {"sources": 0, "mass": 0.0}
    gas = np.flatnonzero(typ == 0)
    n_gas = len(gas) if size == 1 else comm.allreduce(len(gas))
    pos = np.asarray(engine.pos)
    ids = np.asarray(engine.ids)
    box = box_size
    r_limit = 0.5 * box if box is not None else np.inf
    tree, gas_pos = _tree(pos[gas], box)
    gas_ids = ids[gas]
    star_pos = pos[stars]
    # 1. a bound on each star's (n_ngb + 1)-th neighbour distance from this rank's gas
    want = min(n_ngb, n_gas)
    k_local = min(want + 1, len(gas))
    bound = np.full(len(stars), r_limit)
    if k_local > 0 and len(stars):
        q = np.mod(star_pos, box) if box is not None else star_pos
        d, _ = tree.query(q, k=[k_local])
        if k_local == want + 1:
            bound = np.minimum(d[:, 0], r_limit)
    # 2. the stars to the domains within reach; their gas within reach comes back
    reach = np.where(np.isfinite(bound), bound, np.finfo(float).max / 4)
    idx, dest = export_targets(np.mod(star_pos, box) if box is not None else star_pos, reach,
                               decomposition, rank, box)
    idx, dest = np.asarray(idx, dtype=np.int64), np.asarray(dest, dtype=np.int64)
    asked = alltoallv(comm, {"pos": star_pos[idx], "r": bound[idx],
                             "star": idx.astype(np.int64),
                             "from": np.full(len(idx), rank, np.int64)}, dest, "enrichment")
    k, r2, gid, row = _candidates(tree, gas_pos, gas_ids, asked["pos"], asked["r"], box)
    back = alltoallv(comm, {"star": asked["star"][k], "r2": r2, "gid": gid, "row": gas[row],
                            "owner": np.full(len(k), rank, np.int64)}, asked["from"][k],
                     "enrichment")
    k0, r20, gid0, row0 = _candidates(tree, gas_pos, gas_ids, star_pos, bound, box)
    cand_star = np.concatenate([k0, back["star"]])
    cand_r2 = np.concatenate([r20, back["r2"]])
    cand_id = np.concatenate([gid0, back["gid"]])
    cand_row = np.concatenate([gas[row0], back["row"]])  # engine rows on the owner
    cand_owner = np.concatenate([np.full(len(k0), rank, np.int64), back["owner"]])
    # 3. per star: the n_ngb nearest (ties by ID), H and the normalised kernel weights
    order = np.lexsort((cand_id, cand_r2, cand_star))
    cand_star, cand_r2 = cand_star[order], cand_r2[order]
    cand_row, cand_owner = cand_row[order], cand_owner[order]
    start = np.searchsorted(cand_star, np.arange(len(stars) + 1))
    pick, weight = [], []
    given_by = np.zeros(len(stars), dtype=bool)
    for s in range(len(stars)):
        a, b = int(start[s]), int(start[s + 1])
        m = min(want, b - a)
        if m == 0:
            continue  # no gas at all: the pending return waits
        r = np.sqrt(cand_r2[a:b])
        r_last = r[m - 1]
        r_next = r[m] if m < b - a else 1.5 * r_last
        H = 0.5 * (r_last + r_next)
        if not H > r_last:
            H = r_last * (1.0 + 1e-12) + 1e-300
        w = np.asarray(_engine.kernel_w(kernel, list(r[:m] / H)))
        pick.append(np.arange(a, a + m))
        weight.append(w / w.sum())
        given_by[s] = True
    pick = np.concatenate(pick) if pick else np.zeros(0, dtype=np.int64)
    weight = np.concatenate(weight) if weight else np.zeros(0)
    src = stars[cand_star[pick]]  # the giving star's row, per deposit
    dM = pend_m[src]
    d_el = np.empty((len(pick), len(ABUNDANCES)))
    for c, name in enumerate(PENDING):
        d_el[:, c + 1] = np.asarray(engine.field(name))[src]
    d_el[:, 0] = dM - d_el[:, 1] - d_el[:, -1]  # hydrogen: the rest of the ejecta
    dm = weight * dM
    vel, vpred = np.asarray(engine.vel_kicked), np.asarray(engine.vel)
    if len(vel) != len(vpred):
        vel = vpred
    # 4. the deposits to the gas owners, mixed in mass-weighted in C++ (enrichment_deposit), in
    # the order they arrive: by source rank, then by star, then nearest first
    got = alltoallv(comm, {"row": cand_row[pick].astype(np.uint32), "dm": dm,
                           "del": weight[:, None] * d_el, "v": vel[src], "vpred": vpred[src]},
                    cand_owner[pick], "enrichment")
    engine.enrichment_deposit(got["row"], got["dm"], got["del"].reshape(-1),
                              got["v"].reshape(-1), got["vpred"].reshape(-1))
    # 5. the stars give what their gas received
    out = np.bincount(cand_star[pick], weights=dm, minlength=len(stars))
    gave = stars[given_by]
    engine.take_mass(gave.astype(np.uint32), out[given_by])
    pend_m[gave] = 0.0
    for name in PENDING:
        np.asarray(engine.field(name))[gave] = 0.0
    return {"sources": int(given_by.sum()), "mass": float(out.sum())}


__all__ = ["return_to_gas"]

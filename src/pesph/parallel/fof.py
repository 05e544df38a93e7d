"""Distributed friends-of-friends, identical in its groups to the serial
:func:`pesph.analysis.fof.friends_of_friends` (Davis et al. 1985).

1. The particles (any distribution over the ranks) are sent to the domains of a count-balanced
   Morton decomposition (:mod:`pesph.parallel.decomposition`).
2. Each rank imports the *boundary* particles of other domains: those within one linking length of
   its cubes (:func:`pesph.parallel.ghosts.export_targets`). A pair of friends on different ranks
   is then seen by both ranks, so every link of the friendship graph is found on some rank.
3. Local FoF (cKDTree pairs + connected components) over own + imported particles.
4. Components are merged across ranks by label propagation of the smallest particle ID (a
   distributed union-find by minimum label): each rank sends, for every imported particle, the
   smallest ID of its local component to the particle's owner, and owners send the smallest ID of
   their components back to the ranks that imported their particles, until no label changes
   anywhere (at most the number of domains a group spans, plus one, rounds).
5. Group properties are summed per label on the rank ``label % size`` and gathered; every rank
   returns the same catalogue, and each particle's group is sent back to the rank it came from.

The group label is the smallest particle ID of the group; the centre of mass is computed relative
to that particle (minimum image), exact for groups smaller than half the box as in the serial
code.
"""

from __future__ import annotations

import numpy as np
from pesph.analysis.fof import GroupCatalogue, fof_labels
from pesph.parallel.comm import allreduce_array, is_serial
from pesph.parallel.decomposition import decompose
from pesph.parallel.exchange import alltoallv
from pesph.parallel.ghosts import export_targets


def distributed_fof(comm, pos, ids, box_size: float | None, linking_length: float | None = None,
                    b: float = 0.2, mass=None, vel=None, min_members: int = 20,
                    n_total: int | None = None):
    """FoF over the particles of every rank. Collective.

    Returns ``(catalogue, group_id)``: the :class:`~pesph.analysis.fof.GroupCatalogue` (the same on
    every rank, groups by decreasing mass, ties by smallest member ID; ``members`` holds each
    group's particle IDs, not indices) and, for this rank's input particles, the index of their
    group in the catalogue (-1 outside kept groups). ``ids`` must be unique over all ranks.
    """
    rank = 0 if is_serial(comm) else comm.Get_rank()
    size = 1 if is_serial(comm) else comm.Get_size()
    pos = np.asarray(pos, dtype=np.float64).reshape(-1, 3)
    ids = np.asarray(ids, dtype=np.uint64)
    n_local = len(pos)
    n_all = int(allreduce_array(comm, np.array([n_local], dtype=np.int64))[0])
    if linking_length is None:
        if box_size is None:
            raise ValueError("give linking_length for a non-periodic set")
        linking_length = b * (box_size**3 / (n_all if n_total is None else n_total)) ** (1.0 / 3.0)
    m = np.ones(n_local) if mass is None else np.broadcast_to(np.asarray(mass, float), (n_local,))
    v = np.zeros((n_local, 3)) if vel is None else np.asarray(vel, dtype=np.float64).reshape(-1, 3)

    mine, label, ref, comp, pi, n_own = _linked(comm, pos, ids, m, v, box_size, linking_length)

    # 5. Group sums per label on rank label % size, then gathered everywhere.
    lab_own = label[comp[:n_own]]
    d = mine["pos"] - ref[comp[:n_own]]
    if box_size is not None:
        d = (d + 0.5 * box_size) % box_size - 0.5 * box_size
    keys, inv = np.unique(lab_own, return_inverse=True)
    part = {"label": keys, "count": np.bincount(inv, minlength=len(keys)).astype(np.int64),
            "mass": np.bincount(inv, weights=mine["m"], minlength=len(keys)),
            "ref": ref[comp[:n_own]][np.unique(inv, return_index=True)[1]]}
    for k in range(3):
        part[f"md{k}"] = np.bincount(inv, weights=mine["m"] * d[:, k], minlength=len(keys))
        part[f"mv{k}"] = np.bincount(inv, weights=mine["m"] * mine["v"][:, k], minlength=len(keys))
    got = alltoallv(comm, part, (keys % np.uint64(size)).astype(np.int64), purpose="fof")
    k2, inv2 = np.unique(got["label"], return_inverse=True)
    tot = {name: np.bincount(inv2, weights=got[name], minlength=len(k2))
           for name in ("count", "mass", "md0", "md1", "md2", "mv0", "mv1", "mv2")}
    ref2 = got["ref"][np.unique(inv2, return_index=True)[1]] if len(k2) else np.zeros((0, 3))
    keep = tot["count"] >= min_members
    groups = {"label": k2[keep], "count": tot["count"][keep].astype(np.int64),
              "mass": tot["mass"][keep], "ref": ref2[keep],
              "md": np.stack([tot[f"md{k}"][keep] for k in range(3)], 1).reshape(-1, 3),
              "mv": np.stack([tot[f"mv{k}"][keep] for k in range(3)], 1).reshape(-1, 3)}
    groups = _gather(comm, groups)
    o = np.lexsort((groups["label"], -groups["mass"]))
    groups = {k: val[o] for k, val in groups.items()}
    com = groups["ref"] + groups["md"] / groups["mass"][:, None]
    if box_size is not None:
        com = np.mod(com, box_size)
    velocity = groups["mv"] / groups["mass"][:, None] if vel is not None else None

    # Each own particle's group index, returned to the rank it came from; members by ID.
    by_label = np.argsort(groups["label"])
    at = np.searchsorted(groups["label"], lab_own, sorter=by_label)
    at = np.minimum(at, max(len(by_label) - 1, 0))
    gid_own = np.full(n_own, -1, dtype=np.int64)
    if len(by_label):
        hit = groups["label"][by_label[at]] == lab_own
        gid_own[hit] = by_label[at[hit]]
    home = alltoallv(comm, {"gid": gid_own, "idx": mine["origin"][:, 1], "ids": mine["ids"]},
                     mine["origin"][:, 0], purpose="fof")
    group_id = np.full(n_local, -1, dtype=np.int64)
    group_id[home["idx"]] = home["gid"]
    members = _members(comm, home["ids"], home["gid"], len(groups["label"]))
    cat = GroupCatalogue(groups["mass"], groups["count"], com.reshape(-1, 3),
                         None if velocity is None else velocity.reshape(-1, 3), members, group_id,
                         float(linking_length))
    return cat, group_id


def _linked(comm, pos, ids, m, v, box_size, linking_length):
    """Steps 1-4 of :func:`distributed_fof`: the particles on count-balanced domains (``mine``,
    with their origin rank and index), the boundary particles imported, local components and
    their labels (the smallest member ID, with that member's position ``ref``) propagated over
    the ranks. Returns (mine, label, ref, comp, pi, n_own)."""
    rank = 0 if is_serial(comm) else comm.Get_rank()
    size = 1 if is_serial(comm) else comm.Get_size()
    n_local = len(pos)
    # 1. Domains (balanced by count) and the particles moved to them.
    if box_size is not None:
        pos = np.mod(pos, box_size)
        pos[pos >= box_size] = 0.0
        lower, side = np.zeros(3), float(box_size)
    else:
        lo = allreduce_array(comm, pos.min(axis=0) if n_local else np.full(3, np.inf), "min")
        hi = allreduce_array(comm, pos.max(axis=0) if n_local else np.full(3, -np.inf), "max")
        lower, side = lo, float((hi - lo).max()) * (1 + 1e-9) or 1.0
    dec = decompose(comm, pos, lower, side, n_domains=size, memory_cap=1.0 + 1e-9)
    dest = dec.domain_of_positions(pos)
    mine = alltoallv(comm, {"pos": pos, "ids": ids, "m": m, "v": v,
                            "origin": np.stack([np.full(n_local, rank), np.arange(n_local)], 1)},
                     dest, purpose="fof")
    n_own = len(mine["ids"])

    # 2. Boundary particles of the other domains within one linking length.
    pi, pd = export_targets(mine["pos"], linking_length, dec, rank, box_size)
    ghosts = alltoallv(comm, {"pos": mine["pos"][pi], "ids": mine["ids"][pi],
                              "owner": np.full(len(pi), rank, dtype=np.int64)}, pd, purpose="fof")
    allpos = np.concatenate([mine["pos"], ghosts["pos"]])
    allid = np.concatenate([mine["ids"], ghosts["ids"]])

    # 3. Local components; label = smallest ID in the component, with that particle's position.
    comp = fof_labels(allpos, box_size, linking_length)
    ncomp = int(comp.max()) + 1 if len(comp) else 0
    label = np.full(ncomp, np.iinfo(np.uint64).max, dtype=np.uint64)
    np.minimum.at(label, comp, allid)
    ref = np.zeros((ncomp, 3))
    is_min = allid == label[comp]
    ref[comp[is_min]] = allpos[is_min]

    # 4. Label propagation across ranks until nothing changes.
    own_order = np.argsort(mine["ids"])
    gcomp = comp[n_own:]
    while True:
        # ghost -> owner
        back = alltoallv(comm, {"ids": ghosts["ids"], "label": label[gcomp], "ref": ref[gcomp]},
                         ghosts["owner"], purpose="fof")
        changed = _lower_labels(label, ref, comp, own_order, mine["ids"], back)
        # owner -> importers
        out = alltoallv(comm, {"ids": mine["ids"][pi], "label": label[comp[pi]],
                               "ref": ref[comp[pi]]}, pd, purpose="fof")
        # arrival order equals the ghosts' order (same sources, same per-source order)
        better = out["label"] < label[gcomp]
        if better.any():
            cg = gcomp[better]
            lab, rf = out["label"][better], out["ref"][better]
            o = np.lexsort((lab, cg))
            cg, lab, rf = cg[o], lab[o], rf[o]
            first = np.concatenate([[True], cg[1:] != cg[:-1]])
            upd = lab[first] < label[cg[first]]
            label[cg[first][upd]] = lab[first][upd]
            ref[cg[first][upd]] = rf[first][upd]
            changed += int(upd.sum())
        if int(allreduce_array(comm, np.array([changed], dtype=np.int64))[0]) == 0:
            break

    return mine, label, ref, comp, pi, n_own


def group_masses(comm, pos, ids, mass, box_size: float | None, linking_length: float):
    """Per particle of this rank (input order), the total mass of its friends-of-friends group
    over all ranks, a lone particle its own mass: the ``group_mass`` of the serial
    ``Engine.friends_of_friends`` (cpp/src/subgrid/fof.cpp), for the on-the-fly galaxy masses of
    the winds (Huang et al. 2019 eq. 26) across domains. Only the sums travel: no catalogue.
    Collective; ``ids`` unique over the ranks; linking length in the units of ``pos``.
    ``mass`` of shape (n, k) gives k sums per particle from one find (e.g. the total and the
    baryonic mass of each group), shape (n, k)."""
    rank = 0 if is_serial(comm) else comm.Get_rank()
    size = 1 if is_serial(comm) else comm.Get_size()
    pos = np.asarray(pos, dtype=np.float64).reshape(-1, 3)
    n_local = len(pos)
    shape = np.shape(mass)
    m = np.asarray(mass, dtype=np.float64).reshape(n_local, -1)
    mine, label, _, comp, _, n_own = _linked(comm, pos, np.asarray(ids, dtype=np.uint64), m,
                                             np.zeros((n_local, 3)), box_size, linking_length)
    keys, inv = np.unique(label[comp[:n_own]], return_inverse=True)

    def sums(index, weights, n):  # per column, in particle order (as the serial find sums)
        return np.stack([np.bincount(index, weights=weights[:, c], minlength=n)
                         for c in range(m.shape[1])], axis=1)

    part = sums(inv, mine["m"], len(keys))
    # each label's partial sums to rank label % size, the totals back to the senders
    got = alltoallv(comm, {"label": keys, "mass": part,
                           "from": np.full(len(keys), rank, dtype=np.int64)},
                    (keys % np.uint64(size)).astype(np.int64), purpose="fof")
    k2, inv2 = np.unique(got["label"], return_inverse=True)
    total = sums(inv2, got["mass"], len(k2))
    back = alltoallv(comm, {"label": got["label"], "mass": total[inv2]}, got["from"],
                     purpose="fof")
    o = np.argsort(back["label"])
    of_key = back["mass"][o][np.searchsorted(back["label"][o], keys)] if len(keys) else part
    home = alltoallv(comm, {"gm": of_key[inv], "idx": mine["origin"][:, 1]},
                     mine["origin"][:, 0], purpose="fof")
    out = np.empty((n_local, m.shape[1]))
    out[home["idx"]] = home["gm"]
    return out.reshape(shape)


def _lower_labels(label, ref, comp, own_order, own_ids, back) -> int:
    """Lower the labels of own components from what importers report; returns how many fell."""
    if len(back["ids"]) == 0:
        return 0
    loc = own_order[np.searchsorted(own_ids, back["ids"], sorter=own_order)]
    c = comp[loc]
    o = np.lexsort((back["label"], c))
    c, lab, rf = c[o], back["label"][o], back["ref"][o]
    first = np.concatenate([[True], c[1:] != c[:-1]])
    c, lab, rf = c[first], lab[first], rf[first]
    upd = lab < label[c]
    label[c[upd]] = lab[upd]
    ref[c[upd]] = rf[upd]
    return int(upd.sum())


def _gather(comm, arrays: dict) -> dict:
    if is_serial(comm):
        return arrays
    parts = comm.allgather(arrays)
    return {k: np.concatenate([p[k] for p in parts]) for k in arrays}


def _members(comm, ids, gid, n_groups):
    """The particle IDs of every group (sorted), the same on every rank."""
    sel = gid >= 0
    both = _gather(comm, {"ids": ids[sel], "gid": gid[sel]})
    o = np.lexsort((both["ids"], both["gid"]))
    ids_s, gid_s = both["ids"][o], both["gid"][o]
    bounds = np.searchsorted(gid_s, np.arange(n_groups + 1))
    return [ids_s[bounds[g]:bounds[g + 1]] for g in range(n_groups)]

"""Accretion modes (Huang et al. 2019 §5.3, Figs. 7-8; Kereš et al. 2005, 2009a; Oppenheimer et
al. 2010) from a run's outputs, by one of two methods; every result says which it used
(``method``).

**On-the-fly** (``method="on-the-fly"``, the default when the snapshots carry the tracking
module's accretion fields, :mod:`pesph.subgrid.tracking`): the engine found the galaxies at
every PM step (FoF groups of more than 64 initial gas masses of gas and stars, members
star-forming or cold and dense) and recorded per particle the time of its last accretion
(``AccretionTime``), the number of its accretions (``AccretionCount``) and H19's T_max of that
event (``AccretionMaximumTemperature``: the largest temperature since the previous accretion,
reset to zero at each accretion and frozen while star-forming, as H19 do). The events of an
interval between two outputs are the particles (gas or stars, which keep their gas particle's
fields) whose ``AccretionTime`` lies in it; their mass is the particle's mass at the later output
(a star's ``InitialMass``), so gas that formed stars in between is counted once. Modes:

* **wind** re-accretion: launched in a wind before the accretion (``WindLaunchTime`` <
  ``AccretionTime``; H19: "if an accreted particle has been launched as a wind particle
  previously");
* otherwise a particle's first accretion (``AccretionCount`` = 1) is **hot** if its T_max
  reached ``t_cut`` and **cold** if not;
* **other**: a later accretion without a wind (stripped gas; H19 omit it).

Each interval also has the rates at the resolution of the finds (``finds``: the distinct
accretion times in it). Only the last event of a particle is in a snapshot: a particle accreted
more than once within one interval counts once, as its last event (``repeat_events`` counts the
earlier ones, from ``AccretionCount``); outputs closer together lose fewer.

**Snapshots** (``method="snapshots"``, the fallback): an accretion event is a particle (gas
then, gas or star now; stars formed by conversion keep their gas particle's ID) that is a member
of a resolved SKID galaxy (``Resolved``: more than 64 initial gas particle masses) at an output
and was a member of no galaxy at the previous output. Its mass is its gas mass at the previous
output. Modes: **cold** / **hot** (pristine: never a galaxy member at any earlier output) by the
maximum past temperature ``MaximumTemperature`` below / at least ``t_cut``; **wind**
re-accretion (accreted before and launched in a wind since: a wind-launch time field); **other**
(re-accretion without a wind). ``MaximumTemperature`` is never reset, so the classification uses
it only at a particle's first accretion, where it equals H19's. Membership is "in no galaxy
before" rather than "not in this galaxy's progenitor", so gas moving between galaxies in mergers
is not counted; outputs far apart miss particles that enter and leave a galaxy between them.

H19 §5.3 use t_cut = 2.5e5 K; Kereš et al. (2005) used 10^5.5 K.
"""

from __future__ import annotations

import numpy as np

from pesph.errors import InputError

T_CUT_H19 = 2.5e5
MODES = ("cold", "hot", "wind", "other")
METHODS = ("auto", "on-the-fly", "snapshots")
#: the snapshot fields (Snapshot.extra keys, pesph.analysis.snapshot_data) of the on-the-fly method
ON_THE_FLY_KEYS = {"accretion_time": "AccretionTime", "accretion_count": "AccretionCount",
                   "accretion_tmax": "AccretionMaximumTemperature"}


def cosmic_time_gyr(snap, a=None):
    """Age of the universe [Gyr] at the snapshot (or at the scale factors ``a``, an array) for
    the snapshot's cosmology."""
    from pesph.cosmology.background import Cosmology
    from pesph.units import GYR, KPC

    c = Cosmology(Omega_m=snap.Omega_m, Omega_L=snap.Omega_L, Omega_b=snap.Omega_b, h=snap.h,
                  Omega_r=0.0)
    if a is None:
        t = float(c.cosmic_time(snap.a, h_scaled=False)[0])   # kpc / (km/s)
        return t * KPC / 1e5 / GYR
    return np.asarray(c.cosmic_time(np.asarray(a, dtype=float), h_scaled=False)) * KPC / 1e5 / GYR


def _member_ids(gal_cat, snap, resolved_only):
    """IDs of the galaxy members (gas and stars) and the index of their galaxy."""
    ids, gal = [], []
    for i, m in enumerate(gal_cat.members):
        if resolved_only and not gal_cat.columns["Resolved"][i]:
            continue
        x = np.r_[snap.gas.ids[m["gas"]], snap.stars.ids[m["stars"]]]
        ids.append(x)
        gal.append(np.full(len(x), i))
    if not ids:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    return np.concatenate(ids), np.concatenate(gal)


def has_on_the_fly_fields(snap) -> bool:
    """Whether the snapshot's gas carries the tracking module's accretion fields."""
    return all(k in snap.gas.extra for k in ON_THE_FLY_KEYS)


def classify_accretion(sequence, t_cut: float = T_CUT_H19, method: str = "auto") -> list[dict]:
    """Accretion by mode between consecutive outputs.

    Parameters
    ----------
    sequence
        ``[(snapshot, galaxy_catalogue, halo_catalogue_or_None), ...]`` in time order, or an
        iterable of them (a generator holds only two outputs at a time)
        (:func:`pesph.analysis.snapshot_data.load_snapshot`,
        :func:`pesph.analysis.galaxies.find_galaxies`).
    t_cut
        Cold/hot threshold on T_max [K].
    method
        ``"on-the-fly"`` (the engine's accretion fields), ``"snapshots"`` (galaxy membership at
        consecutive outputs) or ``"auto"``: on-the-fly when the first output has the fields.

    Returns one dict per interval: ``method``, redshift range, ``dt_gyr``, mass accreted per mode
    [Msun], ``rate`` per mode [Msun/yr], and per galaxy of the later output the mass per mode
    (``per_galaxy``, shape (n_galaxies, 4)); on-the-fly also ``events``, ``repeat_events`` and
    ``finds`` (the rates at each distinct accretion time of the interval).
    """
    if method not in METHODS:
        raise InputError(f"accretion method {method!r}: one of {', '.join(METHODS)}")
    items = iter(sequence)
    first = next(items, None)
    if first is None:
        raise InputError("accretion needs at least two outputs")
    if method == "auto":
        method = "on-the-fly" if has_on_the_fly_fields(first[0]) else "snapshots"
    step = _on_the_fly_interval if method == "on-the-fly" else _SnapshotMembership(first)
    out = []
    prev, last_find = first, None
    for nxt in items:
        (sp, _, _), (sn, gn, hn) = prev, nxt
        if sn.a <= sp.a:
            raise InputError(f"{sn.path}: not after {sp.path} (scale factors {sn.a:g} <= {sp.a:g})")
        dt = cosmic_time_gyr(sn) - cosmic_time_gyr(sp)
        if method == "on-the-fly":
            res, last_find = step(prev, nxt, t_cut, last_find)
        else:
            res = step(prev, nxt, t_cut)
        prev = nxt
        res.update({"method": method, "z_start": sp.z, "z_end": sn.z,
                    "z_mid": 1.0 / (0.5 * (sp.a + sn.a)) - 1.0, "dt_gyr": dt,
                    "rate": {m: v / (dt * 1e9) for m, v in res["mass"].items()},
                    "host_mvir": (hn.m_vir[gn.columns["HostHalo"]] * (gn.columns["HostHalo"] >= 0)
                                  if hn is not None else None)})
        out.append(res)
    if not out:
        raise InputError("accretion needs at least two outputs")
    return out


class _SnapshotMembership:
    """The snapshot method's intervals (module docstring): galaxy membership at consecutive
    outputs, T_max at the first accretion."""

    def __init__(self, first):
        s0, g0, _ = first
        _need_tmax(s0)
        self.ever = set(_member_ids(g0, s0, resolved_only=False)[0].tolist())

    def __call__(self, prev, nxt, t_cut):
        (sp, gp, _), (sn, gn, _) = prev, nxt
        _need_tmax(sn)
        prev_members, _ = _member_ids(gp, sp, resolved_only=False)
        now_ids, now_gal = _member_ids(gn, sn, resolved_only=True)
        # candidates: gas at the previous output, in no galaxy then, in a resolved galaxy now
        gas_prev = sp.gas.ids
        cand = np.isin(now_ids, gas_prev) & ~np.isin(now_ids, prev_members)
        ids, gal = now_ids[cand], now_gal[cand]
        order = np.argsort(gas_prev)
        mass_prev = sp.gas.mass[order[np.searchsorted(gas_prev, ids, sorter=order)]] if len(ids) \
            else np.zeros(0)
        tmax = _lookup(sn, ids, "tmax")
        wind = _lookup(sn, ids, "wind_time", missing=np.nan)
        pristine = ~np.isin(ids, np.fromiter(self.ever, dtype=np.int64, count=len(self.ever)))
        winded = np.isfinite(wind) & (wind > 0)
        mode = np.where(pristine, np.where(tmax >= t_cut, 1, 0), np.where(winded, 2, 3))
        per_gal = np.zeros((len(gn), 4))
        np.add.at(per_gal, (gal, mode), mass_prev)
        self.ever.update(_member_ids(gn, sn, resolved_only=False)[0].tolist())
        return {"mass": {m: float(mass_prev[mode == k].sum()) for k, m in enumerate(MODES)},
                "per_galaxy": per_gal, "has_wind_field": "wind_time" in sn.gas.extra}


def _on_the_fly_interval(prev, nxt, t_cut, last_find):
    """The on-the-fly method's interval (module docstring). ``last_find``: the latest accretion
    time of the previous intervals (the start of the first find's time span), or None."""
    (sp, _, _), (sn, gn, _) = prev, nxt
    kinds = [k for k in (sn.gas, sn.stars) if len(k)]
    for k, label in ((sn.gas, "PartType0"), (sn.stars, "PartType4")):
        missing = [name for key, name in ON_THE_FLY_KEYS.items() if len(k) and key not in k.extra]
        if missing:
            raise InputError(f"{sn.path}: {label} has no {', '.join(missing)} (run with "
                             "Tracking: {accretion: true}, or use the snapshot method)")

    def cat(key, default):
        return np.concatenate([k.extra[key] if key in k.extra else np.full(len(k), default)
                               for k in kinds]) if kinds else np.zeros(0)

    ids = np.concatenate([k.ids for k in kinds]) if kinds else np.zeros(0, np.int64)
    mass = np.concatenate([k.extra.get("initial_mass", k.mass) if k is sn.stars else k.mass
                           for k in kinds]) if kinds else np.zeros(0)
    at = cat("accretion_time", -1.0)
    sel = (at > sp.a) & (at <= sn.a)
    ids, mass, at = ids[sel], mass[sel], at[sel]
    count = cat("accretion_count", 0.0)[sel]
    tmax = cat("accretion_tmax", 0.0)[sel]
    wind = cat("wind_time", -1.0)[sel]
    winded = (wind > 0) & (wind < at)    # -1 (the engine) or 0: never launched
    mode = np.where(winded, 2, np.where(count <= 1, np.where(tmax >= t_cut, 1, 0), 3))
    # events before the last one of a particle in the interval (AccretionCount at both ends)
    count_prev = _lookup(sp, ids, "accretion_count", missing=np.nan)
    repeat = np.where(np.isfinite(count_prev), np.maximum(count - count_prev - 1, 0), 0)
    # per SKID galaxy of the later output that holds the particle
    member_ids, member_gal = _member_ids(gn, sn, resolved_only=False)
    per_gal = np.zeros((len(gn), 4))
    if len(member_ids) and len(ids):
        order = np.argsort(member_ids)
        pos = np.minimum(np.searchsorted(member_ids, ids, sorter=order), len(order) - 1)
        hit = member_ids[order[pos]] == ids
        np.add.at(per_gal, (member_gal[order[pos[hit]]], mode[hit]), mass[hit])
    # the rates at the finds: each distinct accretion time, over the time since the previous one
    a_find, inverse = np.unique(at, return_inverse=True)
    start = sp.a if last_find is None else last_find
    edges = cosmic_time_gyr(sn, np.r_[start, a_find]) if len(a_find) else np.zeros(1)
    dt_find = np.diff(edges)
    finds = {"a": a_find.tolist(), "dt_gyr": dt_find.tolist(), "mass": {}, "rate": {}}
    for k, m in enumerate(MODES):
        mk = np.bincount(inverse[mode == k], weights=mass[mode == k], minlength=len(a_find))
        finds["mass"][m] = mk.tolist()
        finds["rate"][m] = (mk / np.maximum(dt_find * 1e9, 1e-300)).tolist()
    res = {"mass": {m: float(mass[mode == k].sum()) for k, m in enumerate(MODES)},
           "per_galaxy": per_gal, "events": int(len(ids)), "repeat_events": int(repeat.sum()),
           "finds": finds, "has_wind_field": "wind_time" in sn.gas.extra}
    return res, (float(a_find[-1]) if len(a_find) else last_find)


def _need_tmax(snap) -> None:
    if "tmax" not in snap.gas.extra:
        raise InputError(f"{snap.path}: PartType0 has no MaximumTemperature (run with "
                         "Tracking: {enabled: true} to classify accretion modes)")


def _lookup(snap, ids, key, missing=0.0):
    """Field ``key`` of the particles ``ids`` (gas or star) at ``snap``."""
    out = np.full(len(ids), missing, dtype=float)
    for kind in (snap.gas, snap.stars):
        if key not in kind.extra or not len(kind):
            continue
        order = np.argsort(kind.ids)
        pos = np.searchsorted(kind.ids, ids, sorter=order)
        pos = np.minimum(pos, len(order) - 1)
        hit = kind.ids[order[pos]] == ids
        out[hit] = kind.extra[key][order[pos[hit]]]
    return out

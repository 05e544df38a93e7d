"""Grouped vs per-particle tree-gravity walk: walk time, interactions per particle and the 99th
percentile force error against a tight (theta = 0.1) per-particle walk, for a uniform cube, a
Plummer sphere and the periodic TreePM short range (docs/gravity.md, "Grouped walk").

Usage:
    PYTHONPATH=src .venv/bin/python benchmarks/bench_gravity_grouped.py [n=32] [threads=1]
"""
import sys, numpy as np
sys.path.insert(0, __import__('os').path.dirname(__file__))
from pesph import _engine
import bench_gravity as bg
_engine.set_num_threads(int(sys.argv[2]) if len(sys.argv)>2 else 1)
n=int(sys.argv[1]) if len(sys.argv)>1 else 32
N=n**3
for dist in ["uniform","plummer","treepm"]:
    pos = bg.plummer(N) if dist=="plummer" else bg.uniform(N)
    m = np.full(N, 1.0/N); eps = np.full(N, 0.02/n if dist!="plummer" else 1e-3)
    kw = dict(G=1.0)
    if dist=="treepm":
        kw.update(r_split=1.25/n, periodic=True, box=[1.0,1.0,1.0])
    for leaf in [16, 32]:
        res={}
        for grouped in [False, True]:
            bh=_engine.tree_gravity(pos,m,eps,theta=0.5,leaf_size=leaf,grouped=grouped,**kw)
            rel=_engine.tree_gravity(pos,m,eps,err_tol=0.005,acc_old=bh["acc"],leaf_size=leaf,grouped=grouped,**kw)
            res[grouped]=(bh,rel)
        # accuracy: grouped vs per-particle relative diff; and tight reference
        ref=_engine.tree_gravity(pos,m,eps,theta=0.1,leaf_size=leaf,grouped=False,**kw)["acc"]
        def err(a): 
            e=np.linalg.norm(a-ref,axis=1)/np.linalg.norm(ref,axis=1); return np.percentile(e,99)
        for g in [False,True]:
            bh,rel=res[g]
            print(f"{dist:8s} leaf={leaf} grouped={g!s:5s} BH walk {bh['t_walk']:.3f}s int/p {bh['interactions']/N:.0f} p99 {err(bh['acc']):.2e} | REL walk {rel['t_walk']:.3f}s int/p {rel['interactions']/N:.0f} p99 {err(rel['acc']):.2e}")

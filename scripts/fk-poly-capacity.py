#!/usr/bin/env python3
# How well a full polynomial of degree d in the rotation entries R12, R13, R22, R23 fits the
# three angles over the workspace cube (least squares, 10,500 samples; errors on the 0.9 x
# box): the capacity a PNN on the `rotation` inputs needs (docs/learned-fk-ii.md).
# Needs numpy (pip install numpy).
import numpy as np, itertools
rng=np.random.default_rng(1)
lim=np.pi/6
def R(t):
    tx,ty,tz=t.T
    cx,sx,cy,sy,cz,sz=np.cos(tx),np.sin(tx),np.cos(ty),np.sin(ty),np.cos(tz),np.sin(tz)
    R12=cz*sy*sx-sz*cx; R22=sz*sy*sx+cz*cx; R13=cz*sy*cx+sz*sx; R23=sz*sy*cx-cz*sx
    return np.stack([R12,R13,R22,R23],1)
def mono(X,d):
    n=X.shape[1]; cols=[np.ones(len(X))]
    for deg in range(1,d+1):
        for c in itertools.combinations_with_replacement(range(n),deg):
            cols.append(np.prod(X[:,list(c)],1))
    return np.stack(cols,1)
tr=rng.uniform(-lim,lim,(10500,3)); te=rng.uniform(-0.9*lim,0.9*lim,(5000,3))
Xtr,Xte=R(tr),R(te)
for d in [2,3,4,5,6,7]:
    A=mono(Xtr,d); B=mono(Xte,d)
    c,*_=np.linalg.lstsq(A,tr,rcond=None)
    e=np.abs(B@c-te)
    print(d,A.shape[1],"emax(0.9 box)",e.max(0),"rms",np.sqrt((e**2).mean(0)))

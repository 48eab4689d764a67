"""Research prototype (not part of sphframe): a summation-by-parts correction of the default
scheme's projection gradient, so that its divergence is right at a free surface.

The default's orthogonal projection uses B, the corrected gradient over 1/rho with the walls'
maps folded in; its divergence B^T M is not zero for a uniform velocity where the free surface
truncates the kernel (docs/method.md, "Its known defect"). This prototype replaces B, each step,
by B' = B + delta, delta the minimum-norm change of the rows that touch the surface band such
that

* rows: delta_i annihilates every linear function over its unknown neighbours (rows with no
  free-surface neighbour), or every linear function that vanishes at r_S, the centroid of the
  surface particles it touches (rows touching the surface): a tank at rest stays exact;
* columns (every unknown column those rows reach): the column sum sum_i m_i B'_ik is zero and
  the trace-free part of sum_i m_i (r_i - r_k) (x) B'_ik is zero, so the projection's
  divergence B'^T M is exact for uniform and linear velocities; next to a wall only the column
  sum's component along the wall is zero (the wall may take the flux into it).

The projection stays orthogonal, so it cannot add energy. Measured on 17 December 2026
(docs/validation.md), dx = 0.04 m unless stated: a block in free fall is exact at dx = 0.02 m
(vertical speeds spread 1e-6, |P| < 0.05 Pa; the default: 24 %, 5.9 kPa); the still tank stays
below 2e-8 m/s to 2 s; the standing wave's period is -2.4 % (default +25.2 %), but its
amplitude grows after 1.5 s; the dam break keeps E <= E0 and 0.71 E0 at 1.5 s (default 0.52).
scipy direct solves, 0.2-2 s a step.

    python bench/prototypes/sbp_projection.py          # the free-fall check

It patches ``PressureProjection._solve_orthogonal`` and ``PressureCorrection.__call__`` of the
installed ``sphframe_isph`` plugin for the process that imports it.
"""

import os

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla
import sphframe_isph.projection as pj
import sphframe_isph.steps as st
from sphframe_isph.projection import PressureProjection
LAM = float(os.environ.get("LAM", "1e-10"))
TRACEFREE = int(os.environ.get("TRACEFREE", "1"))
COLTOL = float(os.environ.get("COLTOL", "1e-3"))
WALLCOLS = int(os.environ.get("WALLCOLS", "2"))
STATS = {"steps": 0, "band": 0, "resid": 0.0}
DV = [None]

def _solve_orthogonal(self, p, pairs, corr, dt):
    nf, B = p.n_fluid, self.M
    self._assemble_orthogonal(p, pairs, corr, dt)
    nnz = B.indptr[-1]
    rows = np.repeat(np.arange(nf), np.diff(B.indptr[:nf + 1]))
    cols = B.indices[:nnz].copy()
    vals = B.values[:nnz].copy()
    # merge duplicate (row, col) entries (the wall maps fold several into one column)
    key = rows * nf + cols
    uk, inv = np.unique(key, return_inverse=True)
    R = uk // nf; C = uk % nf
    V = np.zeros((len(uk), vals.shape[1])); np.add.at(V, inv, vals)
    m = p.mass[:nf]; pos = p.position[:nf]
    unk = self.mask.astype(bool)
    keep = unk[C]
    R, C, V = R[keep], C[keep], V[keep]
    # column sums and tensors
    cs = np.zeros((nf, 2)); np.add.at(cs, C, m[R, None] * V[:, :2])
    d = pos[R] - pos[C]
    T = np.zeros((nf, 2, 2)); np.add.at(T, C, m[R, None, None] * d[:, :, None] * V[:, None, :2])
    scale = np.median(np.abs(T[unk, 0, 0]))
    cnt, idx = pairs[0], pairs[1]
    valid = np.arange(idx.shape[1])[None, :] < cnt[:nf, None]
    has_wall = ((idx[:nf] >= nf) & valid).any(1)
    if int(os.environ.get("WALLRING", "0")):
        J = np.where(valid, idx[:nf], 0)
        has_wall = has_wall | ((J < nf) & valid & has_wall[np.minimum(J, nf - 1)]).any(1)
    band = unk & (np.linalg.norm(cs, axis=1) > COLTOL * scale / self.ctx.dx_m)
    if WALLCOLS == 2:
        band &= ~has_wall
    if not WALLCOLS:
        band &= ~has_wall
    kb = np.flatnonzero(band)
    STATS["steps"] += 1; STATS["band"] += len(kb)
    if len(kb):
        rows0 = np.unique(R[np.isin(C, kb)])
        K = np.unique(C[np.isin(R, rows0)])
        if not WALLCOLS:
            K = K[~has_wall[K]]
        inK = np.zeros(nf, bool); inK[K] = True
        rows_b = np.unique(R[inK[C]])
        ent = np.flatnonzero(np.isin(R, rows_b) & inK[C])   # entries that may change
        ne = len(ent)
        # unknown vector: delta (ne x 2) flattened [e*2 + a]
        eqr, eqc, eqv, rhs = [], [], [], []
        neq = 0
        # row constraints. Rows with no masked (surface) fluid neighbour: delta_i annihilates
        # every linear function over its unknown neighbours (6 eqs). Rows touching the surface:
        # only the linear function that vanishes on the local surface, n.(r - r_S) (2 eqs).
        rpos = -np.ones(nf, int); rpos[rows_b] = np.arange(len(rows_b))
        er = rpos[R[ent]]
        touch = np.zeros(nf, bool); rbar = np.zeros((nf, 2)); nrm = np.zeros((nf, 2))
        ib = rows_b
        J = idx[ib]; vb = valid[ib]
        Jc = np.where(vb, J, 0)
        isS = vb & (Jc < nf) & ~unk[np.minimum(Jc, nf - 1)]
        selfS = ~unk[ib]
        nS = isS.sum(1) + selfS
        sumpos = (pos[np.minimum(Jc, nf - 1)] * isS[:, :, None]).sum(1) + pos[ib] * selfS[:, None]
        t = nS > 0
        touch[ib[t]] = True
        rbar[ib[t]] = sumpos[t] / nS[t, None]
        # the surface normal: the kernel-gradient normals (over all neighbours, walls included)
        # of the surface particles a row touches, summed
        Ja = np.where(valid, idx[:nf], 0)
        Va = p.mass[Ja] / p.density[Ja]
        kg_all = -((Va * pairs[3][:nf] * valid)[:, :, None] * pairs[2][:nf][:, :, :2]).sum(1)
        kn = np.linalg.norm(kg_all, axis=1); kn[kn == 0] = 1; kg_all /= kn[:, None]
        v = (kg_all[np.minimum(Jc, nf - 1)] * isS[:, :, None]).sum(1) + kg_all[ib] * selfS[:, None]
        nv = np.linalg.norm(v, axis=1); nv[nv == 0] = 1
        nrm[ib] = v / nv[:, None]
        full = ~touch[R[ent]]
        dr = pos[C[ent]] - pos[R[ent]]
        fsurf = ((pos[C[ent]] - rbar[R[ent]]) * nrm[R[ent]]).sum(1)
        ds = pos[C[ent]] - rbar[R[ent]]   # touching rows: every linear function vanishing at r_S
        for a in range(2):
            for b in range(3):
                if b == 0:
                    sel = np.flatnonzero(full)
                    wv = np.ones(len(sel))
                else:
                    sel = np.arange(ne)
                    wv = np.where(full, dr[:, b - 1], ds[:, b - 1])
                eqr.append(neq + er[sel] * 6 + a * 3 + b); eqc.append(sel * 2 + a); eqv.append(wv)
        rhs.append(np.zeros(6 * len(rows_b))); neq += 6 * len(rows_b)
        # column constraints on band columns
        kb = K
        cpos = -np.ones(nf, int); cpos[kb] = np.arange(len(kb))
        ec = cpos[C[ent]]; okc = ec >= 0
        e_ok = np.flatnonzero(okc); ecc = ec[okc]
        ncons = 5 if TRACEFREE else 2
        wcol = has_wall[kb] if WALLCOLS == 2 else np.zeros(len(kb), bool)
        if WALLCOLS == 2:
            normal = self.ctx.boundaries.items[0].normal
            nk = np.zeros((nf, 2))
            Jw = np.where(valid & (idx[:nf] >= nf), idx[:nf], -1)
            for q in range(Jw.shape[1]):
                sel = Jw[:, q] >= 0
                nk[sel] += normal[Jw[sel, q], :2]
            nn = np.linalg.norm(nk, axis=1); nn[nn == 0] = 1; nk /= nn[:, None]
            tk = np.stack([-nk[:, 1], nk[:, 0]], 1)
        rc = np.zeros((len(kb), ncons)); rc[:, 0:2] = -cs[kb]
        wc_e = wcol[ecc]
        for a in range(2):   # uniform: sum_i m_i delta_ik,a = -cs_k,a (interior columns)
            sel = ~wc_e
            eqr.append(neq + ecc[sel] * ncons + a); eqc.append(e_ok[sel] * 2 + a); eqv.append(m[R[ent[e_ok[sel]]]])
        if WALLCOLS == 2:  # wall columns: only t . sum_i m_i B'_ik = 0 (flow along the wall)
            sel = wc_e
            kk = kb[ecc[sel]]
            for a in range(2):
                eqr.append(neq + ecc[sel] * ncons + 0); eqc.append(e_ok[sel] * 2 + a); eqv.append(m[R[ent[e_ok[sel]]]] * tk[kk, a])
            wk_ = np.flatnonzero(wcol)
            rc[wk_, 0] = -(tk[kb[wk_]] * cs[kb[wk_]]).sum(1); rc[wk_, 1] = 0.0
        if TRACEFREE:
            ecc_all, e_ok_all = ecc, e_ok
            ecc = ecc_all[~wc_e]; e_ok = e_ok_all[~wc_e]
            dd = pos[R[ent[e_ok]]] - pos[C[ent[e_ok]]]
            mm = m[R[ent[e_ok]]]
            # T01 = sum m d0 B1, T10 = sum m d1 B0, T00 - T11 = sum m (d0 B0 - d1 B1)
            eqr.append(neq + ecc * ncons + 2); eqc.append(e_ok * 2 + 1); eqv.append(mm * dd[:, 0])
            eqr.append(neq + ecc * ncons + 3); eqc.append(e_ok * 2 + 0); eqv.append(mm * dd[:, 1])
            eqr.append(neq + ecc * ncons + 4); eqc.append(e_ok * 2 + 0); eqv.append(mm * dd[:, 0])
            eqr.append(neq + ecc * ncons + 4); eqc.append(e_ok * 2 + 1); eqv.append(-mm * dd[:, 1])
            Tk = T[kb]
            rc[:, 2] = -Tk[:, 0, 1]; rc[:, 3] = -Tk[:, 1, 0]; rc[:, 4] = -(Tk[:, 0, 0] - Tk[:, 1, 1])
            rc[wcol, 2:] = 0.0
        rhs.append(rc.ravel()); neq += ncons * len(kb)
        A = sp.csr_matrix((np.concatenate(eqv), (np.concatenate(eqr), np.concatenate(eqc))), shape=(neq, 2 * ne))
        b = np.concatenate(rhs)
        # equilibrate rows
        rn = np.sqrt(np.asarray(A.multiply(A).sum(1)).ravel()); rn[rn == 0] = 1
        Dr = sp.diags(1 / rn); A2 = Dr @ A; b2 = b / rn
        AA = (A2 @ A2.T).tocsc() + LAM * sp.identity(neq, format="csc")
        y = sla.spsolve(AA, b2)
        delta = (A2.T @ y).reshape(ne, 2)
        STATS["resid"] = max(STATS["resid"], float(np.linalg.norm(A2 @ delta.ravel() - b2) / max(np.linalg.norm(b2), 1e-300)))
        V[ent, :2] += delta
    # solve the normal equations with B'
    w = m
    Amat = None; rhsv = 0
    ukeys = np.flatnonzero(unk); cmap = -np.ones(nf, int); cmap[ukeys] = np.arange(len(ukeys))
    for c in range(V.shape[1]):
        Bc = sp.csr_matrix((V[:, c], (R, cmap[C])), shape=(nf, len(ukeys)))
        WB = sp.diags(w) @ Bc
        Amat = Bc.T @ WB if Amat is None else Amat + Bc.T @ WB
        rhsv = rhsv + WB.T @ self.target[:, c]
    x = sla.spsolve(Amat.tocsc(), rhsv)
    self.x[:] = 0.0; self.x[ukeys] = x
    # velocity correction with B' (pressure_correction applies it)
    g = np.zeros((nf, 2))
    for c in range(2):
        g[:, c] = sp.csr_matrix((V[:, c], (R, cmap[C])), shape=(nf, len(ukeys))) @ x + self.g_offset[:, c]
    DV[0] = dt * g
    return 1, 0.0
PressureProjection._solve_orthogonal = _solve_orthogonal

def pc_call(self, p, nbrs, dt):
    p.velocity[:p.n_fluid] -= DV[0]
    return p
st.PressureCorrection.__call__ = pc_call



def free_fall_check():
    """A 0.4 m block released in mid-air, 0.1 s (tests/test_validation.py's free fall)."""
    import tempfile
    import sphframe
    over = {"fluid__blocks": [{"lo_m": [0.3, 0.5], "hi_m": [0.7, 0.9]}],
            "boundaries__tank__size_m": [1.0, 1.2], "fluid__initial_pressure": "zero"}
    with tempfile.TemporaryDirectory() as tmp:
        res = sphframe.run("still_tank", out=tmp, output__writers=[], output__progress=False,
                           tf=0.1, **over)
    p, g = res.particles, 9.81 * 0.1
    nf = p.n_fluid
    return (float(np.abs(p.velocity[:nf, 1] / -g - 1).max()),
            float(np.abs(p.pressure[:nf]).max()), STATS["resid"])


if __name__ == "__main__":
    spread, pmax, resid = free_fall_check()
    print(f"free fall with the SBP-corrected projection: vertical speeds spread {spread:.2e}, "
          f"max |P| {pmax:.3g} Pa, largest constraint residual {resid:.2e}")

"""The mDBC wall density recomputed from a snapshot, independently of sabo's node
(modules/boundary/mdbc.hpp, PHYSICS.md §2), for the regression tests: ghost nodes of a tank's
wall particles mirrored across the faces they lie beyond, a first-order corrected (Liu & Liu)
interpolation of the fluid's density at the ghost in double precision over every fluid particle
(no cell list), Shepard below |det| 1e-3, rho0 without fluid, never below rho0."""
import numpy as np


def wall_density(x, rho, kind, dp, rho0, lo, hi, faces=(0, 1, 2, 3, 4)):
    """Returns (index, rho_b) of the tank's wall particles that have fluid within reach of
    their ghost. faces: the tank's walled faces as 0..5 = x-, x+, y-, y+, z-, z+."""
    h = np.sqrt(3.0) * dp
    ad = 21.0 / (16.0 * np.pi * h**3)
    fc = -5.0 * ad / h**2
    m = rho0 * dp**3
    fl = np.where(kind == 0)[0]
    xf, rf = x[fl], rho[fl].astype(float)
    out_i, out_r = [], []
    for i in np.where(kind == 1)[0]:
        xb = x[i]
        g = xb.copy()
        for a in range(3):
            if 2 * a in faces and xb[a] < lo[a]:
                g[a] = 2 * lo[a] - xb[a]
            elif 2 * a + 1 in faces and xb[a] > hi[a]:
                g[a] = 2 * hi[a] - xb[a]
        d = g - xf
        r2 = (d * d).sum(1)
        near = r2 < (2 * h) ** 2
        if not near.any():
            continue
        d, r = d[near], np.sqrt(r2[near])
        q = r / h
        w = ad * (1 - q / 2) ** 4 * (2 * q + 1)
        f = fc * (1 - q / 2) ** 3
        v = m / rf[near]
        u = -d
        A = np.zeros((4, 4))
        A[0, 0] = (v * w).sum()
        A[0, 1:] = ((v * w)[:, None] * u).sum(0)
        A[1:, 0] = ((v * f)[:, None] * d).sum(0)
        A[1:, 1:] = np.einsum("n,ni,nj->ij", v * f, d, u)
        B = np.concatenate([[(m * w).sum()], ((m * f)[:, None] * d).sum(0)])
        if abs(np.linalg.det(A)) >= 1e-3:
            y = np.linalg.solve(A, B)
            rb = y[0] + (xb - g) @ y[1:]
        else:
            rb = B[0] / A[0, 0]
        out_i.append(i)
        out_r.append(max(rb, rho0))
    return np.array(out_i), np.array(out_r)

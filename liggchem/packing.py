"""Overlap removal for the specimen generators (2D monolayer and 3D cuboid): one relaxation for both.

The generators place centres uniformly at random at the target density and then move them until no
two grains overlap and no grain crosses a side, keeping every surface ``gap`` apart. A geometric
relaxation, not dynamics: no forces, masses or time.

Two methods (``cell.generator``):

- ``"rearrange"`` (the default since liggchem 0.3): collective rearrangement. Every pair that
  overlaps (surfaces nearer than 2 gap) is pushed apart along its centre line by half of its
  overlap plus one gap each, every grain past a side is put back inside with one gap to spare, all
  pushes summed and applied at once, until nothing overlaps (Jodrey & Tory 1985; the
  "collective rearrangement" of random packing generators). Every operation is an elementwise
  float operation, an exact comparison or a sum in a fixed order (``numpy.bincount`` over pairs
  sorted by index), so **a seed gives the same specimen, bit for bit, on every machine and with
  every numpy and scipy version**. Cost: 0.3 s for the 2500-grain paper cell, 1.4 s for a
  2000-grain cuboid, 5 s for 10,000 grains in 3D (benchmarks/RESULTS.md).
- ``"lbfgs"`` (liggchem 0.2 and before): L-BFGS-B minimisation of the overlap penalty
  sum(max(0, r_i + r_j + 2 gap - |x_i - x_j|)^2) plus the same penalty against the sides, 2 to 6
  times faster. scipy's L-BFGS-B sums through BLAS, whose kernel is chosen by the processor
  (OpenBLAS: Haswell, Sandybridge, Nehalem, ...), and small differences in its path grow into
  different specimens: measured here, grains 0.2-0.5 mm apart in a 300-grain cuboid, 1e-9 m in an
  80-grain monolayer, from the same seed. Kept so that results of liggchem 0.2 (documented
  numbers made before 0.3) can be reproduced on a machine like the one that made them.

Both stop when the penalty is exactly zero; the generators then check the smallest gap.
"""

from __future__ import annotations

import hashlib
import math

import numpy as np

METHODS = ("rearrange", "lbfgs")
"""The relaxations ``cell.generator`` can name."""
STALL_SWEEPS = 10_000
"""A collective rearrangement gives up (the generators then refuse the void ratio, naming
``cell.void_ratio``) when its largest overlap has not shrunk by 0.1 % for this many sweeps: at a
density without overlap-free states it stalls at once, while the densest cells the scene check
allows converge in ~5,000 sweeps in all (2500 grains at the 2D void ratio 0.25)."""


RECENT = 8
"""Relaxations a process keeps (:func:`relax`): a scene rendered and then run, or several scenes or runs on
one cell in a notebook or a sweep, generate the same specimen again; the rearrangement is deterministic
(module docstring), so its result for the same input is reused instead of recomputed (0.3 s for the
2500-grain paper cell, 1.4 s for a 2000-grain cuboid). A few hundred kB at 10,000 grains."""
_recent: dict[bytes, np.ndarray] = {}


def relax(x0: np.ndarray, radii: np.ndarray, sizes: np.ndarray, gap: float, method: str = "rearrange"
          ) -> np.ndarray:
    """Centres ``x0`` (n, dim) moved so that no two grains of ``radii`` overlap within 2 ``gap``
    and every grain lies inside the box [0, sizes[a]] along each axis a with 2 ``gap`` to spare
    (the last state reached when that fails: the caller checks). A new array on every call."""
    if method == "rearrange":
        x0, radii, sizes = (np.ascontiguousarray(a, dtype=float) for a in (x0, radii, sizes))
        key = hashlib.sha256(b"".join([str(x0.shape).encode(), x0.tobytes(), radii.tobytes(), sizes.tobytes(),
                                       np.float64(gap).tobytes()])).digest()
        if key not in _recent:
            while len(_recent) >= RECENT:
                _recent.pop(next(iter(_recent)))  # the oldest
            _recent[key] = _rearrange(x0.copy(), radii, sizes, float(gap))
        return _recent[key].copy()
    if method == "lbfgs":
        dim = x0.shape[1]
        return _lbfgs(np.array(x0, dtype=float), np.asarray(radii, dtype=float), np.asarray(sizes, dtype=float),
                      float(gap), restarts=20 if dim == 2 else 30, maxiter=2000 if dim == 2 else 3000)
    raise ValueError(f"unknown relaxation {method!r}; allowed: {', '.join(METHODS)}")


def box_measure(diameters: np.ndarray, dim: int) -> float:
    """Solid area (2D disks, m^2) or volume (3D spheres, m^3) of ``diameters``, as an exactly rounded
    sum (``math.fsum``): the same bits whatever numpy's summation order, so the box sized from it is too."""
    d = np.asarray(diameters, dtype=float)
    if dim == 2:
        return math.pi / 4.0 * math.fsum(d * d)
    return math.pi / 6.0 * math.fsum(d * d * d)


def _pairs(x: np.ndarray, cutoff: float) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs i < j with centres within ``cutoff``, sorted by (i, j): the same order whatever
    scipy's tree returns."""
    from scipy.spatial import cKDTree

    p = cKDTree(x).query_pairs(cutoff, output_type="ndarray")
    if not len(p):
        empty = np.zeros(0, dtype=np.intp)
        return empty, empty
    p = p[np.lexsort((p[:, 1], p[:, 0]))]
    return p[:, 0], p[:, 1]


def _rearrange(x: np.ndarray, radii: np.ndarray, sizes: np.ndarray, gap: float) -> np.ndarray:
    """Collective rearrangement (module docstring) with a Verlet list: pairs within the contact reach
    plus a skin, rebuilt once a grain has moved half the skin since the last build."""
    n, dim = x.shape
    pad = 2.0 * gap
    lo = (radii + pad)[:, None]
    hi = sizes[None, :] - lo
    reach = 2.0 * float(radii.max()) + pad
    skin = 0.25 * float(radii.min())
    rebuild = 0.5 * skin / math.sqrt(dim)  # a coordinate moving this far may bring a pair within reach
    i, j = _pairs(x, reach + skin)
    built = x.copy()
    contact = radii[i] + radii[j] + pad
    best, since_best = math.inf, 0
    while since_best < STALL_SWEEPS:
        diff = x[i] - x[j]
        dist2 = diff[:, 0] * diff[:, 0]
        for a in range(1, dim):  # written out: a fixed order of the sum, whatever numpy does with axis sums
            dist2 = dist2 + diff[:, a] * diff[:, a]
        dist = np.sqrt(dist2)
        over = contact - dist
        hit = over > 0.0
        below, above = lo - x, x - hi
        out_low, out_high = below > 0.0, above > 0.0
        if not (hit.any() or out_low.any() or out_high.any()):
            return x
        worst = max(float(over.max()) if over.size else 0.0, float(below.max()), float(above.max()))
        best, since_best = (worst, 0) if worst < 0.999 * best else (best, since_best + 1)
        push = np.zeros_like(x)
        if hit.any():
            scale = 0.5 * (over[hit] + gap) / np.maximum(dist[hit], 1e-300)
            ih, jh, dh = i[hit], j[hit], diff[hit]
            for a in range(dim):
                w = scale * dh[:, a]
                push[:, a] = np.bincount(ih, weights=w, minlength=n) - np.bincount(jh, weights=w, minlength=n)
        push = np.where(out_low, push + below + gap, push)
        push = np.where(out_high, push - above - gap, push)
        x = x + push
        if np.max(np.abs(x - built)) > rebuild:
            i, j = _pairs(x, reach + skin)
            built = x.copy()
            contact = radii[i] + radii[j] + pad
    return x


def _lbfgs(x0: np.ndarray, radii: np.ndarray, sizes: np.ndarray, gap: float, restarts: int, maxiter: int
           ) -> np.ndarray:
    """liggchem 0.2's relaxation (module docstring), bit for bit: L-BFGS-B on the quadratic overlap
    penalty, restarted until the penalty is zero."""
    from scipy.optimize import minimize
    from scipy.spatial import cKDTree

    n, dim = x0.shape
    pad = 2.0 * gap
    reach = 2.0 * radii.max() + gap + pad
    lo = radii + pad

    def energy(flat: np.ndarray) -> tuple[float, np.ndarray]:
        x = flat.reshape(n, dim)
        grad = np.zeros_like(x)
        e = 0.0
        pairs = cKDTree(x).query_pairs(reach, output_type="ndarray")
        if len(pairs):
            i, j = pairs[:, 0], pairs[:, 1]
            diff = x[i] - x[j]
            dist = np.sqrt(np.sum(diff**2, axis=1))
            over = radii[i] + radii[j] + pad - dist
            hit = over > 0
            i, j, diff, dist, over = i[hit], j[hit], diff[hit], dist[hit], over[hit]
            e += np.sum(over**2)
            g = (-2.0 * over / np.maximum(dist, 1e-300))[:, None] * diff
            np.add.at(grad, i, g)
            np.add.at(grad, j, -g)
        for axis in range(dim):
            below = lo - x[:, axis]
            above = x[:, axis] - (sizes[axis] - lo)
            mask = below > 0
            e += np.sum(below[mask] ** 2)
            grad[mask, axis] -= 2.0 * below[mask]
            mask = above > 0
            e += np.sum(above[mask] ** 2)
            grad[mask, axis] += 2.0 * above[mask]
        return e, grad.ravel()

    flat = x0.ravel().copy()
    for _ in range(restarts):
        result = minimize(energy, flat, jac=True, method="L-BFGS-B",
                          options={"maxiter": maxiter, "gtol": 0.0, "ftol": 0.0})
        flat = result.x
        if result.fun == 0.0:
            break
    return flat.reshape(n, dim)

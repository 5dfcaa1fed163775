"""Nearest *compatible* point pairs between the posed model and the scan (§4.3).

Each ICP round pairs points in both directions — every sampled model vertex with its nearest
scan point, and every sampled scan point with its nearest model vertex — so that holes in the
scan (model points with nothing near) and extra geometry (clothing, a plinth: scan points far
from any body part) cannot drag the fit alone. A pair is *compatible* when the two surface
normals agree within ``max_angle`` (front and back of a thin limb never pair). As in Masuda
et al. 1996 (the paper's choice), only a random tenth of the points is used each round, which
keeps the solve cheap and helps it out of local minima. Outliers are down-weighted with a
Cauchy weight on the pair distance, scaled by a robust (median-based) estimate of the spread.

The pair set has a fixed size (``n_model + n_scan`` pairs, padded with zero weights), so the
jitted solver compiles once for all rounds and all scans.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["Pairs", "compatible_pairs"]


@dataclass(frozen=True)
class Pairs:
    """A fixed-size set of model–scan point pairs for one solve.

    Attributes
    ----------
    model_index : (n_pairs,) int array
        Model vertex of each pair.
    target : (n_pairs, 3) float array
        Scan point of each pair (model frame).
    normal : (n_pairs, 3) float array
        Unit normal the point-to-plane residual uses (the scan's normal for model→scan pairs,
        the model's for scan→model pairs).
    weight : (n_pairs,) float array
        Robust weight in [0, 1]; zero for incompatible pairs and padding.
    distance : (n_pairs,) float array
        Pair distance in metres (before weighting).
    n_compatible : int
    """

    model_index: np.ndarray
    target: np.ndarray
    normal: np.ndarray
    weight: np.ndarray
    distance: np.ndarray
    n_compatible: int


def _sample(rng, n_points, n_wanted, fraction):
    """A random ``fraction`` of point indices, resampled to exactly ``n_wanted``."""
    take = max(1, int(round(fraction * n_points)))
    chosen = rng.choice(n_points, size=min(take, n_points), replace=False)
    if len(chosen) >= n_wanted:
        return chosen[:n_wanted], np.ones(n_wanted, dtype=bool)
    pad = n_wanted - len(chosen)
    return np.concatenate([chosen, np.zeros(pad, dtype=chosen.dtype)]), np.arange(n_wanted) < len(chosen)


def compatible_pairs(model_vertices, model_normals, scan_points, scan_normals, rng, *,
                     scan_tree: cKDTree | None = None, n_model=1536, n_scan=4096,
                     fraction=0.1, max_angle=60.0, max_distance=0.15, robust_scale=None) -> Pairs:
    """Nearest compatible pairs in both directions, a random ``fraction`` of each side.

    Parameters
    ----------
    model_vertices, model_normals : (n_verts, 3) float arrays
        The posed model M(θ, β) (after the global transform) and its unit vertex normals.
    scan_points, scan_normals : (n_scan_verts, 3) float arrays
        The scan in the model frame; ``scan_normals`` may be None (a point cloud without
        normals: pairs are then not filtered by orientation).
    rng : numpy.random.Generator
    scan_tree : cKDTree, optional
        A k-d tree over ``scan_points``, built once per scan and reused every round.
    n_model, n_scan : int
        Pairs from each direction (fixed, so the solver compiles once).
    fraction : float
        Share of each side's points drawn per round (Masuda et al.: one tenth).
    max_angle : float
        Largest angle between normals of a compatible pair, degrees.
    max_distance : float
        Pairs farther apart than this (metres) are dropped.
    robust_scale : float, optional
        Scale of the Cauchy weight (metres); default 2.5 × 1.4826 × the median distance.

    Returns
    -------
    Pairs
    """
    scan_tree = scan_tree or cKDTree(scan_points)
    cos_max = np.cos(np.radians(max_angle))

    # model -> scan
    m_idx, m_valid = _sample(rng, len(model_vertices), n_model, fraction)
    d_ms, s_near = scan_tree.query(model_vertices[m_idx])
    target_ms = scan_points[s_near]
    normal_ms = scan_normals[s_near] if scan_normals is not None else model_normals[m_idx]
    ok_ms = m_valid & (d_ms < max_distance)
    if scan_normals is not None:
        ok_ms &= np.einsum("ij,ij->i", model_normals[m_idx], scan_normals[s_near]) > cos_max

    # scan -> model
    s_idx, s_valid = _sample(rng, len(scan_points), n_scan, fraction)
    model_tree = cKDTree(model_vertices)
    d_sm, m_near = model_tree.query(scan_points[s_idx])
    ok_sm = s_valid & (d_sm < max_distance)
    if scan_normals is not None:
        ok_sm &= np.einsum("ij,ij->i", model_normals[m_near], scan_normals[s_idx]) > cos_max

    model_index = np.concatenate([m_idx, m_near])
    target = np.concatenate([target_ms, scan_points[s_idx]])
    normal = np.concatenate([normal_ms, model_normals[m_near]])
    distance = np.concatenate([d_ms, d_sm])
    ok = np.concatenate([ok_ms, ok_sm])

    if robust_scale is None:
        robust_scale = 2.5 * 1.4826 * (np.median(distance[ok]) if ok.any() else max_distance)
        robust_scale = max(robust_scale, 1e-3)
    weight = np.where(ok, 1.0 / (1.0 + (distance / robust_scale) ** 2), 0.0)
    return Pairs(model_index=model_index.astype(np.int32), target=target, normal=normal,
                 weight=weight, distance=distance, n_compatible=int(ok.sum()))

"""Nearest *compatible* point pairs between the posed model and the scan (§4.3).

Each ICP round pairs points in both directions — every sampled model vertex with its nearest
scan point, and every sampled scan point with its nearest model vertex — so that holes in the
scan (model points with nothing near) and extra geometry (clothing, a plinth: scan points far
from any body part) cannot drag the fit alone. A pair is *compatible* when the two surface
normals agree within ``max_angle`` (front and back of a thin limb never pair). As in Masuda
et al. 1996 (the paper's choice), only a random tenth of the points is used each round, which
keeps the solve cheap and helps it out of local minima; the tenth is drawn in proportion to
each point's surface area when a density is given (a template's vertices crowd on its face).
Outliers are down-weighted with a Cauchy weight on the pair distance, scaled by a robust
(median-based) estimate of the spread.

Under clothing the weight is asymmetric (the body is inside or on the clothed surface: Bălan
& Black 2008; Zhang et al. 2017, BUFF). Where the scan vertex of a pair is labelled garment or
hair (``scan_labels``, :mod:`~scapekit.fit.labels`), a pair whose scan point lies *outside* the
model — the cloth's ease — pulls weakly and saturates early (``cloth_weight``, Cauchy scale
``cloth_scale``), while a pair whose model point lies outside the scan — the body poking
through the cloth, which no body does — keeps a full weight with a wider Cauchy scale. Skin
pairs stay symmetric.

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
    scan_index : (n_pairs,) int array or None
        Scan point of each pair.
    offset : (n_pairs,) float array or None
        Signed pair offset along its normal, metres: positive where the scan point lies
        outside the model.
    """

    model_index: np.ndarray
    target: np.ndarray
    normal: np.ndarray
    weight: np.ndarray
    distance: np.ndarray
    n_compatible: int
    scan_index: np.ndarray | None = None
    offset: np.ndarray | None = None


def _sample(rng, n_points, n_wanted, fraction, density=None):
    """A random ``fraction`` of point indices, resampled to exactly ``n_wanted``; with a
    ``density`` (a non-negative weight per point, such as its surface area) the draw without
    replacement favours points in proportion to it (Efraimidis & Spirakis 2006: the largest
    keys u^(1/w))."""
    take = min(max(1, int(round(fraction * n_points))), n_points)
    if density is None:
        chosen = rng.choice(n_points, size=take, replace=False)
    else:
        keys = np.log(rng.random(n_points)) / np.maximum(density, 1e-300)
        chosen = np.argpartition(-keys, take - 1)[:take]
        chosen = chosen[rng.permutation(take)]
    if len(chosen) >= n_wanted:
        return chosen[:n_wanted], np.ones(n_wanted, dtype=bool)
    pad = n_wanted - len(chosen)
    return np.concatenate([chosen, np.zeros(pad, dtype=chosen.dtype)]), np.arange(n_wanted) < len(chosen)


def compatible_pairs(model_vertices, model_normals, scan_points, scan_normals, rng, *,
                     scan_tree: cKDTree | None = None, n_model=1536, n_scan=4096,
                     fraction=0.1, max_angle=60.0, max_distance=0.15, robust_scale=None,
                     scan_labels=None, cloth_weight=0.2, cloth_scale=0.008, floor=None,
                     model_density=None, scan_density=None, model_tree: cKDTree | None = None) -> Pairs:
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
    scan_labels : (n_scan_verts,) int array, optional
        Skin (0) / garment (1) / hair (2) per scan point (:func:`scapekit.fit.labels.label_scan`);
        pairs on garment or hair are weighted asymmetrically (module docstring).
    cloth_weight, cloth_scale : float
        Weight factor and Cauchy scale (metres) of a cloth pair whose scan point lies outside
        the model.
    floor : float, optional
        Height (model-frame y) below which no body point may go: a sampled model vertex
        beneath it is paired with the floor plane instead (point-to-plane, full weight), so
        feet cannot sink where there is no scan to pair them with (a shoe's sole, a cropped
        one).
    model_density, scan_density : (n_verts,) / (n_scan_verts,) float arrays, optional
        Sampling weight of each point (its surface area: pairs spread over the surface rather
        than over the vertices, which crowd on a template's face and hands); None draws
        every point alike.
    model_tree : cKDTree, optional
        A k-d tree over ``model_vertices``, if the caller has one (built here otherwise).

    Returns
    -------
    Pairs
    """
    scan_tree = scan_tree or cKDTree(scan_points)
    cos_max = np.cos(np.radians(max_angle))

    # model -> scan
    m_idx, m_valid = _sample(rng, len(model_vertices), n_model, fraction, model_density)
    d_ms, s_near = scan_tree.query(model_vertices[m_idx])
    target_ms = scan_points[s_near]
    normal_ms = scan_normals[s_near] if scan_normals is not None else model_normals[m_idx]
    ok_ms = m_valid & (d_ms < max_distance)
    if scan_normals is not None:
        ok_ms &= np.einsum("ij,ij->i", model_normals[m_idx], scan_normals[s_near]) > cos_max
    sunk = np.zeros(len(m_idx), bool)
    if floor is not None:
        sunk = m_valid & (model_vertices[m_idx, 1] < floor)
        target_ms = np.where(sunk[:, None], model_vertices[m_idx] * [1.0, 0.0, 1.0] + [0.0, floor, 0.0], target_ms)
        normal_ms = np.where(sunk[:, None], [0.0, 1.0, 0.0], normal_ms)
        d_ms = np.where(sunk, floor - model_vertices[m_idx, 1], d_ms)
        ok_ms |= sunk

    # scan -> model
    s_idx, s_valid = _sample(rng, len(scan_points), n_scan, fraction, scan_density)
    model_tree = cKDTree(model_vertices) if model_tree is None else model_tree
    d_sm, m_near = model_tree.query(scan_points[s_idx])
    ok_sm = s_valid & (d_sm < max_distance)
    if scan_normals is not None:
        ok_sm &= np.einsum("ij,ij->i", model_normals[m_near], scan_normals[s_idx]) > cos_max

    model_index = np.concatenate([m_idx, m_near])
    scan_index = np.concatenate([s_near, s_idx])
    target = np.concatenate([target_ms, scan_points[s_idx]])
    normal = np.concatenate([normal_ms, model_normals[m_near]])
    distance = np.concatenate([d_ms, d_sm])
    ok = np.concatenate([ok_ms, ok_sm])
    offset = np.einsum("ij,ij->i", target - model_vertices[model_index], normal)

    cloth = np.zeros(len(ok), bool) if scan_labels is None else np.asarray(scan_labels)[scan_index] > 0
    floor_pair = np.concatenate([sunk, np.zeros(len(s_idx), bool)])
    cloth &= ~floor_pair
    skin = ok & ~cloth & ~floor_pair
    if robust_scale is None:
        spread = distance[skin] if skin.sum() >= 50 else distance[ok]
        robust_scale = 2.5 * 1.4826 * (np.median(spread) if len(spread) else max_distance)
        robust_scale = max(robust_scale, 1e-3)
    weight = 1.0 / (1.0 + (distance / robust_scale) ** 2)
    if cloth.any():
        outside = offset > 0
        eased = cloth_weight / (1.0 + (distance / cloth_scale) ** 2)
        through = 1.0 / (1.0 + (distance / (2.0 * robust_scale)) ** 2)
        weight = np.where(cloth, np.where(outside, eased, through), weight)
    weight = np.where(floor_pair, 1.0, weight)
    weight = np.where(ok, weight, 0.0)
    return Pairs(model_index=model_index.astype(np.int32), target=target, normal=normal,
                 weight=weight, distance=distance, n_compatible=int(ok.sum()),
                 scan_index=scan_index.astype(np.int64), offset=offset)

"""Sharp edges and corners from contacts whose normals disagree (issue 14).

A smooth implicit function rounds every crease of a box by about the contact spacing. Where touch shows flat
faces, it knows more: contacts that agree on their normal (within the normal noise) and lie on one plane
(within the position noise), spread over an area, are one planar face (faces.py). Two such faces near a vertex
(both facing it: a thin plate's far side is not its surface) meet at a crease, convex or concave as each
face's contacts near the vertex lie behind or in front of the other's plane (neither: they do not meet
there, as a tread and the floor below it); the surface there is max (convex) or min (concave) of the two
plane distances, the piecewise-linear model of feature-sensitive extraction (Kobbelt et al. 2001, "Feature
sensitive surface extraction from volume data"; Ohtake et al. 2003 MPU's edge and corner functions). Mesh
vertices near planar faces are moved onto that model along their own normals, then the vertex nearer a
crease of each mesh edge across it onto the crease line and the nearest vertex of each corner onto the
corner (as dual contouring places them); a vertex near one face alone only near the hull of that face's
contacts or outside its plane (where the smooth field bulges out between contacts). Where one face meets a
curved surface (a cylinder's cap and side), the curved side is continued up to the face's plane as the
local quadric of its own contacts (meshing/quadric.py; MPU's local fits), unless that quadric turns as
sharply as a rounded edge, and the crease is the max or min of plane and quadric. Elsewhere (curved
surfaces away from faces) nothing changes. Moving vertices keeps the mesh's connectivity, so a watertight
mesh stays watertight.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from hapticli.forked import CORES, forked_map
from hapticli.meshing.faces import ContactFaces, PlanarFaces
from hapticli.meshing.quadric import fit_hessians, plane_quadric_root

VERTEX_NEIGHBOURS = 16  # contacts seen by each vertex: enough to meet all three faces at a corner
REACH, MOVE = 5.0, 0.75  # vertices within REACH contact spacings of a face, moved at most MOVE spacings
MIN_RATE = 0.3  # a face is met along a vertex normal only where their cosine is at least this
ALIGNED = 0.7  # cosine above which a vertex is projected onto a face its normal does not meet near by
LONE_ALIGNED = 0.8  # a vertex near one face alone moves onto it only with its normal this close
CREASE_ANGLE = np.radians(20.0)  # faces whose normals differ by less are one smooth surface, not a crease
HULL_MARGIN = 2.0  # contact spacings beyond a face's hull a vertex near that face alone still moves onto it
FACING = 0.0  # a face is a candidate for a vertex only where their normals' cosine exceeds this
INWARD = 2.0  # times MOVE a vertex outside its faces' model may move in (a smooth field bulges between contacts)
BAND = 1.0  # contact spacings from a face's plane within which a smooth field rounds a crease with a curved surface
QUADRIC_NEIGHBOURS = 8  # curved contacts a curved surface's quadric is fitted to
BEND = 0.5  # radians a curved surface's quadric may turn over a contact spacing (a rounded edge turns more)


def _crease_step(
    faces: PlanarFaces, v: np.ndarray, m: np.ndarray, cand: np.ndarray, local: np.ndarray, limit: float
) -> np.ndarray:
    """Displacements (k, 3) of vertices v (k, 3) with mesh normals m onto their faces' model (cand (k, 3):
    faces, -1 where fewer; at least one; local (k, 3, 3): where each was touched near the vertex). Every
    pair of faces convex (each face's contacts behind the other's plane): the model is the max of the
    plane distances (an edge, or a corner of three); every pair concave: the min; mixed (a convex and a
    concave crease meeting): the first two faces alone.
    Along the normal, not onto the nearest plane, so that the vertices of a rounded edge spread over both
    faces up to the crease instead of leaving a gap there; where the normal only grazes the faces, onto
    the active plane if the normal agrees with it, else not at all."""
    valid = cand >= 0
    c = np.maximum(cand, 0)
    convex = np.ones(len(v), bool)
    concave = np.ones(len(v), bool)
    for a, b in ((0, 1), (0, 2), (1, 2)):
        both = valid[:, a] & valid[:, b]
        behind = faces.distance(local[:, b], c[:, a, None])[:, 0]
        convex &= ~both | (behind < 0)
        concave &= ~both | (behind > 0)
    mixed = ~convex & ~concave
    valid[mixed, 2] = False
    use_max = convex | (mixed & (faces.distance(local[:, 1], c[:, :1])[:, 0] < 0))
    d = faces.distance(v, c)  # (k, 3) plane distances at the vertex, and their rates along the normal:
    rate = np.einsum("mj,mkj->mk", m, faces.normal[c])
    met = valid & (rate >= MIN_RATE)  # where each plane is met along the normal, and at which step:
    roots = -d / np.where(met, rate, 1.0)
    at = d[:, None, :] + roots[:, :, None] * rate[:, None, :]  # (k, root, face): every plane at every root
    model = np.where(use_max[:, None], np.where(valid[:, None], at, -np.inf).max(axis=2), 0.0)
    model = np.where(use_max[:, None], model, np.where(valid[:, None], at, np.inf).min(axis=2))
    ok = met & (np.abs(model) <= 1e-9 + 1e-6 * np.abs(d).max(axis=1, keepdims=True))
    roots = np.where(ok, roots, np.inf)
    rows = np.arange(len(v))
    step = roots[rows, np.abs(roots).argmin(axis=1)]
    active = np.where(use_max, np.where(valid, d, -np.inf).argmax(axis=1), np.where(valid, d, np.inf).argmin(axis=1))
    outside = d[rows, active] > 0
    along = np.abs(step) <= np.where(outside, INWARD * limit, limit)
    aligned = rate[rows, active] >= ALIGNED
    project = -d[rows, active, None] * faces.normal[c[rows, active]]
    return np.where(along[:, None], np.where(along, step, 0.0)[:, None] * m, np.where(aligned[:, None], project, 0.0))


def _line_distance(faces: PlanarFaces, v: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of points v (m, 3) from the line where the planes of faces a and b (m,) meet (inf: parallel)."""
    cos = np.einsum("ij,ij->i", faces.normal[a], faces.normal[b])
    da, db = faces.distance(v, a[:, None])[:, 0], faces.distance(v, b[:, None])[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        d2 = (da * da - 2.0 * cos * da * db + db * db) / (1.0 - cos * cos)
    return np.sqrt(np.where(np.isfinite(d2) & (d2 >= 0), d2, np.inf))


def _crease_faces(
    faces: PlanarFaces, v: np.ndarray, m: np.ndarray, lab: np.ndarray, near: np.ndarray, reach: float
) -> tuple[np.ndarray, np.ndarray]:
    """Per vertex v (k, 3) with mesh normal m, up to three faces among the labels lab (k, l) of its
    nearest contacts near (k, l, 3), nearest first: each facing the vertex (a thin plate's far side is not
    its surface), at a crease angle from those before it, on the same side of each one's plane as that
    one is of its own (both behind: convex, both in front: concave; else they do not meet here, as a step's
    tread and the floor), and meeting the first one's plane within `reach`. Returns the faces (k, 3), -1
    where fewer, and where each was touched near the vertex (k, 3, 3): its contacts' mean among near."""
    cand = np.full((len(lab), 3), -1)
    local = np.zeros((len(lab), 3, 3))
    for col in range(lab.shape[1]):
        f = lab[:, col]
        # the tests on the vertices with a free slot and a new face alone: a face already taken is at no
        # crease angle from itself (most neighbours lie on the faces found first)
        rows = np.flatnonzero((f >= 0) & (cand[:, 2] < 0) & (f != cand[:, 0]) & (f != cand[:, 1]))
        fr, cr = f[rows], cand[rows]
        ok = np.einsum("ij,ij->i", m[rows], faces.normal[fr]) > FACING
        for prev in range(3):
            cos = np.einsum("ij,ij->i", faces.normal[fr], faces.normal[np.maximum(cr[:, prev], 0)])
            ok &= (cr[:, prev] < 0) | (cos < np.cos(CREASE_ANGLE))
        ok &= (cr[:, 0] < 0) | (_line_distance(faces, v[rows], np.maximum(cr[:, 0], 0), fr) <= reach)
        rows = rows[ok]  # the side test on these alone: it needs where the face was touched
        same = lab[rows] == f[rows, None]
        at = np.einsum("kl,klj->kj", same, near[rows]) / same.sum(axis=1)[:, None]
        for prev in range(3):
            p = np.maximum(cand[rows, prev], 0)
            sides = faces.distance(at, p[:, None])[:, 0] * faces.distance(local[rows, prev], f[rows, None])[:, 0]
            keep = (cand[rows, prev] < 0) | (sides > 0)
            rows, at = rows[keep], at[keep]
        slot = (cand[rows] >= 0).sum(axis=1)
        cand[rows, slot] = f[rows]
        local[rows, slot] = at
    return cand, local


def _snap_corners(faces: PlanarFaces, v: np.ndarray, rows: np.ndarray, cand: np.ndarray, reach: float) -> None:
    """Put the nearest vertex exactly on each corner where three faces' planes meet (in place): moving
    vertices along their normals fills a corner's neighbourhood but rarely lands one on the point."""
    triple = cand[:, 2] >= 0
    for key in np.unique(np.sort(cand[triple], axis=1), axis=0):
        n = faces.normal[key]
        if abs(np.linalg.det(n)) < 0.1:  # three nearly coplanar normals meet nowhere definite
            continue
        corner = np.linalg.solve(n, faces.offset[key])
        group = rows[triple][(np.sort(cand[triple], axis=1) == key).all(axis=1)]
        nearest = group[np.argmin(np.linalg.norm(v[group] - corner, axis=1))]
        if np.linalg.norm(v[nearest] - corner) <= reach:
            v[nearest] = corner


def _snap_creases(faces: PlanarFaces, mesh: trimesh.Trimesh, v: np.ndarray, rows: np.ndarray, cand: np.ndarray) -> None:
    """Put on the crease line (in place) the end nearer to it of each mesh edge whose two ends were moved
    onto two faces that meet at a crease: vertices moved along their normals fan out over both faces and
    leave the crease to the chords between them, a corner cut by up to about a grid cell."""
    on = np.full(len(v), -1)
    d = np.abs(faces.distance(v[rows], np.maximum(cand, 0)))
    on[rows] = cand[np.arange(len(rows)), np.where(cand >= 0, d, np.inf).argmin(axis=1)]
    moved = np.abs(v - mesh.vertices).max(axis=1) > 0
    on[~moved] = -1
    a, b = mesh.edges_unique.T
    fa, fb = on[a], on[b]
    cross = (fa >= 0) & (fb >= 0) & (fa != fb)
    a, b, fa, fb = a[cross], b[cross], fa[cross], fb[cross]
    cos = np.einsum("ij,ij->i", faces.normal[fa], faces.normal[fb])
    crease = cos < np.cos(CREASE_ANGLE)
    a, b, fa, fb, cos = a[crease], b[crease], fa[crease], fb[crease], cos[crease]
    da, db = _line_distance(faces, v[a], fa, fb), _line_distance(faces, v[b], fa, fb)
    end = np.where(da <= db, a, b)
    close = np.minimum(da, db) <= 0.5 * np.linalg.norm(v[a] - v[b], axis=1)
    end, fa, fb, cos = end[close], fa[close], fb[close], cos[close]
    end, first = np.unique(end, return_index=True)
    fa, fb, cos = fa[first], fb[first], cos[first]
    pa, pb = faces.distance(v[end], fa[:, None])[:, 0], faces.distance(v[end], fb[:, None])[:, 0]
    alpha, beta = (pa - cos * pb) / (1.0 - cos * cos), (pb - cos * pa) / (1.0 - cos * cos)
    v[end] -= alpha[:, None] * faces.normal[fa] + beta[:, None] * faces.normal[fb]


def _curved_partner(
    faces: PlanarFaces,
    points: np.ndarray,
    normals: np.ndarray,
    m: np.ndarray,
    f: np.ndarray,
    at: np.ndarray,
    nb: np.ndarray,
    lab: np.ndarray,
    dist: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Per vertex with mesh normal m (k, 3) near face f (k,) touched at `at` (k, 3), the nearest of its
    contacts nb (k, l) (labels lab, distances dist) on no face that faces it, turns from f by a crease
    angle and meets f at a crease: convex (it lies behind f's plane and f's contacts behind its tangent
    plane) or concave (both in front). Returns the contact (-1: none) and whether the crease is convex
    (False where none)."""
    curved = (lab < 0) & np.isfinite(dist)
    rows = np.flatnonzero(curved.any(axis=1))  # the tests on vertices near a contact on no face alone
    nbs, fr = np.minimum(nb[rows], len(points) - 1), f[rows]
    n = normals[nbs]
    behind = np.einsum("klj,kj->kl", points[nbs], faces.normal[fr]) - faces.offset[fr, None]
    before = np.einsum("klj,klj->kl", n, at[rows, None] - points[nbs])
    ok = curved[rows] & (np.einsum("klj,kj->kl", n, m[rows]) > FACING)
    ok &= (np.einsum("klj,kj->kl", n, faces.normal[fr]) < np.cos(CREASE_ANGLE)) & (behind * before > 0)
    first, each = ok.argmax(axis=1), np.arange(len(rows))
    partner, convex = np.full(len(m), -1), np.zeros(len(m), bool)
    partner[rows] = np.where(ok[each, first], nbs[each, first], -1)
    convex[rows] = behind[each, first] < 0
    return partner, convex


def _curved_crease_steps(
    faces: PlanarFaces,
    points: np.ndarray,
    normals: np.ndarray,
    v: np.ndarray,
    m: np.ndarray,
    f: np.ndarray,
    at: np.ndarray,
    near: tuple[np.ndarray, np.ndarray, np.ndarray],
    spacing: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Steps (k, 3) of vertices v near one face f (k,) onto where it meets a curved surface, and which
    vertices have one (k,): within BAND of the face's plane, the face known there (near its contacts'
    hull or the vertex outside its plane), a curved contact beside it (near: the vertices' contacts,
    labels and distances (k, l))."""
    partner, convex = _curved_partner(faces, points, normals, m, f, at, *near)
    df = faces.distance(v, f[:, None])[:, 0]
    has = (partner >= 0) & (np.abs(df) <= BAND * spacing)
    has &= (df > 0) | faces.within(v, f, HULL_MARGIN * spacing)
    step = np.zeros_like(v)
    if not has.any():
        return step, has
    own, inverse = np.unique(partner[has], return_inverse=True)
    curved = np.flatnonzero(faces.label < 0)
    _, index = cKDTree(points[curved]).query(points[own], k=min(QUADRIC_NEIGHBOURS + 1, len(curved)))
    h = fit_hessians(points, normals, curved[index.reshape(len(own), -1)])
    trusted = np.abs(np.linalg.eigvalsh(h)).max(axis=1) * spacing <= BEND
    has[has] = trusted[inverse]
    own_of = inverse[trusted[inverse]]
    quadric = (points[own][own_of], normals[own][own_of], h[own_of])
    plane = (faces.normal[f[has]], faces.offset[f[has]])
    t, outside = plane_quadric_root(v[has], m[has], plane, quadric, convex[has], MIN_RATE)
    t[~(np.abs(t) <= np.where(outside, INWARD, 1.0) * MOVE * spacing)] = 0.0
    step[has] = t[:, None] * m[has]
    return step, has


def sharpen(
    mesh: trimesh.Trimesh, points: np.ndarray, normals: np.ndarray, found: ContactFaces
) -> tuple[trimesh.Trimesh, int]:
    """Move the vertices near the contacts' planar faces onto the faces' piecewise-linear model (or, beside a
    curved surface, onto plane and quadric); returns the mesh and how many vertices moved. Each vertex's
    step is its own, so the vertices are split over the cores (forked.py); the snaps to creases and corners
    then see the whole mesh."""
    faces = found.faces
    if not len(faces.normal):
        return mesh, 0
    vertices, vertex_normals, tree = mesh.vertices, mesh.vertex_normals, cKDTree(points)
    parts = forked_map(
        lambda rows: _vertex_steps(found, points, normals, tree, vertices, vertex_normals, rows),
        np.array_split(np.arange(len(vertices)), CORES),
    )
    near, step, flat, cand = (np.concatenate(column) for column in zip(*parts, strict=True))
    moved = vertices.copy()
    moved[near] += step
    _snap_creases(faces, mesh, moved, near[flat], cand[flat])
    _snap_corners(faces, moved, near[flat], cand[flat], found.spacing)
    out = mesh.copy()
    out.vertices = moved
    return out, int(np.count_nonzero(np.abs(step).max(axis=1) > 0))


def _vertex_steps(
    found: ContactFaces,
    points: np.ndarray,
    normals: np.ndarray,
    tree: cKDTree,
    vertices: np.ndarray,
    vertex_normals: np.ndarray,
    rows: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Of the mesh vertices `rows`: those near a face (near, (n,)), their steps (n, 3), which of them lie on
    faces' model (flat, (n,)) and their faces (cand, (n, 3))."""
    faces, spacing = found.faces, found.spacing
    reach = REACH * spacing
    dist, nb = tree.query(vertices[rows], k=min(VERTEX_NEIGHBOURS, len(points)), distance_upper_bound=reach)
    lab = np.where(np.isfinite(dist), faces.label[np.minimum(nb, len(points) - 1)], -1)
    at = np.flatnonzero((lab >= 0).any(axis=1))
    cand, local = _crease_faces(
        faces,
        vertices[rows[at]],
        vertex_normals[rows[at]],
        lab[at],
        points[np.minimum(nb[at], len(points) - 1)],
        reach,
    )
    found_one = cand[:, 0] >= 0
    at, cand, local = at[found_one], cand[found_one], local[found_one]
    v, m = vertices[rows[at]], vertex_normals[rows[at]]
    planar = lab[at, 0] >= 0  # the nearest contact lies on a planar face
    single = cand[:, 1] < 0
    step = np.zeros_like(v)
    one = np.flatnonzero(single)
    step[one], curved = _curved_crease_steps(
        faces,
        points,
        normals,
        v[one],
        m[one],
        cand[one, 0],
        local[one, 0],
        (nb[at][one], lab[at][one], dist[at][one]),
        spacing,
    )
    outside = faces.distance(v, cand[:, :1])[:, 0] > 0
    lone_ok = (outside | faces.within(v, cand[:, 0], HULL_MARGIN * spacing)) & (
        np.einsum("ij,ij->i", m, faces.normal[cand[:, 0]]) >= LONE_ALIGNED
    )
    flat = planar.copy()
    flat[one[curved]] = False
    keep = flat & (~single | lone_ok)
    step[keep] = _crease_step(faces, v[keep], m[keep], cand[keep], local[keep], MOVE * spacing)
    return rows[at], step, flat, cand

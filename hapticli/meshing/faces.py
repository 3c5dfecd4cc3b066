"""Planar faces among oriented contacts: the part of the sharp features (sharp.py) that needs no mesh.

Contacts that agree on their normal (within the normal noise) and lie on one plane (within the position
noise), spread over an area, are one planar face of the object.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull, cKDTree

NEIGHBOURS = 24  # contacts linked into faces
MIN_FACE_CONTACTS = 3
SPREAD = 0.5  # contact spacings a face's contacts must cover across (the in-plane sd of the narrower axis)


@dataclass(frozen=True)
class PlanarFaces:
    """Planar faces found among the contacts: label per contact (-1: on no face), unit normal and offset."""

    label: np.ndarray  # (N,) int
    normal: np.ndarray  # (F, 3)
    offset: np.ndarray  # (F,) plane: normal . x = offset
    hulls: list[np.ndarray]  # per face: (h, 4) half-spaces a . x <= b of its contacts' hull, as [a, -b]

    def distance(self, x: np.ndarray, faces: np.ndarray) -> np.ndarray:
        """Signed distance of points x (m, 3) to the planes of faces (m, k): (m, k)."""
        return np.einsum("mj,mkj->mk", x, self.normal[faces]) - self.offset[faces]

    def within(self, x: np.ndarray, face: np.ndarray, margin: float) -> np.ndarray:
        """Whether points x (m, 3), projected on their face's plane, lie within `margin` of its contacts'
        hull (a face's plane is only known around where it was touched)."""
        inside = np.zeros(len(x), bool)
        for f in np.unique(face):
            rows = face == f
            h = self.hulls[f]
            inside[rows] = (x[rows] @ h[:, :3].T + h[:, 3]).max(axis=1) <= margin
        return inside


def planar_faces(points: np.ndarray, normals: np.ndarray, angle: float, tol: float, spread: float) -> PlanarFaces:
    """Group contacts into planar faces: neighbours linked when their normals agree within `angle` and
    each lies within `tol` of the other's tangent plane; a group counts when it has MIN_FACE_CONTACTS and
    spreads over at least `spread` in both in-plane directions (a line of contacts along a cylinder's side
    agrees on the normal too, but shows no flat area)."""
    n = len(points)
    k = min(NEIGHBOURS, n - 1)
    _, nb = cKDTree(points).query(points, k=k + 1)
    i, j = np.repeat(np.arange(n), k), nb[:, 1:].ravel()
    d = points[j] - points[i]
    link = (np.einsum("ij,ij->i", normals[i], normals[j]) >= np.cos(angle)) & (
        np.maximum(np.abs(np.einsum("ij,ij->i", normals[i], d)), np.abs(np.einsum("ij,ij->i", normals[j], d))) <= tol
    )
    _, group = connected_components(coo_matrix((np.ones(link.sum()), (i[link], j[link])), shape=(n, n)))
    label = np.full(n, -1)
    normal, offset, hulls = [], [], []
    order = np.argsort(group, kind="stable")  # the groups in turn, each one's members in ascending order
    for members in np.split(order, np.cumsum(np.bincount(group))[:-1]):
        if len(members) < MIN_FACE_CONTACTS:
            continue
        m = normals[members].sum(axis=0)
        m /= np.linalg.norm(m)
        c = points[members].mean(axis=0)
        # linked pairs chain around a finely sampled curved surface: the whole group must be one plane
        if np.abs((points[members] - c) @ m).max() > tol or (normals[members] @ m).min() < np.cos(angle):
            continue
        in_plane = (points[members] - c) - np.outer((points[members] - c) @ m, m)
        widths = np.linalg.svd(in_plane, compute_uv=False)[:2] / np.sqrt(len(members))
        if widths[1] < spread:
            continue
        label[members] = len(normal)
        normal.append(m)
        offset.append(float(m @ c))
        hulls.append(_in_plane_hull(points[members], m))
    return PlanarFaces(label, np.array(normal).reshape(-1, 3), np.array(offset), hulls)


def _in_plane_hull(points: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """The 2-D hull of points on a plane, as 3-D half-spaces (rows [a, c]: a . x + c <= 0 inside; a is
    in the plane, so the test ignores the distance from the plane)."""
    e1 = np.cross(normal, [1.0, 0.0, 0.0] if abs(normal[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal, e1)
    eq = ConvexHull(np.column_stack([points @ e1, points @ e2])).equations  # [a2, c]: a2 . uv + c <= 0
    return np.column_stack([np.outer(eq[:, 0], e1) + np.outer(eq[:, 1], e2), eq[:, 2]])


@dataclass(frozen=True)
class ContactFaces:
    """What sharpen needs of the contacts alone, before any mesh: their planar faces and spacing."""

    faces: PlanarFaces
    spacing: float  # median distance from a contact to its nearest neighbour


def contact_faces(points: np.ndarray, normals: np.ndarray, angle: float, tol: float) -> ContactFaces:
    """The planar faces among contacts (N, 3) with unit normals (N, 3); `angle` and `tol`: how far normals
    and positions of one face may scatter."""
    spacing = float(np.median(cKDTree(points).query(points, k=2)[0][:, 1]))
    return ContactFaces(planar_faces(points, normals, angle, tol, spread=SPREAD * spacing), spacing)

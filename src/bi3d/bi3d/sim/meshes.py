"""Low-poly visual meshes of the Franka Panda, generated on first use into a cache folder.

Why: with ER_TINY_RENDERER the rasteriser runs its vertex shader on every triangle of
every visual shape for every camera, with no culling, and the two Pandas' CAD visual
meshes (~102k triangles per arm) were four fifths of a five-camera observation
(docs/results/sim.md). Collision meshes, joints and inertias are what physics, IK and
planning read; they stay pybullet_data's own, so only the pictures change.

How: every (object, material) segment of each visual ``.obj`` is decimated on its own by
quadric edge collapse (``fast_simplification``, pinned in requirements.txt), so part
boundaries and material names survive. PyBullet colours these meshes through texture
coordinates into ``colors.png`` (one texture per file), a palette of flat colours, so
each new face takes the one texture coordinate of the nearest original face of its
segment (``face_texcoords``), and segments that had none keep none. Normals are
recomputed per corner with a crease angle (smooth across gentle curvature, sharp at CAD
edges), as the originals are. A copy of ``panda.urdf`` points its visual meshes at the
decimated files and its collision meshes at the originals (absolute paths).

Where: ``$BI3D_MESH_CACHE`` or ``$XDG_CACHE_HOME/bi3d/meshes`` (default
``~/.cache/bi3d/meshes``), one folder per hash of the input files, the face fraction,
the generator version and the decimation library's version; the folder is built in a
temporary sibling and renamed into place, so concurrent processes never see a half
written one, and a finished folder is reused as it is.
"""

from __future__ import annotations

import functools
import hashlib
import os
import re
import shutil
import tempfile
from dataclasses import dataclass, field
from importlib.metadata import version
from pathlib import Path

import numpy as np
import pybullet_data
from scipy.spatial import cKDTree

PANDA_DIR = Path(pybullet_data.getDataPath()) / "franka_panda"
PANDA_URDF = PANDA_DIR / "panda.urdf"
# Bump when the output of ``decimate_obj`` or ``write_urdf`` changes for the same inputs:
# it is part of the cache key.
GENERATOR_VERSION = 4
# Segments never go below this many faces, and smaller ones keep their geometry: a small
# part decimated to a handful of triangles loses its shape.
MIN_SEGMENT_FACES = 64
# Per-file floors on the fraction of faces kept, for the parts the policy looks at most.
# The fingers fill the wrist cameras' views (decimated to a tenth, the wrist views' finger
# silhouettes lost ~40% of their pixels) and are 624 faces each: copied as they are. The
# hand's grey band sits a fraction of a millimetre inside its white shell; at a tenth the
# shell covered most of it (the front view's hand lost ~280 of its ~300 grey pixels at
# 256², a quarter keeps all but a few).
MIN_FILE_FRACTION = {"finger.obj": 1.0, "hand.obj": 0.25}
# Corners whose faces differ by more than this share no normal (a visible CAD edge).
CREASE_ANGLE_DEG = 40.0
_MESH_RE = re.compile(r'filename="package://meshes/(visual|collision)/([^"]+)"')


@dataclass
class ObjSegment:
    """Faces of one ``o`` object drawn with one ``usemtl`` material, as in the file."""

    obj_name: str
    material: str
    # Per triangle, per corner: (position, texture coordinate, -1); 0-based, -1 = none.
    # The file's normals are not read: decimated faces get their own (``crease_normals``).
    faces: list[list[tuple[int, int, int]]] = field(default_factory=list)


@dataclass
class ObjMesh:
    """The parts of a Wavefront file PyBullet's loader reads (lines ``l`` are dropped)."""

    mtllib: str
    positions: np.ndarray  # (V, 3)
    texcoords: np.ndarray  # (T, 2)
    segments: list[ObjSegment]

    @property
    def num_faces(self) -> int:
        return sum(len(s.faces) for s in self.segments)


def read_obj(path: Path) -> ObjMesh:
    """Parse positions, texture coordinates and faces grouped by (object, material).

    Polygons are fanned into triangles; indices become 0-based (-1 = absent).
    """
    positions: list[list[float]] = []
    texcoords: list[list[float]] = []
    segments: list[ObjSegment] = []
    mtllib, obj_name, material = "", "", ""
    current: ObjSegment | None = None
    for line in path.read_text().splitlines():
        parts = line.split()
        if not parts:
            continue
        tag = parts[0]
        if tag == "v":
            positions.append([float(x) for x in parts[1:4]])
        elif tag == "vt":
            texcoords.append([float(x) for x in parts[1:3]])
        elif tag == "mtllib":
            mtllib = parts[1]
        elif tag in ("o", "g"):
            obj_name, current = parts[1] if len(parts) > 1 else "", None
        elif tag == "usemtl":
            material, current = parts[1], None
        elif tag == "f":
            if current is None:
                current = ObjSegment(obj_name, material)
                segments.append(current)
            corners = [_corner(c, len(positions), len(texcoords)) for c in parts[1:]]
            for i in range(1, len(corners) - 1):
                current.faces.append([corners[0], corners[i], corners[i + 1]])
    return ObjMesh(mtllib, np.array(positions, dtype=np.float64).reshape(-1, 3),
                   np.array(texcoords, dtype=np.float64).reshape(-1, 2), segments)


def _corner(token: str, nv: int, nt: int) -> tuple[int, int, int]:
    fields = [*token.split("/"), "", ""][:3]

    def index(s: str, n: int) -> int:
        if not s:
            return -1
        i = int(s)
        return i - 1 if i > 0 else n + i

    return index(fields[0], nv), index(fields[1], nt), -1


def decimate_obj(src: Path, dst: Path, face_fraction: float) -> tuple[int, int]:
    """Write a decimated copy of ``src`` to ``dst``; returns (faces before, after).

    Each segment keeps ``face_fraction`` of its faces (at least ``MIN_SEGMENT_FACES``).
    """
    import fast_simplification

    mesh = read_obj(src)
    out_v: list[np.ndarray] = []
    out_vt: list[np.ndarray] = []
    out_vn: list[np.ndarray] = []
    blocks: list[tuple[ObjSegment, np.ndarray, bool]] = []  # segment, (F, 3, 3) indices
    nv = nt = nn = 0
    for seg in mesh.segments:
        corners = np.array(seg.faces, dtype=np.int64)  # (F, 3, 3)
        used, local = np.unique(corners[:, :, 0], return_inverse=True)
        pts, tris = mesh.positions[used], local.reshape(-1, 3)
        target = max(round(face_fraction * len(tris)), MIN_SEGMENT_FACES)
        if target < len(tris):
            pts, tris = fast_simplification.simplify(pts, tris, target_count=target)
        pts, tris = _drop_degenerate(np.asarray(pts, dtype=np.float64),
                                     np.asarray(tris, dtype=np.int64))
        has_uv = bool((corners[:, :, 1] >= 0).all()) and len(mesh.texcoords) > 0
        idx = np.full((len(tris), 3, 3), -1, dtype=np.int64)
        idx[:, :, 0] = tris + nv
        if has_uv:
            uv, uv_index = face_texcoords(mesh, corners, pts, tris)
            out_vt.append(uv)
            idx[:, :, 1] = uv_index[:, None] + nt
            nt += len(uv)
        normals, normal_index = crease_normals(pts, tris, CREASE_ANGLE_DEG)
        idx[:, :, 2] = normal_index + nn
        out_v.append(pts)
        out_vn.append(normals)
        nv, nn = nv + len(pts), nn + len(normals)
        blocks.append((seg, idx, has_uv))
    _write_obj(dst, mesh.mtllib, out_v, out_vt, out_vn, blocks)
    return mesh.num_faces, sum(len(b[1]) for b in blocks)


def face_texcoords(mesh: ObjMesh, corners: np.ndarray, pts: np.ndarray, tris: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """One texture coordinate per new face: (U, 2) unique coordinates, (F,) indices.

    The texture is a palette of flat colours (white shell, grey joints, black parts), and
    a segment's texture coordinates may jump between palette cells from one vertex to
    the next; interpolating across a large decimated face would sweep through cells in
    between and paint stripes of the wrong colour. So a face takes one colour: the
    coordinate at the centroid of the original face nearest to its own centroid.
    """
    orig_centroids = mesh.positions[corners[:, :, 0]].mean(axis=1)
    orig_uv = mesh.texcoords[corners[:, :, 1]].mean(axis=1)
    _, nearest = cKDTree(orig_centroids).query(pts[tris].mean(axis=1))
    uv, inverse = np.unique(np.round(orig_uv[nearest], 6), axis=0, return_inverse=True)
    return uv, inverse.reshape(-1)


def _drop_degenerate(pts: np.ndarray, tris: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Remove zero-area and repeated-index triangles and the vertices no face uses."""
    if len(tris) == 0:
        return pts[:0], tris
    a, b, c = (pts[tris[:, i]] for i in range(3))
    area2 = np.linalg.norm(np.cross(b - a, c - a), axis=1)
    distinct = (tris[:, 0] != tris[:, 1]) & (tris[:, 1] != tris[:, 2]) & \
        (tris[:, 0] != tris[:, 2])
    tris = tris[distinct & (area2 > 1e-14)]
    used, local = np.unique(tris, return_inverse=True)
    return pts[used], local.reshape(-1, 3)


def crease_normals(pts: np.ndarray, tris: np.ndarray, crease_deg: float
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Per-corner normals: (N, 3) unique unit normals and (F, 3) indices into them.

    A corner averages (area-weighted) the normals of the faces around its vertex that
    lie within ``crease_deg`` of its own face, so curved surfaces shade smoothly and
    CAD edges stay sharp.
    """
    if len(tris) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    cross = np.cross(pts[tris[:, 1]] - pts[tris[:, 0]], pts[tris[:, 2]] - pts[tris[:, 0]])
    unit = cross / np.maximum(np.linalg.norm(cross, axis=1, keepdims=True), 1e-300)
    # Faces around each vertex, padded to the largest valence with -1.
    vert = tris.reshape(-1)
    face = np.repeat(np.arange(len(tris)), 3)
    order = np.argsort(vert, kind="stable")
    vert_sorted, face_sorted = vert[order], face[order]
    counts = np.bincount(vert_sorted, minlength=len(pts))
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    slot = np.arange(len(vert_sorted)) - starts[vert_sorted]
    ring = np.full((len(pts), counts.max()), -1, dtype=np.int64)
    ring[vert_sorted, slot] = face_sorted
    around = ring[vert]  # (3F, D) faces around each corner's vertex
    valid = around >= 0
    around_safe = np.where(valid, around, 0)
    cos = np.einsum("cj,cdj->cd", unit[face], unit[around_safe])
    keep = valid & (cos >= np.cos(np.radians(crease_deg)))
    summed = np.einsum("cd,cdj->cj", keep.astype(np.float64), cross[around_safe])
    length = np.linalg.norm(summed, axis=1, keepdims=True)
    normals = np.where(length > 0, summed / np.maximum(length, 1e-300), unit[face])
    normals = np.round(normals, 5)
    uniq, inverse = np.unique(normals, axis=0, return_inverse=True)
    return uniq, inverse.reshape(-1, 3)


def _write_obj(dst: Path, mtllib: str, v: list[np.ndarray], vt: list[np.ndarray],
               vn: list[np.ndarray], blocks: list[tuple[ObjSegment, np.ndarray, bool]]) -> None:
    lines = [f"# decimated by bi3d.sim.meshes (generator {GENERATOR_VERSION})"]
    if mtllib:
        lines.append(f"mtllib {mtllib}")
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in np.concatenate(v)]
    if vt:
        lines += [f"vt {s:.6f} {t:.6f}" for s, t in np.concatenate(vt)]
    lines += [f"vn {x:.5f} {y:.5f} {z:.5f}" for x, y, z in np.concatenate(vn)]
    for seg, idx, has_uv in blocks:
        lines += [f"o {seg.obj_name}" if seg.obj_name else "o part"]
        if seg.material:
            lines.append(f"usemtl {seg.material}")
        one = idx + 1
        if has_uv:
            lines += [" ".join(["f"] + [f"{c[0]}/{c[1]}/{c[2]}" for c in tri]) for tri in one]
        else:
            lines += [" ".join(["f"] + [f"{c[0]}//{c[2]}" for c in tri]) for tri in one]
    dst.write_text("\n".join(lines) + "\n")


def visual_mesh_files(urdf: Path = PANDA_URDF) -> list[str]:
    """File names of the URDF's ``meshes/visual`` meshes, in order of appearance."""
    names = [m.group(2) for m in _MESH_RE.finditer(urdf.read_text()) if m.group(1) == "visual"]
    return list(dict.fromkeys(names))


def cache_root() -> Path:
    """Folder the generated meshes live in (``$BI3D_MESH_CACHE`` overrides it)."""
    if os.environ.get("BI3D_MESH_CACHE"):
        return Path(os.environ["BI3D_MESH_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "bi3d" / "meshes"


def cache_key(face_fraction: float, urdf: Path = PANDA_URDF) -> str:
    """Hash of every input of the generator: files, fraction, versions."""
    h = hashlib.sha256()
    h.update(f"gen={GENERATOR_VERSION};fraction={face_fraction!r};min={MIN_SEGMENT_FACES};"
             f"crease={CREASE_ANGLE_DEG};floors={sorted(MIN_FILE_FRACTION.items())};fast_simplification="
             f"{version('fast_simplification')}".encode())
    visual = urdf.parent / "meshes" / "visual"
    for path in [urdf, *sorted(visual.iterdir())]:
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def write_urdf(src: Path, dst: Path, visual_dir: str) -> None:
    """Copy ``src`` with visual meshes under ``visual_dir`` (relative to ``dst``) and
    collision meshes at their original absolute paths."""
    def repl(m: re.Match[str]) -> str:
        kind, name = m.group(1), m.group(2)
        if kind == "visual":
            return f'filename="{visual_dir}/{name}"'
        return f'filename="{(src.parent / "meshes" / kind / name).as_posix()}"'

    dst.write_text(_MESH_RE.sub(repl, src.read_text()))


def _generate(folder: Path, face_fraction: float, urdf: Path) -> None:
    visual = urdf.parent / "meshes" / "visual"
    out = folder / "meshes" / "visual"
    out.mkdir(parents=True)
    report = []
    for path in sorted(visual.iterdir()):
        fraction = max(face_fraction, MIN_FILE_FRACTION.get(path.name, 0.0))
        if path.suffix == ".obj" and fraction < 1.0:
            before, after = decimate_obj(path, out / path.name, fraction)
            report.append(f"{path.name} {before} {after}")
        else:  # full-detail meshes, the .mtl files and the colour texture they name
            shutil.copy2(path, out / path.name)
    (folder / "faces.txt").write_text("\n".join(report) + "\n")
    write_urdf(urdf, folder / urdf.name, "meshes/visual")


@functools.lru_cache(maxsize=8)
def _low_poly_urdf(face_fraction: float, root: Path, urdf: Path) -> Path:
    folder = root / f"panda-{cache_key(face_fraction, urdf)}"
    if not (folder / urdf.name).is_file():
        root.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=".panda-", dir=root))
        try:
            _generate(tmp, face_fraction, urdf)
            try:
                tmp.rename(folder)
            except OSError:  # another process finished first: use its folder
                if not (folder / urdf.name).is_file():
                    raise
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    return folder / urdf.name


def panda_urdf(face_fraction: float) -> str:
    """Path of the Panda URDF whose visual meshes keep ``face_fraction`` of their faces.

    1.0 is pybullet_data's own file; below it, the decimated copy in ``cache_root()``,
    generated on the first call for that fraction and reused afterwards.
    """
    if not 0.0 < face_fraction <= 1.0:
        raise ValueError(f"face_fraction={face_fraction}: use a value in (0, 1]")
    if face_fraction == 1.0:
        return str(PANDA_URDF)
    return str(_low_poly_urdf(float(face_fraction), cache_root(), PANDA_URDF))

"""The Panda model the viewer draws: pybullet_data's ``franka_panda/panda.urdf`` via yourdfpy.

Loading parses the URDF and its meshes (about 2 s here), so the viewer does it in its own thread.
The visual meshes (about 100,000 triangles, 9 MB of OBJ) are decimated to about a tenth, in
one flat colour per piece, once; the result is cached on disk (:func:`mesh_cache_dir`).
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.sim.robot import HOME_Q, JOINT_NAMES

Array = NDArray[np.float64]
logger = logging.getLogger(__name__)


def panda_urdf_path() -> Path:
    """Where pybullet_data keeps the Panda URDF (the one the simulation loads)."""
    import pybullet_data

    return Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"


def load_panda_urdf(path: Path | None = None) -> Any:
    """The Panda as a ``yourdfpy.URDF`` with its visual meshes.

    pybullet_data's URDF names its meshes ``package://...`` relative to the URDF's folder, which
    yourdfpy cannot resolve by itself, hence the filename handler (yourdfpy calls it with a
    keyword argument ``fname``).
    """
    import yourdfpy

    urdf_path = panda_urdf_path() if path is None else Path(path)
    folder = urdf_path.parent

    def resolve(fname: str) -> str:
        return str(folder / fname.replace("package://", ""))

    return yourdfpy.URDF.load(urdf_path, filename_handler=resolve)


def joint_index(actuated: tuple[str, ...] | list[str]) -> NDArray[np.intp]:
    """Index into the simulation's joint vector (:data:`app.sim.robot.JOINT_NAMES`) of each of
    the URDF's ``actuated`` joints (the second finger mimics the first, so the URDF has 8)."""
    missing = [name for name in actuated if name not in JOINT_NAMES]
    if missing:
        raise ValueError(f"actuated: joints unknown to the simulation: {missing}")
    return np.array([JOINT_NAMES.index(name) for name in actuated], dtype=np.intp)


def home_joints() -> NDArray[np.float64]:
    """The simulation's joint vector (9,) at the home posture, fingers open."""
    from app.sim.robot import FINGER_OPEN

    return np.r_[HOME_Q, FINGER_OPEN, FINGER_OPEN].astype(np.float64)


#: Fraction of each visual mesh's triangles the viewer keeps (the Panda's visual meshes hold
#: about 100,000 triangles: software WebGL draws the decimated arm, about 6,000, many times
#: faster).
KEEP_FRACTION = 0.03
#: Meshes with fewer triangles than this are kept whole.
KEEP_WHOLE_BELOW = 120
#: Bump when the decimation changes, so old cache files are not reused.
CACHE_VERSION = 2


def mesh_cache_dir() -> Path:
    """Where decimated meshes are kept between runs: ``$RPDMP_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/rpdmp`` (``~/.cache/rpdmp``), subfolder ``meshes``."""
    import os

    root = os.environ.get("RPDMP_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"),
        "rpdmp",
    )
    return Path(root) / "meshes"


def _flat_color(mesh: Any) -> NDArray[np.uint8]:
    """One RGBA colour for a mesh piece (the median of its texture or vertex colours)."""
    try:
        colors = np.asarray(mesh.visual.to_color().vertex_colors, dtype=float)
    except Exception:  # no usable visual: a neutral grey
        colors = np.zeros((0, 4))
    if colors.ndim != 2 or len(colors) == 0:
        return np.array([200, 200, 200, 255], dtype=np.uint8)
    rgba = np.median(colors[:, :4], axis=0)
    rgba[3] = 255
    return np.clip(np.round(rgba), 0, 255).astype(np.uint8)


def _decimate(vertices: Array, faces: NDArray[np.int64]) -> tuple[Array, NDArray[np.int64]]:
    import fast_simplification

    if len(faces) < KEEP_WHOLE_BELOW:
        return vertices, faces
    target = max(KEEP_WHOLE_BELOW, round(KEEP_FRACTION * len(faces)))
    v, f = fast_simplification.simplify(
        vertices.astype(np.float32), faces.astype(np.int32), 1.0 - target / len(faces)
    )
    if len(f) == 0:  # a piece the simplifier gave up on: keep it
        return vertices, faces
    return np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int64)


def _cache_key(urdf_path: Path, names: list[str], counts: list[int]) -> str:
    import hashlib

    h = hashlib.sha256(f"v{CACHE_VERSION} {KEEP_FRACTION} {KEEP_WHOLE_BELOW}".encode())
    h.update(urdf_path.read_bytes())
    for name, count in zip(names, counts, strict=True):
        h.update(f"{name}:{count};".encode())
    return h.hexdigest()[:16]


def decimate_meshes(urdf: Any, urdf_path: Path | None = None, cache: Path | None = None) -> int:
    """Replace every visual mesh of ``urdf`` (a ``yourdfpy.URDF``) by a decimated copy in one
    flat colour; the result is computed once and kept in ``cache`` (default
    :func:`mesh_cache_dir`). Returns the number of triangles left.

    A cache file that cannot be read or written is ignored (the meshes are decimated again).
    """
    import trimesh

    scene = urdf.scene
    names = [str(n) for n in scene.geometry]
    meshes = [scene.geometry[n] for n in names]
    counts = [len(m.faces) for m in meshes]
    path = panda_urdf_path() if urdf_path is None else Path(urdf_path)
    folder = mesh_cache_dir() if cache is None else Path(cache)
    file = folder / f"panda-{_cache_key(path, names, counts)}.npz"
    pieces: dict[str, Any] | None = None
    try:
        with np.load(file) as stored:
            pieces = {k: stored[k] for k in stored.files}
    except (OSError, ValueError, KeyError):
        pieces = None
    if pieces is None or any(f"{i}_f" not in pieces for i in range(len(names))):
        pieces = {}
        for i, mesh in enumerate(meshes):
            v, f = _decimate(np.asarray(mesh.vertices), np.asarray(mesh.faces))
            pieces[f"{i}_v"], pieces[f"{i}_f"] = v.astype(np.float32), f.astype(np.int32)
            pieces[f"{i}_c"] = _flat_color(mesh)
        try:
            import os
            import tempfile

            folder.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=folder, suffix=".tmp")
            with os.fdopen(fd, "wb") as out:
                np.savez_compressed(out, **pieces)
            os.replace(tmp, file)
        except OSError as exc:
            logger.info("3D viewer: decimated meshes not cached in %s: %s", folder, exc)
    # the pieces of one link (one OBJ's materials) become one mesh with per-face colours:
    # fewer draw calls, which software WebGL pays for one by one
    groups: dict[tuple[Any, bytes], list[int]] = {}
    for i, name in enumerate(names):
        parent = scene.graph.transforms.parents.get(name)
        local = np.round(np.asarray(scene.graph.get(name)[0], dtype=float), 9).tobytes()
        groups.setdefault((parent, local), []).append(i)
    total = 0
    for members in groups.values():
        vs, fs, cs, offset = [], [], [], 0
        for i in members:
            v = np.asarray(pieces[f"{i}_v"], dtype=np.float64)
            f = np.asarray(pieces[f"{i}_f"], dtype=np.int64)
            vs.append(v)
            fs.append(f + offset)
            cs.append(np.tile(np.asarray(pieces[f"{i}_c"], dtype=np.uint8), (len(f), 1)))
            offset += len(v)
        first = names[members[0]]
        scene.geometry[first] = trimesh.Trimesh(
            np.concatenate(vs), np.concatenate(fs), face_colors=np.concatenate(cs), process=False
        )
        for i in members[1:]:
            del scene.geometry[names[i]]
        total += sum(len(f) for f in fs)
    return total


#: Material of the robot's meshes: three.js's toon shading (diffuse light in three bands) costs
#: a fraction of the default physically based material in software WebGL.
ROBOT_MATERIAL = "toon3"


def link_color(mesh: Any) -> tuple[int, int, int]:
    """The colour covering most of a link's surface (the links are drawn in one colour each)."""
    try:
        colors = np.asarray(mesh.visual.face_colors, dtype=np.uint8)[:, :3]
        area = np.asarray(mesh.area_faces, dtype=float)
    except Exception:  # no usable visual: a neutral grey
        return (200, 200, 200)
    if len(colors) == 0 or len(area) != len(colors):
        return (200, 200, 200)
    unique, inverse = np.unique(colors, axis=0, return_inverse=True)
    weight = np.bincount(inverse.ravel(), weights=area, minlength=len(unique))
    r, g, b = (int(c) for c in unique[int(np.argmax(weight))])
    return (r, g, b)


class CheapMeshes:
    """What :class:`viser.extras.ViserUrdf` is given as its target so that it draws every link
    as a plain mesh in its own colour with :data:`ROBOT_MATERIAL` and flat shading (not as a
    glTF with the physically based material); everything else goes to ``server`` unchanged.

    ``colors`` are the links' colours in the order of ``urdf.scene.geometry`` (the order in
    which ViserUrdf adds the meshes).
    """

    def __init__(self, server: Any, colors: list[tuple[int, int, int]]) -> None:
        self._server = server
        self._colors = list(colors)
        self.scene = self

    def __getattr__(self, name: str) -> Any:
        return getattr(self._server.scene, name)

    def add_mesh_simple(self, name: str, vertices: Any, faces: Any, **kwargs: Any) -> Any:
        if self._colors:
            kwargs["color"] = self._colors.pop(0)
        kwargs.pop("opacity", None)
        return self._server.scene.add_mesh_simple(
            name,
            np.asarray(vertices, dtype=np.float32),
            np.asarray(faces, dtype=np.uint32),
            material=ROBOT_MATERIAL,
            flat_shading=True,
            cast_shadow=False,
            receive_shadow=False,
            **kwargs,
        )

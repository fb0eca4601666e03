"""Scene files: our ``.npz`` archive (exact round trip), ROS map_server maps and semantic floor-plan PNGs.

:func:`load_scene` dispatches on the extension and, for YAML, on the keys:

* ``.npz``: a scene written by :func:`save_scene` (every array, the scalars, the name, the rooms, ``meta``).
* ``.yaml`` / ``.yml`` with an ``image`` key: a ROS map_server occupancy map (PGM or PNG), read with
  map_server's *trinary* rule: occupied -> wall, free -> floor, unknown -> void.
* ``.yaml`` / ``.yml`` with a ``semantic`` key: an 8-bit PNG of class indices (0..40) and optionally a height
  image and room polygons, so a user can explore their own floor plan.

Images are read as displayed: image row 0 is the top of the picture, the largest ``y`` (north). Our grids use
``row = floor(y / resolution)`` (see :mod:`sea_torchrl.geometry`), so rows are flipped on loading. The map
origin of a ROS map is *not* applied (our grid origin is always world ``(0, 0)``); it is kept in
``scene.meta["ros_origin"]`` for converting poses.

Examples:
    >>> import tempfile, numpy as np
    >>> from sea_torchrl.sim.scene import Scene
    >>> sem = np.full((4, 5), 2, np.uint8); sem[0] = 1
    >>> scene = Scene.from_grids(sem, (sem == 1) * np.float32(2.5), resolution=0.1, name="demo")
    >>> path = save_scene(scene, tempfile.mkdtemp() + "/demo.npz")
    >>> back = load_scene(path)
    >>> bool((back.semantic == scene.semantic).all()), back.name
    (True, 'demo')
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import yaml

from sea_torchrl.atomic import atomic_write
from sea_torchrl.categories import FLOOR, HEIGHTS, NUM_CLASSES, VOID, WALL
from sea_torchrl.sim.scene import DEFAULT_AGENT_RADIUS, DEFAULT_STEP_HEIGHT, Room, Scene

#: Version of the ``.npz`` layout written by :func:`save_scene`; a file of another version is refused.
FORMAT_VERSION = 1
#: Arrays of a scene archive and their dtypes.
_ARRAYS = {
    "semantic": np.uint8,
    "height": np.float32,
    "decor_class": np.uint8,
    "decor_bottom": np.float32,
    "decor_top": np.float32,
    "navigable": np.bool_,
}
_SCALARS = ("resolution", "wall_height", "agent_radius", "step_height")
_KEYS = ("format_version", *_ARRAYS, *_SCALARS, "name", "room_kinds", "room_vertices", "room_offsets", "meta")
#: map_server's defaults for the optional trinary thresholds (ROS map_server documentation).
ROS_OCCUPIED_THRESH = 0.65
ROS_FREE_THRESH = 0.196
#: Wall height (m) given to walls of a loaded plan that does not say.
DEFAULT_WALL_HEIGHT = 2.5
#: Metres per unit of a 16-bit height PNG (millimetres).
DEFAULT_HEIGHT_SCALE = 0.001


def _jsonable(value):
    """numpy scalars and arrays in ``meta`` as plain JSON values."""
    if isinstance(value, (np.generic, np.ndarray)):
        return value.tolist()
    raise TypeError(f"scene.meta values must be JSON-serialisable; got {type(value).__name__}")


def save_scene(scene: Scene, path: str | Path) -> Path:
    """Write ``scene`` to a ``.npz`` archive atomically (temporary file, then ``os.replace``).

    Args:
        scene: the scene; its ``meta`` must be JSON-serialisable (numpy values are converted).
        path: destination ending in ``.npz``; its folder must exist.

    Returns:
        The path written.

    Examples:
        >>> import tempfile, numpy as np
        >>> scene = Scene.from_grids(np.full((3, 3), 2, np.uint8), np.zeros((3, 3), np.float32), 0.1)
        >>> save_scene(scene, tempfile.mkdtemp() + "/s.npz").suffix
        '.npz'
    """
    path = Path(path)
    if path.suffix != ".npz":
        raise ValueError(f"{path}: scene archives end in .npz; got {path.suffix!r}")
    polygons = [r.polygon for r in scene.rooms]
    payload = {
        "format_version": np.int64(FORMAT_VERSION),
        **{k: getattr(scene, k) for k in _ARRAYS},
        **{k: np.float64(getattr(scene, k)) for k in _SCALARS},
        "name": np.str_(scene.name),
        "room_kinds": np.array([r.kind for r in scene.rooms], dtype=np.str_),
        "room_vertices": np.concatenate(polygons).astype(np.float32)
        if polygons
        else np.zeros((0, 2), np.float32),
        "room_offsets": np.cumsum([0] + [len(p) for p in polygons]).astype(np.int64),
        "meta": np.str_(json.dumps(scene.meta, default=_jsonable)),
    }
    atomic_write(path, lambda f: np.savez_compressed(f, **payload))
    return path


def _load_npz(path: Path) -> Scene:
    if not path.is_file():
        raise ValueError(f"{path}: not a readable .npz scene archive (no such file)")
    if not zipfile.is_zipfile(path):  # np.load would read it as a pickle and blame that
        raise ValueError(
            f"{path}: not a readable .npz scene archive (not a zip archive, or a truncated one; expected a "
            "file written by save_scene)"
        )
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as err:
        first = str(err).splitlines()[0] if str(err) else type(err).__name__
        reason = "an array holds pickled objects" if "pickle" in first else f"corrupt: {first}"
        raise ValueError(f"{path}: not a readable .npz scene archive ({reason})") from None
    missing = [k for k in _KEYS if k not in data]
    if missing:
        raise ValueError(f"{path}: scene archive lacks {missing}")
    if data["format_version"].shape != () or int(data["format_version"]) != FORMAT_VERSION:
        raise ValueError(
            f"{path}: scene archive format version {data['format_version']!r}; this reader "
            f"understands version {FORMAT_VERSION}"
        )
    for key, dtype in _ARRAYS.items():
        if data[key].dtype != dtype or data[key].ndim != 2:
            raise ValueError(
                f"{path}: {key} must be a 2-D {np.dtype(dtype).name} array; got "
                f"{data[key].dtype} with shape {data[key].shape}"
            )
    offsets, vertices, kinds = data["room_offsets"], data["room_vertices"], data["room_kinds"]
    if (
        offsets.ndim != 1
        or len(offsets) != len(kinds) + 1
        or offsets[0] != 0
        or offsets[-1] != len(vertices)
        or (np.diff(offsets) < 0).any()
        or vertices.ndim != 2
        or vertices.shape[1:] != (2,)
    ):
        raise ValueError(
            f"{path}: room_offsets {offsets.tolist()} do not split room_vertices of shape "
            f"{vertices.shape} into {len(kinds)} rooms"
        )
    try:
        rooms = tuple(Room(str(k), vertices[offsets[i] : offsets[i + 1]]) for i, k in enumerate(kinds))
        return Scene(
            **{k: data[k] for k in _ARRAYS},
            **{k: float(data[k]) for k in _SCALARS},
            rooms=rooms,
            name=str(data["name"]),
            meta=json.loads(str(data["meta"])),
        )
    except (TypeError, ValueError) as err:
        raise ValueError(f"{path}: invalid scene ({err})") from err


def _read_yaml(path: Path) -> dict:
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as err:
        raise ValueError(f"{path}: cannot read YAML ({err})") from err
    if not isinstance(doc, dict):
        raise ValueError(f"{path}: expected a YAML mapping of keys; got {type(doc).__name__}")
    return doc


def _number(
    doc: dict,
    key: str,
    path: Path,
    *,
    positive: bool = False,
    within: tuple[float, float] | None = None,
    default: float | None = None,
) -> float:
    """A numeric YAML value, checked."""
    if key not in doc:
        if default is None:
            raise ValueError(f"{path}: missing key {key!r}")
        return default
    value = doc[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise ValueError(f"{path}: {key} must be a finite number; got {value!r}")
    if positive and value <= 0:
        raise ValueError(f"{path}: {key} must be > 0; got {value}")
    if within is not None and not within[0] <= value <= within[1]:
        raise ValueError(f"{path}: {key} must lie in [{within[0]}, {within[1]}]; got {value}")
    return float(value)


def _read_image(yaml_path: Path, doc: dict, key: str) -> tuple[np.ndarray, Path]:
    """The image named by ``doc[key]`` (relative to the YAML file), unchanged depth and channels."""
    name = doc.get(key)
    if not isinstance(name, str) or not name:
        raise ValueError(f"{yaml_path}: {key} must name an image file; got {name!r}")
    file = yaml_path.parent / name  # an absolute name stays absolute
    if not file.is_file():
        raise ValueError(f"{yaml_path}: {key} file {file} does not exist")
    image = cv2.imread(str(file), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise ValueError(f"{yaml_path}: cannot read {key} image {file} (not a PGM/PNG image?)")
    return image, file


def _scene(
    semantic: np.ndarray,
    height: np.ndarray,
    resolution: float,
    wall_height: float,
    agent_radius: float,
    step_height: float,
    name: str,
    rooms=(),
    meta=None,
) -> Scene:
    return Scene.from_grids(
        semantic, height, resolution, rooms=rooms, wall_height=wall_height, agent_radius=agent_radius,
        step_height=step_height, name=name, meta=meta,
    )


def _load_ros(
    path: Path, doc: dict, wall_height: float, agent_radius: float, step_height: float, name: str
) -> Scene:
    resolution = _number(doc, "resolution", path, positive=True)
    occupied = _number(doc, "occupied_thresh", path, within=(0.0, 1.0), default=ROS_OCCUPIED_THRESH)
    free = _number(doc, "free_thresh", path, within=(0.0, 1.0), default=ROS_FREE_THRESH)
    if free > occupied:
        raise ValueError(f"{path}: free_thresh {free} must not exceed occupied_thresh {occupied}")
    negate = doc.get("negate", 0)
    if negate not in (0, 1, True, False):
        raise ValueError(f"{path}: negate must be 0 or 1; got {negate!r}")
    mode = doc.get("mode", "trinary")
    if mode != "trinary":
        raise ValueError(f"{path}: only map_server mode 'trinary' is supported; got {mode!r}")
    image, file = _read_image(path, doc, "image")
    if image.dtype != np.uint8:
        raise ValueError(f"{path}: map image {file} must be 8-bit; got {image.dtype}")
    if image.ndim == 3:  # map_server averages the colour channels (alpha is ignored in trinary mode)
        image = image[..., :3].mean(axis=2)
    p = image / 255.0 if negate else (255.0 - image) / 255.0  # occupancy probability, map_server's rule
    semantic = np.full(p.shape, VOID, np.uint8)
    semantic[p > occupied] = WALL
    semantic[p < free] = FLOOR
    semantic = np.ascontiguousarray(semantic[::-1])
    height = np.where(semantic == WALL, np.float32(wall_height), np.float32(0.0)).astype(np.float32)
    meta = {"source": str(path), "ros_origin": doc.get("origin")}
    return _scene(semantic, height, resolution, wall_height, agent_radius, step_height, name, meta=meta)


def _load_semantic(
    path: Path, doc: dict, wall_height: float, agent_radius: float, step_height: float, name: str
) -> Scene:
    resolution = _number(doc, "resolution", path, positive=True)
    wall_height = _number(doc, "wall_height", path, positive=True, default=wall_height)
    image, file = _read_image(path, doc, "semantic")
    if image.dtype != np.uint8 or image.ndim != 2:
        raise ValueError(
            f"{path}: semantic image {file} must be a single-channel 8-bit PNG of class indices; "
            f"got {image.dtype} with shape {image.shape}"
        )
    if image.size and image.max() >= NUM_CLASSES:
        raise ValueError(
            f"{path}: semantic image {file} holds class index {int(image.max())} >= {NUM_CLASSES}"
        )
    semantic = np.ascontiguousarray(image[::-1])
    if "height" in doc:
        height = _load_height(path, doc, semantic.shape)
    else:
        height = HEIGHTS[semantic]
        height[semantic == WALL] = wall_height
    rooms = []
    for k, room in enumerate(doc.get("rooms") or []):
        if not isinstance(room, dict) or "kind" not in room or "polygon" not in room:
            raise ValueError(f"{path}: rooms[{k}] must be a mapping with 'kind' and 'polygon'; got {room!r}")
        try:
            rooms.append(Room(room["kind"], np.asarray(room["polygon"], np.float32)))
        except (TypeError, ValueError) as err:
            raise ValueError(f"{path}: rooms[{k}]: {err}") from err
    return _scene(
        semantic,
        height,
        resolution,
        wall_height,
        agent_radius,
        step_height,
        name,
        rooms,
        {"source": str(path)},
    )


def _load_height(path: Path, doc: dict, shape: tuple[int, int]) -> np.ndarray:
    """Heights (m) from a float ``.npy`` or a 16-bit PNG times ``height_scale``, rows flipped like the PNG."""
    name = doc["height"]
    if isinstance(name, str) and name.endswith(".npy"):
        file = path.parent / name
        try:
            height = np.load(file, allow_pickle=False)
        except (OSError, ValueError) as err:
            raise ValueError(f"{path}: cannot read height array {file} ({err})") from err
        if height.dtype.kind != "f":
            raise ValueError(f"{path}: height array {file} must hold floats (metres); got {height.dtype}")
    else:
        image, file = _read_image(path, doc, "height")
        if image.dtype != np.uint16 or image.ndim != 2:
            raise ValueError(
                f"{path}: height image {file} must be a single-channel 16-bit PNG; got {image.dtype} "
                f"with shape {image.shape}"
            )
        height = image * _number(doc, "height_scale", path, positive=True, default=DEFAULT_HEIGHT_SCALE)
    if height.shape != shape:
        raise ValueError(f"{path}: height {file} has shape {height.shape}; the semantic image has {shape}")
    height = np.ascontiguousarray(height[::-1], dtype=np.float32)
    if not np.isfinite(height).all() or (height < 0).any():
        raise ValueError(f"{path}: height {file} must be finite and >= 0 metres")
    return height


def load_scene(
    path: str | Path,
    *,
    wall_height: float = DEFAULT_WALL_HEIGHT,
    agent_radius: float | None = None,
    step_height: float | None = None,
    name: str | None = None,
) -> Scene:
    """Read a scene file (see the module docstring for the formats).

    Args:
        path: ``.npz`` (from :func:`save_scene`) or ``.yaml`` / ``.yml`` (ROS map or semantic plan).
        wall_height: metres given to walls of a ROS map or of a semantic plan without ``wall_height``.
        agent_radius: metres, for ``navigable``; default: the archive's own, else 0.18.
        step_height: metres, for ``navigable``; default: the archive's own, else 0.1.
        name: the scene's label; default: the archive's own, else the file stem.

    Returns:
        The scene; ``meta["source"]`` names the YAML file of a loaded plan.

    Raises:
        ValueError: naming the file and what is wrong (unknown extension, missing key, unreadable image,
            wrong dtype or shape, class index >= 41, non-positive resolution, wrong archive version...).

    Examples:
        >>> load_scene("plan.txt")
        Traceback (most recent call last):
        ...
        ValueError: plan.txt: unknown scene file extension '.txt'; expected .npz, .yaml or .yml
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".npz":
        scene = _load_npz(path)
        scene = scene.with_agent(
            scene.agent_radius if agent_radius is None else agent_radius,
            scene.step_height if step_height is None else step_height,
        )
        if name is not None:
            scene = replace(scene, name=name)
        return scene
    if suffix not in (".yaml", ".yml"):
        raise ValueError(
            f"{path}: unknown scene file extension {path.suffix!r}; expected .npz, .yaml or .yml"
        )
    doc = _read_yaml(path)
    if not wall_height > 0:
        raise ValueError(f"wall_height must be > 0 metres; got {wall_height}")
    args = (
        wall_height,
        DEFAULT_AGENT_RADIUS if agent_radius is None else agent_radius,
        DEFAULT_STEP_HEIGHT if step_height is None else step_height,
        path.stem if name is None else name,
    )
    if "image" in doc:
        return _load_ros(path, doc, *args)
    if "semantic" in doc:
        return _load_semantic(path, doc, *args)
    raise ValueError(
        f"{path}: neither a ROS map (key 'image') nor a semantic plan (key 'semantic'); "
        f"keys are {sorted(doc)}"
    )


__all__ = ["FORMAT_VERSION", "load_scene", "save_scene"]

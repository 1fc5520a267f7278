"""Writing the bake back into the stage, the USD way, atomically.

Default: a sibling binary layer ``<stem>.selfshadow.usdc`` with the bake's
opinions, inserted as the strongest sublayer of the root layer (which gains
that one line). ``in_place``: the opinions go into the root layer.
``output``: a new root layer holding the opinions and sublayering the
original, which is left untouched. Every file is written to a temporary name
and renamed (``hairusd.io.atomic``), keeping a replaced file's mode; if anything
fails, files created so far are removed and the stage's files are as they
were. A file whose mode bits make it read-only is refused unless
``allow_read_only``. Commits of one stage are serialised by a lock on its root
layer file, and each reads the root's sublayers afresh, so two bakes at once
both succeed and the root names the bake layer once.
"""
from __future__ import annotations

import contextlib
import datetime as _dt
import fcntl
import os
import shutil
import stat

from pxr import Sdf, Tf, Vt

from hairusd import __version__, tokens
from hairusd.errors import InputError
from hairusd.io import atomic

BAKE_SUFFIX = ".selfshadow.usdc"


def _check_writable(path: str, what: str) -> None:
    directory = os.path.dirname(os.path.abspath(path))
    if not os.access(directory, os.W_OK):
        raise InputError(f"{path}: cannot write the {what}: folder {directory} is not writable")
    if os.path.exists(path) and not os.access(path, os.W_OK):
        raise InputError(f"{path}: cannot write the {what}: the file is read-only")


def _check_mode(path: str, what: str, allow_read_only: bool) -> None:
    """Refuse a file whose mode bits are read-only (chmod 444), whoever runs the bake, unless allowed."""
    if not allow_read_only and atomic.is_read_only(path):
        mode = stat.S_IMODE(os.stat(path).st_mode)
        raise InputError(f"{path}: the {what} is read-only (mode {mode:o}); not changed "
                         f"(--allow-read-only writes it anyway and keeps its mode)")


@contextlib.contextmanager
def stage_lock(root_path: str):
    """An exclusive flock on the root layer file itself (no lock file left beside it). A commit
    replaces that file with a new one: a waiter that locked the old one locks again."""
    while True:
        try:
            fd = os.open(root_path, os.O_RDONLY)
        except OSError as exc:
            raise InputError(f"{root_path}: cannot open the root layer: {exc.strerror}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            if os.fstat(fd).st_ino == os.stat(root_path).st_ino:
                break
        except BaseException:
            os.close(fd)
            raise
        os.close(fd)
    try:
        yield
    finally:
        os.close(fd)


def _export(layer: Sdf.Layer, tmp: str, target: str) -> None:
    """Export `layer` to the temporary `tmp` for `target`: one line naming `target` if it fails
    (usd-core's error is several lines of its own source locations)."""
    try:
        ok = layer.Export(tmp)
    except Tf.ErrorException:
        ok = False
    if not ok:
        raise atomic.library_write_error(target, tmp)


def author_bake(layer: Sdf.Layer, bakes, scale: float, stats: dict, time_code: float | None) -> None:
    """Author the bake's opinions (overs) for every baked prim into `layer`."""
    stamp = _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()
    with Sdf.ChangeBlock():
        for bake in bakes:
            path = Sdf.Path(bake.hair.path)
            spec = Sdf.CreatePrimInLayer(layer, path)
            if spec.specifier != Sdf.SpecifierDef:
                spec.specifier = Sdf.SpecifierOver
            api = spec.GetInfo("apiSchemas") if spec.HasInfo("apiSchemas") else Sdf.TokenListOp()
            if tokens.HAIR_API not in api.prependedItems and tokens.HAIR_API not in api.explicitItems:
                api.prependedItems = list(api.prependedItems) + [tokens.HAIR_API]
                spec.SetInfo("apiSchemas", api)
            normal, depth = getattr(bake, "usd_values", None) or (Vt.Vec3fArray.FromNumpy(bake.normal),
                                                                   Vt.FloatArray.FromNumpy(bake.depth))
            for name, type_name, value in (
                (tokens.SELF_SHADOW_NORMAL, Sdf.ValueTypeNames.Normal3fArray, normal),
                (tokens.SELF_SHADOW_DEPTH, Sdf.ValueTypeNames.FloatArray, depth),
            ):
                attr = layer.GetAttributeAtPath(path.AppendProperty(name)) or Sdf.AttributeSpec(spec, name, type_name)
                attr.SetInfo("interpolation", "vertex")
                if time_code is None:
                    attr.default = value
                else:
                    layer.SetTimeSample(attr.path, time_code, value)
            # the scale normalises this frame's depths: sampled with them (each frame has its own)
            attr = layer.GetAttributeAtPath(path.AppendProperty(tokens.SELF_SHADOW_SCALE)) or \
                Sdf.AttributeSpec(spec, tokens.SELF_SHADOW_SCALE, Sdf.ValueTypeNames.Float)
            if time_code is None:
                attr.default = float(scale)
            else:
                layer.SetTimeSample(attr.path, time_code, float(scale))
            for name, type_name, value in (
                (tokens.BAKE_RESOLUTION, Sdf.ValueTypeNames.Int, int(stats["resolution"])),
                (tokens.BAKE_VOXEL_SIZE, Sdf.ValueTypeNames.Float, float(stats["voxel_size"])),
                (tokens.BAKE_DIRECTIONS, Sdf.ValueTypeNames.Int, int(stats["directions"])),
                (tokens.BAKE_TIME, Sdf.ValueTypeNames.String, stamp),
                (tokens.BAKE_VERSION, Sdf.ValueTypeNames.String, __version__),
            ):
                attr = layer.GetAttributeAtPath(path.AppendProperty(name)) or \
                    Sdf.AttributeSpec(spec, name, type_name, Sdf.VariabilityUniform)
                attr.default = value


def _is_crate_file(path: str) -> bool:
    with open(path, "rb") as f:
        return f.read(8) == b"PXR-USDC"


def _export_with_sublayer(root: Sdf.Layer, entry: str, dest: str) -> None:
    """Write `root` to `dest` with `entry` as its first (strongest) sublayer.

    A crate file is copied and the copy saved over itself: Sdf then rewrites only the file's
    structural sections (a few KB), keeping every value where it is, where exporting the layer
    re-encodes all of them (2.5 s for a 250 MB root layer). The copy is private, so the root stays
    whole whatever happens; a text layer, or one with unsaved edits, is exported as before.
    """
    if not root.dirty and _is_crate_file(root.realPath):
        try:
            shutil.copyfile(root.realPath, dest)
        except OSError as exc:
            raise atomic.write_error(root.realPath, exc) from None
        copy = Sdf.Layer.FindOrOpen(dest)
        if copy is not None:
            copy.subLayerPaths.insert(0, entry)
            try:
                saved = copy.Save()
            except Tf.ErrorException:
                saved = False
            del copy
            if saved:
                return
    edited = Sdf.Layer.CreateAnonymous(os.path.splitext(root.realPath)[1])
    edited.TransferContent(root)
    edited.subLayerPaths.insert(0, entry)
    _export(edited, dest, root.realPath)


def _same_sublayer(entry: str, root: Sdf.Layer, target: str) -> bool:
    resolved = entry if os.path.isabs(entry) else os.path.join(os.path.dirname(root.realPath), entry)
    return os.path.normpath(resolved) == os.path.normpath(target)


class BakeWriter:
    """Collects a bake (one or many frames) into its layer, then commits the files atomically.

    After commit(), ``target`` is the layer written and ``edited`` the root layer that gained the
    bake layer as a subLayer (None where it already had it, or in the other modes)."""

    def __init__(self, root: Sdf.Layer, mode: str = "sibling", output: str | None = None,
                 allow_read_only: bool = False):
        if not root.realPath:
            raise InputError(f"{root.identifier}: the stage's root layer is not a file; cannot bake into it")
        if not root.permissionToEdit or not root.permissionToSave:
            raise InputError(f"{root.realPath}: the root layer is read-only")
        self.root, self.mode, self.edited, self.allow_read_only = root, mode, None, allow_read_only
        root_path = root.realPath
        if mode == "in_place":
            _check_writable(root_path, "root layer")
            _check_mode(root_path, "root layer", allow_read_only)
            self.target = root_path
            self.layer = Sdf.Layer.CreateAnonymous(".usda")
            self.layer.TransferContent(root)
        elif mode == "output":
            if not output:
                raise InputError("--output needs a layer path")
            self.target = os.path.abspath(output)
            if os.path.normpath(self.target) == os.path.normpath(root_path):
                raise InputError(f"{output}: --output must differ from the stage (use --in-place)")
            _check_writable(self.target, "output layer")
            _check_mode(self.target, "output layer", allow_read_only)
            self.layer = Sdf.Layer.CreateAnonymous(os.path.splitext(self.target)[1] or ".usda")
            rel = os.path.relpath(root_path, os.path.dirname(self.target))
            self.layer.subLayerPaths.append(rel)
            # a sublayer's layer metadata does not compose: the new root carries all of the old one's
            # (units, up axis, default prim, time range, renderSettingsPrimPath, doc, customLayerData...)
            for key in root.pseudoRoot.ListInfoKeys():
                if key not in ("subLayers", "subLayerOffsets"):
                    self.layer.pseudoRoot.SetInfo(key, root.pseudoRoot.GetInfo(key))
        else:
            stem = os.path.splitext(root_path)[0]
            self.target = stem + BAKE_SUFFIX
            _check_writable(self.target, "bake layer")
            _check_mode(self.target, "bake layer", allow_read_only)
            if not self._names_target():
                _check_writable(root_path, "root layer (it gains one sublayer line)")
                _check_mode(root_path, "root layer (it would gain one sublayer line)", allow_read_only)
            self.layer = Sdf.Layer.CreateAnonymous(".usdc")  # a fresh layer: re-baking leaves nothing stale

    def _names_target(self) -> bool:
        return any(_same_sublayer(e, self.root, self.target) for e in self.root.subLayerPaths)

    def add(self, bakes, scale: float, stats: dict, time_code: float | None = None) -> None:
        author_bake(self.layer, bakes, scale, stats, time_code)

    def commit(self) -> str:
        """Write the files under the stage's lock; SIGINT and SIGTERM wait for the renames."""
        with stage_lock(self.root.realPath):
            return self._commit()

    def _commit(self) -> str:
        created: list[str] = []
        try:
            tmp = atomic.temp_beside(self.target, create=False)
            created.append(tmp)
            _export(self.layer, tmp, self.target)
            renames = [(tmp, self.target)]
            if self.mode == "sibling":
                self.root.Reload()  # another bake may have committed since the stage was read
                if not self._names_target():
                    _check_mode(self.root.realPath, "root layer (it would gain one sublayer line)",
                                self.allow_read_only)
                    root_tmp = atomic.temp_beside(self.root.realPath, create=False)
                    created.append(root_tmp)
                    _export_with_sublayer(self.root, os.path.basename(self.target), root_tmp)
                    renames.append((root_tmp, self.root.realPath))
            atomic.commit(renames)  # the layer first: the root never names a file not there
            if len(renames) > 1:
                self.edited = self.root.realPath
            if len(renames) > 1 or self.mode == "in_place":
                self.root.Reload()
            return self.target
        finally:
            for path in created:
                atomic.discard(path)

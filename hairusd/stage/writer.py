"""Writing the bake back into the stage, the USD way, atomically.

Default: a sibling binary layer ``<stem>.selfshadow.usdc`` with the bake's
opinions, inserted as the strongest sublayer of the root layer (which gains
that one line). ``in_place``: the opinions go into the root layer.
``output``: a new root layer holding the opinions and sublayering the
original, which is left untouched. Every file is written to a temporary name
and renamed; if anything fails, files created so far are removed and the
stage's files are as they were.
"""
from __future__ import annotations

import datetime as _dt
import os
import shutil
import signal
import tempfile
import threading

from pxr import Sdf, Vt

from hairusd import __version__, tokens
from hairusd.errors import InputError

BAKE_SUFFIX = ".selfshadow.usdc"


def _tmp_beside(path: str, suffix: str) -> str:
    directory = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".hairusd-", suffix=suffix, dir=directory)
    os.close(fd)
    os.unlink(tmp)  # Sdf creates the file itself
    return tmp


def _check_writable(path: str, what: str) -> None:
    directory = os.path.dirname(os.path.abspath(path))
    if not os.access(directory, os.W_OK):
        raise InputError(f"{path}: cannot write the {what}: folder {directory} is not writable")
    if os.path.exists(path) and not os.access(path, os.W_OK):
        raise InputError(f"{path}: cannot write the {what}: the file is read-only")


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


def _export_with_sublayer(root: Sdf.Layer, entry: str, dest: str) -> bool:
    """Write `root` to `dest` with `entry` as its first (strongest) sublayer.

    A crate file is copied and the copy saved over itself: Sdf then rewrites only the file's
    structural sections (a few KB), keeping every value where it is, where exporting the layer
    re-encodes all of them (2.5 s for a 250 MB root layer). The copy is private, so the root stays
    whole whatever happens; a text layer, or one with unsaved edits, is exported as before.
    """
    if not root.dirty and _is_crate_file(root.realPath):
        shutil.copyfile(root.realPath, dest)
        copy = Sdf.Layer.FindOrOpen(dest)
        if copy is not None:
            copy.subLayerPaths.insert(0, entry)
            saved = copy.Save()
            del copy
            if saved:
                return True
    edited = Sdf.Layer.CreateAnonymous(os.path.splitext(root.realPath)[1])
    edited.TransferContent(root)
    edited.subLayerPaths.insert(0, entry)
    return edited.Export(dest)


def _same_sublayer(entry: str, root: Sdf.Layer, target: str) -> bool:
    resolved = entry if os.path.isabs(entry) else os.path.join(os.path.dirname(root.realPath), entry)
    return os.path.normpath(resolved) == os.path.normpath(target)


class BakeWriter:
    """Collects a bake (one or many frames) into its layer, then commits the files atomically."""

    def __init__(self, root: Sdf.Layer, mode: str = "sibling", output: str | None = None):
        if not root.realPath:
            raise InputError(f"{root.identifier}: the stage's root layer is not a file; cannot bake into it")
        if not root.permissionToEdit or not root.permissionToSave:
            raise InputError(f"{root.realPath}: the root layer is read-only")
        self.root, self.mode = root, mode
        root_path = root.realPath
        if mode == "in_place":
            _check_writable(root_path, "root layer")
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
            _check_writable(root_path, "root layer (it gains one sublayer line)")
            self.layer = Sdf.Layer.CreateAnonymous(".usdc")  # a fresh layer: re-baking leaves nothing stale

    def add(self, bakes, scale: float, stats: dict, time_code: float | None = None) -> None:
        author_bake(self.layer, bakes, scale, stats, time_code)

    def commit(self) -> str:
        # Ctrl-C or a termination request waits until the files are all in place (or all removed):
        # between the layer's rename and the root's a stop would leave a bake the root does not name
        deferred = {signal.SIGINT, signal.SIGTERM}
        masked = threading.current_thread() is threading.main_thread()
        if masked:
            signal.pthread_sigmask(signal.SIG_BLOCK, deferred)
        try:
            return self._commit()
        finally:
            if masked:
                signal.pthread_sigmask(signal.SIG_UNBLOCK, deferred)

    def _commit(self) -> str:
        created: list[str] = []
        try:
            tmp = _tmp_beside(self.target, os.path.splitext(self.target)[1])
            created.append(tmp)
            if not self.layer.Export(tmp):
                raise InputError(f"{self.target}: cannot write the layer")
            root_tmp = None
            if self.mode == "sibling":
                entries = list(self.root.subLayerPaths)
                rel = os.path.basename(self.target)
                if not any(_same_sublayer(e, self.root, self.target) for e in entries):
                    root_tmp = _tmp_beside(self.root.realPath, os.path.splitext(self.root.realPath)[1])
                    created.append(root_tmp)
                    if not _export_with_sublayer(self.root, rel, root_tmp):
                        raise InputError(f"{self.root.realPath}: cannot write the root layer")
            os.replace(tmp, self.target)
            created.remove(tmp)
            if root_tmp:
                os.replace(root_tmp, self.root.realPath)
                created.remove(root_tmp)
                self.root.Reload()
            if self.mode == "in_place":
                self.root.Reload()
            return self.target
        finally:
            for path in created:
                if os.path.exists(path):
                    os.unlink(path)

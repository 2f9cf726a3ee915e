"""USD authoring through Sdf specs, shared by every tool that writes layers.

Bulk authoring goes through prim and attribute specs (``UsdStage.DefinePrim`` is
slow in bulk and fails inside ``Sdf.ChangeBlock``). Tools that add data write an
*overlay*: a layer of their own that carries the stage metadata a sublayer needs
and is either inserted into a given layer's ``subLayerPaths`` (:func:`add_overlay`:
strongest, or directly above a named layer such as the groom) or sublayered by a
small wrapper shot over the input (:func:`wrapper_layer`). Sublayer paths are
written relative to the layer holding them, with forward slashes and a leading
``./`` (``../`` when above it), so no layer holds a path of the machine that wrote it.

A sim-style overlay and its wrapper::

    #usda 1.0                                   # sim.shot.usda
    (
        subLayers = [@./sim.usdc@, @./shot.usda@]
        upAxis = "Z"  metersPerUnit = 1  defaultPrim = "Character"
        timeCodesPerSecond = 24  framesPerSecond = 24  startTimeCode = 1  endTimeCode = 49
    )
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, Vt

from celhair.errors import CelHairError

# Root-layer metadata an overlay copies from the stage it is written for.
COPIED_METADATA = ("upAxis", "metersPerUnit", "renderSettingsPrimPath")


# ---- prim and attribute specs ----------------------------------------------------


def define_prim_spec(layer: Sdf.Layer, path: str | Sdf.Path, type_name: str = "") -> Sdf.PrimSpec:
    """A ``def`` prim spec at path (ancestors created as ``over`` where missing)."""
    spec = Sdf.CreatePrimInLayer(layer, Sdf.Path(path))
    spec.specifier = Sdf.SpecifierDef
    if type_name:
        spec.typeName = type_name
    return spec


def attribute_spec(
    prim_spec: Sdf.PrimSpec,
    name: str,
    type_name: Sdf.ValueTypeName,
    value=None,
    *,
    uniform: bool = False,
    custom: bool = False,
    interpolation: str | None = None,
) -> Sdf.AttributeSpec:
    """The attribute spec ``name`` of ``prim_spec`` (created when missing), with its
    default set to ``value`` unless that is None and its primvar interpolation set
    when given."""
    attr = prim_spec.attributes.get(name)
    if attr is None:
        variability = Sdf.VariabilityUniform if uniform else Sdf.VariabilityVarying
        attr = Sdf.AttributeSpec(prim_spec, name, type_name, variability, custom)
    if value is not None:
        attr.default = value
    if interpolation is not None:
        attr.SetInfo("interpolation", interpolation)
    return attr


def prepend_api_schema(spec: Sdf.PrimSpec, name: str) -> None:
    """Prepend the applied API schema ``name`` to the prim spec (once)."""
    api = spec.GetInfo("apiSchemas") if spec.HasInfo("apiSchemas") else Sdf.TokenListOp()
    items = list(api.prependedItems)
    if name not in items:
        api.prependedItems = [*items, name]
    spec.SetInfo("apiSchemas", api)


def vec3f_array(values: np.ndarray) -> Vt.Vec3fArray:
    """(N, 3) numbers as a Vt.Vec3fArray (float32)."""
    return Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(values, dtype=np.float32).reshape(-1, 3))


def float_array(values: np.ndarray) -> Vt.FloatArray:
    """(N,) numbers as a Vt.FloatArray (float32)."""
    return Vt.FloatArray.FromNumpy(np.ascontiguousarray(values, dtype=np.float32).reshape(-1))


def gf_matrix(m: np.ndarray) -> Gf.Matrix4d:
    """A numpy (4, 4) matrix as Gf.Matrix4d (same row-vector convention)."""
    return Gf.Matrix4d(*[float(v) for v in np.asarray(m, dtype=np.float64).reshape(16)])


# ---- overlay layers --------------------------------------------------------------


def sublayer_path(target: str | os.PathLike[str], holder: str | os.PathLike[str]) -> str:
    """How the layer file ``holder`` names the layer file ``target`` in its
    ``subLayerPaths``: relative to holder's folder, forward slashes, ``./`` first
    unless it climbs (``../``)."""
    start = Path(holder).absolute().parent
    rel = os.path.relpath(Path(target).absolute(), start).replace(os.sep, "/")
    return rel if rel.startswith("../") else f"./{rel}"


def overlay_layer(
    template: Usd.Stage | None,
    *,
    doc: str,
    identifier: str = "overlay.usda",
    time_range: tuple[float, float] | None = None,
    default_prim: str | None = None,
) -> Sdf.Layer:
    """An anonymous layer with the stage metadata a sublayer of ``template`` needs
    (see :func:`copy_stage_metadata`)."""
    layer = Sdf.Layer.CreateAnonymous(identifier)
    copy_stage_metadata(template, layer, doc=doc, time_range=time_range, default_prim=default_prim)
    return layer


def copy_stage_metadata(
    template: Usd.Stage | None,
    layer: Sdf.Layer,
    *,
    doc: str,
    time_range: tuple[float, float] | None = None,
    default_prim: str | None = None,
) -> None:
    """Give ``layer`` the metadata of ``template`` that a sublayer needs: upAxis,
    metersPerUnit, renderSettingsPrimPath, defaultPrim (or ``default_prim``),
    timeCodesPerSecond and framesPerSecond (equal rates keep its time samples where
    they were authored) and a time range (``time_range``, else the template's
    authored one). Without a template the layer stands alone: Z up, metres.
    ``doc`` must not name files of this machine."""
    layer.documentation = doc
    info = layer.pseudoRoot
    if template is None:
        info.SetInfo(UsdGeom.Tokens.upAxis, UsdGeom.Tokens.z)
        info.SetInfo(UsdGeom.Tokens.metersPerUnit, 1.0)
        if default_prim is not None:
            layer.defaultPrim = default_prim
        return
    root = template.GetRootLayer().pseudoRoot
    for key in COPIED_METADATA:
        if root.HasInfo(key):
            info.SetInfo(key, root.GetInfo(key))
    if not info.HasInfo(UsdGeom.Tokens.upAxis):
        info.SetInfo(UsdGeom.Tokens.upAxis, UsdGeom.GetStageUpAxis(template))
    if not info.HasInfo(UsdGeom.Tokens.metersPerUnit):
        info.SetInfo(UsdGeom.Tokens.metersPerUnit, UsdGeom.GetStageMetersPerUnit(template))
    if default_prim is not None:
        layer.defaultPrim = default_prim
    elif template.GetRootLayer().defaultPrim:
        layer.defaultPrim = template.GetRootLayer().defaultPrim
    layer.timeCodesPerSecond = template.GetTimeCodesPerSecond()
    layer.framesPerSecond = template.GetFramesPerSecond()
    if time_range is None and template.HasAuthoredTimeCodeRange():
        time_range = (template.GetStartTimeCode(), template.GetEndTimeCode())
    if time_range is not None:
        layer.startTimeCode, layer.endTimeCode = float(time_range[0]), float(time_range[1])


def _entry_file(entry: str, folder: Path) -> str:
    return os.path.normpath(os.path.join(folder, entry))


def add_overlay(
    into: Sdf.Layer,
    overlay_path: str | os.PathLike[str],
    *,
    above: Sdf.Layer | str | os.PathLike[str] | None = None,
    into_path: str | os.PathLike[str] | None = None,
) -> bool:
    """Insert the layer file ``overlay_path`` into ``into.subLayerPaths``: first
    (strongest) when ``above`` is None, else directly before the entry naming the
    layer ``above`` (a layer, or its file; a relative file is read from into's
    folder, like a sublayer entry). ``into_path`` is the file ``into`` is
    saved as (default its real path; needed for an anonymous copy). Returns False,
    changing nothing, when the overlay is already a sublayer."""
    holder = Path(into_path if into_path is not None else into.realPath)
    if not str(holder):
        raise ValueError("add_overlay needs into_path for an anonymous layer")
    folder = holder.absolute().parent
    files = [_entry_file(entry, folder) for entry in into.subLayerPaths]
    if os.path.normpath(Path(overlay_path).absolute()) in files:
        return False
    position = 0
    if above is not None:
        above_file = above.realPath if isinstance(above, Sdf.Layer) else os.fspath(above)
        wanted = _entry_file(above_file, folder)
        if wanted not in files:
            raise CelHairError(
                f"{above_file} is not among its sublayers",
                file=holder,
                fix="sublayer that layer first, or insert the overlay as the strongest layer",
            )
        position = files.index(wanted)
    into.subLayerPaths.insert(position, sublayer_path(overlay_path, holder))
    return True


def wrapper_layer(
    template: Usd.Stage,
    wrapper_path: str | os.PathLike[str],
    overlay_path: str | os.PathLike[str],
    base_path: str | os.PathLike[str],
    *,
    doc: str,
    time_range: tuple[float, float] | None = None,
) -> Sdf.Layer:
    """A shot to be written at ``wrapper_path`` that sublayers the overlay over the
    base shot (both by relative paths), with the template's stage metadata. Write
    the overlay first and this last, so a wrapper never names a missing layer."""
    layer = overlay_layer(template, doc=doc, identifier=Path(wrapper_path).name, time_range=time_range)
    layer.subLayerPaths.append(sublayer_path(overlay_path, wrapper_path))
    layer.subLayerPaths.append(sublayer_path(base_path, wrapper_path))
    return layer

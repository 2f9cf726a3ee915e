"""``--field span`` marches eq. 9 read literally (one kernel per span), the field
``cook --mode paper`` polygonises: an isolated skeleton bulges at its interior
nodes, where two spans reach. Its silhouette matches the cooked mesh's in both
marching modes, and differs from the default skeleton field's at the nodes."""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Usd, UsdGeom

from celhair.fileio import open_stage
from celhair.procedurals.cook import cook_mesh_frame
from celhair.procedurals.field import Field
from celhair.render.renderer import RenderOptions, render_frame
from celhair.render.scene import read_scene
from celhair.schemas.skeleton import read_skeletons
from tests.render.stages import straight, write_stage

RESOLUTION = (320, 128)
NODE_COLUMN = 160  # x = 0, an interior node, seen side-on
MID_SPAN_COLUMN = 192  # x = 0.02, halfway between two nodes


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / (a | b).sum())


def height(mask: np.ndarray, column: int) -> int:
    return int(mask[:, column].sum())


@pytest.fixture(scope="module")
def stages(tmp_path_factory):
    """A five-node straight skeleton, and the same stage with its paper-mode cooked
    mesh in place of the skeleton."""
    tmp = tmp_path_factory.mktemp("span-field")
    hair = write_stage(
        tmp / "hair.usda",
        [straight(0.0, 0.02, 1.0, nodes=5, half_length=0.08)],
        0.35,
        resolution=RESOLUTION,
    )
    stage = Usd.Stage.Open(str(hair))
    (sk,) = read_skeletons(stage)
    mesh = cook_mesh_frame(Field([sk], mode="paper"), voxel=0.0004)
    stage.GetPrimAtPath("/World/Hair").SetActive(False)
    cooked = UsdGeom.Mesh.Define(stage, "/World/Cooked")
    cooked.CreatePointsAttr(mesh.points)
    cooked.CreateFaceVertexCountsAttr(np.full(len(mesh.faces), 3, np.int32))
    cooked.CreateFaceVertexIndicesAttr(mesh.faces.reshape(-1))
    stage.GetRootLayer().Export(str(tmp / "cooked.usda"))
    return hair, tmp / "cooked.usda"


def alpha(path, **options) -> np.ndarray:
    scene = read_scene(open_stage(path), 1.0, file=str(path))
    return render_frame(scene, RenderOptions(outlines=False, **options)).alpha > 0.5


@pytest.mark.parametrize("mode", ["lipschitz", "paper"])
def test_span_field_silhouette_matches_the_cooked_paper_mesh(stages, mode):
    hair, cooked = stages
    mesh = alpha(cooked)
    span = alpha(hair, mode=mode, field="span")
    skeleton = alpha(hair, mode=mode, field="skeleton")
    assert mesh.sum() > 2000  # the tube is in view
    assert iou(span, mesh) >= 0.99, iou(span, mesh)
    # the bulge at the node: the span field is taller there than the smooth tube,
    # and the same halfway between nodes, where one span alone reaches
    assert height(span, NODE_COLUMN) >= height(skeleton, NODE_COLUMN) + 6
    assert abs(height(span, MID_SPAN_COLUMN) - height(skeleton, MID_SPAN_COLUMN)) <= 1
    assert iou(skeleton, mesh) < iou(span, mesh) - 0.03


def test_unknown_field_is_one_clear_error(stages):
    from celhair.errors import CelHairError

    hair, _ = stages
    scene = read_scene(open_stage(hair), 1.0, file=str(hair))
    with pytest.raises(CelHairError, match="unknown field 'blob'"):
        render_frame(scene, RenderOptions(field="blob"))

"""Example stages modelled on the paper's results, written by ``celhair example``.

Each example is a pair of files in one folder: ``groom.usda`` (the skeletons
under a head Xform, with a head sphere) and ``shot.usda`` (sublayers the groom;
camera, light, render settings and 2 s of head motion at 24 fps: a sway, or the
character's turn and nod).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

from pxr import Sdf

from celhair.errors import CelHairError
from celhair.examples import character, side_tail, split_merge
from celhair.examples.stage import HAIR, add_hair_material, new_groom_layer, new_shot_layer
from celhair.fileio import export_layer
from celhair.schemas.skeleton import write_skeletons


def _side_tail_groom() -> Sdf.Layer:
    layer = new_groom_layer("side-tail-groom.usda", side_tail.DOC)
    write_skeletons(layer, [side_tail.skeletons()])
    side_tail.author_dynamics(layer)
    add_hair_material(layer)
    return layer


def _split_merge_groom() -> Sdf.Layer:
    layer = new_groom_layer("split-merge-groom.usda", split_merge.DOC)
    hair = layer.GetPrimAtPath(HAIR)
    with Sdf.ChangeBlock():
        variant_set = Sdf.VariantSetSpec(hair, split_merge.VARIANT_SET)
        for name in split_merge.VARIANTS:
            Sdf.VariantSpec(variant_set, name)
        hair.variantSetNameList.prependedItems = [split_merge.VARIANT_SET]
        hair.variantSelections[split_merge.VARIANT_SET] = split_merge.VARIANTS[0]
    for name in split_merge.VARIANTS:
        sk = split_merge.skeletons(name)
        sk.path = f"{HAIR}{{{split_merge.VARIANT_SET}={name}}}{split_merge.PRIM_NAME}"
        write_skeletons(layer, [sk])
    add_hair_material(layer)
    return layer


def _character_groom() -> Sdf.Layer:
    layer = new_groom_layer("character-groom.usda", character.DOC)
    write_skeletons(layer, character.hairstyle())
    character.author_dynamics(layer)
    add_hair_material(layer, character.HAIR_LOOK)
    character.author_body(layer)
    return layer


@dataclasses.dataclass(frozen=True)
class Example:
    build_groom: Callable[[], Sdf.Layer]
    eye: tuple
    target: tuple
    doc: str
    shot: dict = dataclasses.field(default_factory=dict)  # more new_shot_layer arguments


EXAMPLES: dict[str, Example] = {
    "side-tail": Example(_side_tail_groom, side_tail.CAMERA_EYE, side_tail.CAMERA_TARGET, side_tail.DOC),
    "split-merge": Example(
        _split_merge_groom, split_merge.CAMERA_EYE, split_merge.CAMERA_TARGET, split_merge.DOC
    ),
    "character": Example(
        _character_groom,
        character.CAMERA_EYE,
        character.CAMERA_TARGET,
        character.DOC,
        dict(
            resolution=character.RESOLUTION,
            motion=character.head_motion,
            cameras={character.THREE_QUARTER: (character.three_quarter_eye(), character.CAMERA_TARGET)},
            light_rotate=character.LIGHT_ROTATE,
        ),
    ),
}


def write_example(name: str, out_dir: str | Path) -> list[Path]:
    """Write ``groom.usda`` and ``shot.usda`` of example ``name`` into ``out_dir``.

    Each file is written to a temporary name beside it and renamed when complete.
    Returns the paths written (groom first).
    """
    if name not in EXAMPLES:
        raise CelHairError(f"unknown example {name!r}", fix=f"choose one of: {', '.join(EXAMPLES)}")
    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CelHairError(
            f"cannot create the output folder ({exc.strerror})",
            file=out_dir,
            fix="choose a writable -o folder",
        ) from None
    example = EXAMPLES[name]
    groom = example.build_groom()
    shot = new_shot_layer(
        f"{name}-shot.usda",
        "./groom.usda",
        example.doc.replace("example", "example shot", 1),
        example.eye,
        example.target,
        **example.shot,
    )
    written = [export_layer(groom, out_dir / "groom.usda"), export_layer(shot, out_dir / "shot.usda")]
    return written

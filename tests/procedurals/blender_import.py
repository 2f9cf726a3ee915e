"""Run by Blender's Python (``.venv-blender``): import a USD file with Blender's own
USD importer and print what Blender made of each mesh as one JSON line."""

import json
import sys

import bpy

bpy.ops.wm.read_factory_settings(use_empty=True)
result = bpy.ops.wm.usd_import(filepath=sys.argv[1])
meshes = {}
for obj in bpy.data.objects:
    if obj.type != "MESH":
        continue
    material = obj.active_material
    nodes = list(material.node_tree.nodes) if material and material.use_nodes and material.node_tree else []
    principled = next((n for n in nodes if n.type == "BSDF_PRINCIPLED"), None)
    colour_attrs = [a.name for a in obj.data.color_attributes]
    meshes[obj.name] = {
        "material": material.name if material else None,
        "nodes": [n.type for n in nodes],
        "base_color": list(principled.inputs["Base Color"].default_value)[:3] if principled else None,
        "uv_maps": [uv.name for uv in obj.data.uv_layers],
        "color_attributes": colour_attrs,
        "vertices": len(obj.data.vertices),
    }
print(json.dumps({"result": sorted(result), "version": bpy.app.version_string, "meshes": meshes}))

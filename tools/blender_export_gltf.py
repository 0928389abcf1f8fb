"""Export a TRUMANS ``.blend`` scene to the textured twins ``render --scene-textures DIR`` reads.

An optional tool, run by Blender's own Python (not part of the package; nothing else needs Blender)::

    blender -b Recordings_blend/<scene>/<scene>.blend --python tools/blender_export_gltf.py -- \\
        OUT --release Data_release [--scene NAME]

    # all 100 scenes
    for f in Data_release/Recordings_blend/*/*.blend; do
        blender -b "$f" --python tools/blender_export_gltf.py -- Textured --release Data_release
    done

Writes, next to nothing else:

* ``OUT/Scene_mesh/<scene>.glb``: every visible mesh object of the file except the objects below and the
  body (armatures and their children), in world coordinates;
* ``OUT/Object_chairs/Object_mesh/<name>.glb`` / ``OUT/Object_all/Object_mesh/<name>.glb``: each mesh
  object whose name (Blender's ``.001`` suffixes dropped) is the stem of an OBJ in the release's
  ``Object_chairs/Object_mesh`` / ``Object_all/Object_mesh``, alone and in its own object coordinates
  (its world transform reset), as the release's object OBJs are.

glTF is y-up: the exporter's ``export_yup`` maps Blender's z-up ``(x, y, z)`` to ``(x, z, -y)``, the
release's convention, so the files load with ``read_textured_mesh(path)`` as they are (``up="y"``).
Materials: Principled BSDF base colour textures and factors (what glTF keeps); procedural node
setups do not survive an export and come out as their base colour. The job moves the UVs onto the
release meshes face by face (``renderers.uv_transfer.transfer_uvs``) and reports a mesh whose faces
do not match; check that report (``manifest.json`` -> segment -> ``appearance.textured``) after the
first scene.

Not run in this project's tests (no Blender there): written against the Blender 3.6 / 4.x Python API
(``bpy.ops.export_scene.gltf`` with ``use_selection``, ``export_yup``, ``export_apply``).
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path


def _args(argv: list[str]) -> argparse.Namespace:
    argv = argv[argv.index("--") + 1:] if "--" in argv else []
    p = argparse.ArgumentParser(prog="blender -b FILE.blend --python blender_export_gltf.py --")
    p.add_argument("out", help="output folder (the --scene-textures DIR of trumans-vision render)")
    p.add_argument("--release", required=True, help="the Data_release/ folder (object names to export alone)")
    p.add_argument("--scene", default=None, help="scene name (default: the .blend file's stem)")
    return p.parse_args(argv)


def _base(name: str) -> str:
    return re.sub(r"\.\d{3}$", "", name)


def _export(bpy, objects, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    bpy.ops.object.select_all(action="DESELECT")
    for o in objects:
        o.select_set(True)
    bpy.context.view_layer.objects.active = objects[0]
    bpy.ops.export_scene.gltf(filepath=str(path), export_format="GLB", use_selection=True, export_yup=True,
                              export_apply=True, export_texcoords=True, export_normals=False,
                              export_materials="EXPORT", export_animations=False, export_skins=False)


def _in_body(o) -> bool:
    while o is not None:
        if o.type == "ARMATURE":
            return True
        o = o.parent
    return False


def main() -> int:
    import bpy  # only inside Blender

    a = _args(sys.argv)
    out, release = Path(a.out), Path(a.release)
    scene = a.scene or Path(bpy.data.filepath).stem
    names = {}
    for folder in ("Object_chairs", "Object_all"):
        for p in (release / folder / "Object_mesh").glob("*.obj"):
            names[p.stem] = folder
    if not names:
        print(f"{release}: no Object_*/Object_mesh/*.obj; is this the Data_release/ folder?", file=sys.stderr)
        return 2
    meshes = [o for o in bpy.context.scene.objects if o.type == "MESH" and o.visible_get() and not _in_body(o)]
    objs = [o for o in meshes if _base(o.name) in names]
    rest = [o for o in meshes if _base(o.name) not in names]
    written = []
    for o in objs:
        saved = o.matrix_world.copy()
        parent = o.parent
        o.parent = None
        o.matrix_world.identity()                       # object coordinates, as Object_mesh/<name>.obj
        try:
            path = out / names[_base(o.name)] / "Object_mesh" / f"{_base(o.name)}.glb"
            _export(bpy, [o], path)
            written.append(path)
        finally:
            o.parent = parent
            o.matrix_world = saved
    if rest:
        path = out / "Scene_mesh" / f"{scene}.glb"
        _export(bpy, rest, path)
        written.append(path)
    print(f"{scene}: wrote {len(written)} glTF files under {out} ({len(objs)} objects, "
          f"{'a' if rest else 'no'} scene mesh)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

# SPDX-License-Identifier: GPL-3.0-or-later
"""An artist's session with the installed extension, run by ``test_release_workflow.py`` in a fresh process.

``python -S release_workflow_script.py PHASE USER_DIR ZIP A_DIR B_DIR WORK_DIR`` with a
``sys.path`` holding only what a Blender download has (the ``bpy`` module, NumPy,
OpenImageIO): everything else the extension needs must come from the wheels in its zip.

PHASE ``first``: install the zip through Blender's own installer and enable it, then press
the buttons in order (Compute Transport, Create Preview), render at two α in Cycles and in
Eevee, Bake Sequence, save the .blend. PHASE ``reopen``: enable the installed extension
in a new process, open the .blend, render the same α in Cycles, bake again.
Prints one ``RESULT <json>`` line; the test reads it.
"""

import json
import os
import sys

PHASE, USER_DIR, ZIP, A_DIR, B_DIR, WORK = sys.argv[1:7]
os.environ["BLENDER_USER_RESOURCES"] = USER_DIR  # before bpy: isolated preferences and extensions

import bpy  # noqa: E402

MODULE = "bl_ext.mmtest.matmorpher"
RENDER_PX = 24
result = {"blender": bpy.app.version_string, "python": sys.version.split()[0]}


def enable(install: bool) -> None:
    prefs = bpy.context.preferences
    repo_dir = os.path.join(USER_DIR, "repo")
    prefs.extensions.repos.new(name="mmtest", module="mmtest", custom_directory=repo_dir, source='USER')
    if install:
        bpy.ops.extensions.package_install_files(repo="mmtest", filepath=ZIP, enable_on_install=True)
    else:
        bpy.ops.preferences.addon_enable(module=MODULE)
    result["enabled"] = MODULE in prefs.addons


def camera_and_light(scene) -> None:
    cam = bpy.data.objects.new("cam", bpy.data.cameras.new("cam"))
    scene.collection.objects.link(cam)
    cam.location = (0.0, 0.0, 3.0)
    cam.data.type = 'ORTHO'
    cam.data.ortho_scale = 1.6
    scene.camera = cam
    sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", 'SUN'))
    sun.rotation_euler = (0.4, 0.3, 0.0)
    scene.collection.objects.link(sun)


def render(scene, engine: str, alpha: float, name: str) -> str:
    from bl_ext.mmtest.matmorpher.node_groups.blender_compat import eevee_engine

    scene.render.engine = eevee_engine() if engine == "eevee" else 'CYCLES'
    if engine == "cycles":
        scene.cycles.samples = 1
        scene.cycles.device = 'CPU'
    else:
        scene.eevee.taa_render_samples = 1
    scene.render.resolution_x = scene.render.resolution_y = RENDER_PX
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = 'OPEN_EXR'
    scene.matmorpher.alpha = alpha
    path = os.path.join(WORK, f"{name}.exr")
    scene.render.filepath = path
    bpy.ops.render.render(write_still=True)
    return path


def bake(frames: int, folder: str) -> list[str]:
    done = bpy.ops.matmorpher.bake_sequence(directory=folder, frames=frames, resolution=32)
    result[f"bake_{os.path.basename(folder)}"] = sorted(done)
    return sorted(os.path.relpath(os.path.join(d, f), folder) for d, _, fs in os.walk(folder) for f in fs)


def first() -> None:
    enable(install=True)
    import scipy
    result["scipy_from_zip"] = os.path.realpath(scipy.__file__).startswith(os.path.realpath(USER_DIR))
    bpy.ops.wm.read_homefile(use_factory_startup=True, use_empty=True)
    scene = bpy.context.scene
    s = scene.matmorpher
    s.source_a_dir, s.source_b_dir = A_DIR, B_DIR
    s.working_resolution = 128
    s.grid_size = 16
    result["compute"] = sorted(bpy.ops.matmorpher.compute_transport())
    result["preview"] = sorted(bpy.ops.matmorpher.create_preview())
    result["preview_object"] = s.preview_object.name if s.preview_object else None
    camera_and_light(scene)
    result["renders"] = {f"{engine} {alpha}": render(scene, engine, alpha, f"{engine}_{alpha}")
                         for engine in ("cycles", "eevee") for alpha in (0.25, 0.75)}
    result["baked_files"] = bake(2, os.path.join(WORK, "bake"))
    scene.matmorpher.alpha = 0.75
    scene.render.engine = 'CYCLES'
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(WORK, "morph.blend"))


def reopen() -> None:
    enable(install=False)
    bpy.ops.wm.open_mainfile(filepath=os.path.join(WORK, "morph.blend"))
    scene = bpy.context.scene
    result["alpha"] = scene.matmorpher.alpha
    result["renders"] = {"cycles 0.75": render(scene, "cycles", 0.75, "reopened_cycles_0.75")}
    result["baked_files"] = bake(1, os.path.join(WORK, "rebake"))


try:
    {"first": first, "reopen": reopen}[PHASE]()
except Exception as exc:  # reported to the test, which prints it
    result["error"] = f"{type(exc).__name__}: {exc}"
finally:
    # The bpy module of 4.2 crashes, and that of 4.5 hangs, on exit while an add-on is enabled (a
    # Blender download unregisters add-ons itself when it quits).
    if MODULE in bpy.context.preferences.addons:
        bpy.ops.preferences.addon_disable(module=MODULE)
    print("RESULT " + json.dumps(result), flush=True)

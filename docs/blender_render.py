"""Renders a gasfx OpenVDB frame in Blender (Cycles, CPU), lit and framed as gasfx's own
render node frames it, for the README's side-by-side picture.

    gasfx run graphs/explosion.ron --frames 1-12 --volumes vdb --volume-up z --out out/ex
    blender -b --factory-startup --python docs/blender_render.py -- \
        out/ex/volumes/volume.0012.vdb graphs/explosion.ron out/ex/blender.0012.png

The VDB must be written z-up (`--volume-up z`): gasfx's (x, y, z) is Blender's
(x, −z, y). The material follows gasfx's renderer: extinction `density_scale` per unit of
density per metre, the smoke colour as the scattering colour, and the flame's light
`flame × flame_intensity` × Planck's luminance relative to 2,000 K in the blackbody colour
of 300 K + the temperature."""
import math
import re
import sys

import bpy
from mathutils import Vector

args = sys.argv[sys.argv.index("--") + 1 :]
flags = dict(a.split("=", 1) for a in args if "=" in a)
args = [a for a in args if "=" not in a]
vdb, graph, out = args[:3]
# optional: the image size, where the run overrode the graph's (--set render.width=...)
size = [int(x) for x in args[3:5]]
# compare=1: for docs/cycles_compare.py, the gas alone (no ground, a transparent film)
# as linear RGBA EXR, which gasfx's image_output with format "exr" and backdrop off is;
# bounces=N: volume bounces (Cycles' default is 0: single scattering); samples=N
compare = flags.get("compare") == "1"
src = open(graph).read()


def render_param(name):
    """A number or vector of the graph's render node (the first one)."""
    block = src[src.index('kind: "render"') :]
    m = re.search(r'"%s": \(?([-0-9.e, ]+)\)?,' % name, block)
    vals = [float(x) for x in m.group(1).split(",")]
    return vals if len(vals) > 1 else vals[0]


def render_text(name, default):
    """A text or choice parameter of the graph's render node (the first one)."""
    block = src[src.index('kind: "render"') :]
    m = re.search(r'"%s": "([^"]*)"' % name, block)
    return m.group(1) if m else default


def zup(v):
    return Vector((v[0], -v[2], v[1]))


bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene.render.engine = "CYCLES"
scene.cycles.device = "CPU"
scene.cycles.samples = int(flags.get("samples", 48))
scene.cycles.volume_bounces = int(flags.get("bounces", 0))
scene.cycles.max_bounces = max(12, scene.cycles.volume_bounces)
scene.cycles.use_denoising = False  # Debian builds Blender without OpenImageDenoise
scene.cycles.volume_step_rate = 1.0
scene.render.resolution_x = size[0] if size else int(render_param("width"))
scene.render.resolution_y = size[1] if size else int(render_param("height"))
if compare:
    scene.render.film_transparent = True
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.image_settings.color_mode = "RGBA"
    scene.render.image_settings.color_depth = "32"
    scene.view_settings.view_transform = "Standard"
else:
    scene.render.image_settings.file_format = "PNG"
scene.render.filepath = out

bpy.ops.object.volume_import(filepath=vdb, files=[])
obj = bpy.context.selected_objects[0]
mat = bpy.data.materials.new("gasfx")
mat.use_nodes = True
nt = mat.node_tree
for n in list(nt.nodes):
    nt.nodes.remove(n)
pv = nt.nodes.new("ShaderNodeVolumePrincipled")
outn = nt.nodes.new("ShaderNodeOutputMaterial")


def attribute(name):
    a = nt.nodes.new("ShaderNodeAttribute")
    a.attribute_name = name
    return a.outputs["Fac"]


def math_node(op, a, b):
    m = nt.nodes.new("ShaderNodeMath")
    m.operation = op
    nt.links.new(a, m.inputs[0])
    m.inputs[1].default_value = b
    return m.outputs[0]


# the Principled Volume multiplies its Density by its Density Attribute ("density"):
# the input is the scale alone, or the volume renders density squared
pv.inputs["Density"].default_value = render_param("density_scale")
# gasfx's smoke scatters smoke_color × albedo of what it removes (the Principled
# Volume's Color is that albedo)
albedo = render_param("albedo")
pv.inputs["Color"].default_value = (*[c * albedo for c in render_param("smoke_color")], 1.0)
pv.inputs["Anisotropy"].default_value = 0.25
obj.data.grids.load()
grids = [g.name for g in obj.data.grids]
volume = pv.outputs["Volume"]
if "soot" in grids:
    # soot absorbs as smoke does and scatters soot_color: a second Principled Volume
    # reading the soot grid, added to the first
    soot = nt.nodes.new("ShaderNodeVolumePrincipled")
    soot.inputs["Density Attribute"].default_value = "soot"
    soot.inputs["Density"].default_value = render_param("density_scale")
    soot.inputs["Color"].default_value = (*render_param("soot_color"), 1.0)
    soot.inputs["Anisotropy"].default_value = 0.25
    add = nt.nodes.new("ShaderNodeAddShader")
    nt.links.new(pv.outputs["Volume"], add.inputs[0])
    nt.links.new(soot.outputs["Volume"], add.inputs[1])
    volume = add.outputs["Shader"]
nt.links.new(volume, outn.inputs["Volume"])
def math2(op, a, b):
    m = nt.nodes.new("ShaderNodeMath")
    m.operation = op
    nt.links.new(a, m.inputs[0])
    nt.links.new(b, m.inputs[1])
    return m.outputs[0]


if "flame" in grids:
    scale = render_param("flame_intensity") * 2 ** render_param("flame_exposure")
    kelvin = math_node("ADD", attribute("temperature"), 300.0)
    # Planck's luminance relative to 2,000 K, as gasfx's flame (render::FlameTable):
    # exp(A + B/T + C ln T), a least-squares fit within 12 % over 700-4,000 K. (The
    # Principled Volume's own Blackbody Intensity follows the total power, sigma T^4,
    # which falls 16x from 2,000 to 1,000 K where the visible light falls 170,000x.)
    A, B, C = 3.26396, -22530.27, 1.050131
    ln_rel = math2(
        "ADD",
        math_node("MULTIPLY", math_node("POWER", kelvin, -1.0), B),
        math_node("ADD", math_node("MULTIPLY", math_node("LOGARITHM", kelvin, math.e), C), A),
    )
    relative = math_node("EXPONENT", ln_rel, 0.0)
    strength = math2("MULTIPLY", math_node("MULTIPLY", attribute("flame"), scale), relative)
    nt.links.new(strength, pv.inputs["Emission Strength"])
    bb = nt.nodes.new("ShaderNodeBlackbody")
    nt.links.new(kelvin, bb.inputs["Temperature"])
    nt.links.new(bb.outputs["Color"], pv.inputs["Emission Color"])
obj.data.materials.append(mat)

# camera where gasfx's render node puts it
eye, target = zup(render_param("camera_position")), zup(render_param("camera_target"))
cam = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
scene.collection.objects.link(cam)
cam.location = eye
cam.rotation_euler = (target - eye).to_track_quat("-Z", "Y").to_euler()
cam.data.sensor_fit = "VERTICAL"
cam.data.angle_y = math.radians(render_param("fov"))
scene.camera = cam

# the key light (a sun toward light_direction) and the sky
sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", "SUN"))
scene.collection.objects.link(sun)
toward = zup(render_param("light_direction")).normalized()
sun.rotation_euler = (-toward).to_track_quat("-Z", "Y").to_euler()
# light_units "cycles" (render node, or units=cycles here where the run overrode it):
# the sun is light_intensity and the world the backdrop's mean colour at strength
# `ambient`, as gasfx then means them; "gasfx" (older files): the sun at 2x, a rough
# match of gasfx's own units, and the world the horizon colour
cycles_units = flags.get("units", render_text("light_units", "gasfx")) == "cycles"
sun.data.energy = render_param("light_intensity") * (1.0 if cycles_units else 2.0)
sun.data.color = render_param("light_color")
world = bpy.data.worlds.new("sky")
world.use_nodes = True
bg = world.node_tree.nodes["Background"]
if cycles_units:
    top, bottom = render_param("background_top"), render_param("background_bottom")
    bg.inputs["Color"].default_value = (*[(a + b) / 2 for a, b in zip(top, bottom)], 1.0)
    bg.inputs["Strength"].default_value = render_param("ambient")
else:
    bg.inputs["Color"].default_value = (*render_param("background_bottom"), 1.0)
    bg.inputs["Strength"].default_value = 1.0
scene.world = world

# the ground at the domain floor, as gasfx draws it (not when comparing the gas alone)
if not compare:
    bpy.ops.mesh.primitive_plane_add(size=40.0, location=(0.0, 0.0, 0.0))
    ground = bpy.context.active_object
    gm = bpy.data.materials.new("ground")
    gm.use_nodes = True
    gm.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = (*render_param("ground_color"), 1.0)
    ground.data.materials.append(gm)

bpy.ops.render.render(write_still=True)
print("GASFX_BLENDER_RENDER", out)

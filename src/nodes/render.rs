//! `render`: the CPU volume ray-marcher's look and camera.

use super::param::{BIG, input, output};
use super::{Cx, Image, LIVE, Value};
use crate::graph::{GraphError, Node, NodeSpec, PortType};
use crate::render::RenderParams;
use glam::Vec3;

pub const KIND: &str = "render";

choice! {
    pub enum Units { Gasfx = "gasfx", Cycles = "cycles" }
}

params! {
    pub struct Params {
        width: i64 = i(480, 1, 16384, "px", LIVE, "image width"),
        height: i64 = i(270, 1, 16384, "px", LIVE, "image height"),
        samples: i64 = i(1, 1, 256, "rays/px", LIVE, "camera rays a pixel, spread over it (anti-aliasing: soft edges on solids, ground and thin smoke); 1: one ray through the centre"),
        camera_position: Vec3 = v3([0.5, 0.5, 2.0], -BIG, BIG, "m", LIVE, "camera position"),
        camera_target: Vec3 = v3([0.5, 0.5, 0.5], -BIG, BIG, "m", LIVE, "point the camera looks at"),
        fov: f32 = f(40.0, 1.0, 170.0, "deg", LIVE, "vertical field of view"),
        light_direction: Vec3 = v3([-0.5, 1.0, 0.6], -1.0, 1.0, "", LIVE, "direction toward the light"),
        light_intensity: f32 = f(1.5, 0.0, 1e4, "", LIVE, "light strength"),
        light_color: Vec3 = v3([1.0, 0.96, 0.9], 0.0, 100.0, "", LIVE, "light colour (linear RGB)"),
        ambient: f32 = f(0.3, 0.0, 10.0, "", LIVE, "sky light"),
        octaves: i64 = i(4, 1, 8, "", LIVE, "multiple scattering as octaves of attenuated single scattering (each lit through the smoke's transmittance to the power 0.5^i, adding 0.5^i): dense smoke glows through its core; 1: single scattering"),
        fill_direction: Vec3 = v3([0.7, 0.3, -0.6], -1.0, 1.0, "", LIVE, "direction toward the fill light"),
        fill_intensity: f32 = f(0.0, 0.0, 1e4, "", LIVE, "fill light strength (0: off), shadowed by the smoke"),
        fill_color: Vec3 = v3([0.75, 0.85, 1.0], 0.0, 100.0, "", LIVE, "fill light colour (linear RGB)"),
        point_position: Vec3 = v3([0.5, 0.1, 0.5], -BIG, BIG, "m", LIVE, "point light position"),
        point_intensity: f32 = f(0.0, 0.0, 1e6, "at 1 m", LIVE, "point light strength, the irradiance at 1 m falling off as 1/d² (0: off), shadowed by the smoke"),
        point_color: Vec3 = v3([1.0, 0.6, 0.3], 0.0, 100.0, "", LIVE, "point light colour (linear RGB)"),
        density_scale: f32 = f(60.0, 0.0, 1e6, "1/m per density", LIVE, "extinction per unit density"),
        albedo: f32 = f(0.9, 0.0, 1.0, "", LIVE, "scattering albedo"),
        smoke_color: Vec3 = v3([0.92, 0.92, 0.95], 0.0, 10.0, "", LIVE, "smoke colour (linear RGB)"),
        soot_color: Vec3 = v3([0.2, 0.19, 0.18], 0.0, 1.0, "", LIVE, "soot's scattering albedo per colour (linear RGB): the soot channel of a combustion node absorbs as smoke does and scatters this much"),
        emission: f32 = f(0.0, 0.0, 1e4, "", LIVE, "emission strength from temperature (0: off)"),
        emission_temperature: f32 = f(20.0, 1e-3, 1e5, "K", LIVE, "temperature drawn as the hottest colour"),
        flame_intensity: f32 = f(50.0, 0.0, 1e6, "1/m per flame", LIVE, "luminance per metre per unit of flame of gas at 2,000 K; gas at another temperature (300 K + the temperature above ambient) glows in its blackbody colour, brighter or dimmer by Planck's law (1,500 K: 1/60; 1,000 K: 6e-6; 2,500 K: 12×)"),
        flame_exposure: f32 = f(0.0, -20.0, 20.0, "stops", LIVE, "flame brightness in stops (×2^exposure)"),
        flame_light: f32 = f(0.25, 0.0, 100.0, "", LIVE, "how strongly the flame lights the smoke, solids and ground around it (a point light at its centre carrying this times what it emits: 1 overstates the light next to the flame, 0.25 matches Cycles' render of the explosion by eye; 0: off)"),
        ground: bool = b(true, LIVE, "draw a ground plane at the domain floor"),
        ground_color: Vec3 = v3([0.2, 0.19, 0.17], 0.0, 10.0, "", LIVE, "ground colour"),
        background_top: Vec3 = v3([0.15, 0.3, 0.65], 0.0, 10.0, "", LIVE, "backdrop colour at the top"),
        background_bottom: Vec3 = v3([0.55, 0.6, 0.7], 0.0, 10.0, "", LIVE, "backdrop colour at the horizon"),
        step: f32 = f(0.75, 0.05, 4.0, "dx", LIVE, "ray-march step"),
        exposure: f32 = f(1.0, 0.0, 100.0, "", LIVE, "brightness before tone mapping"),
        light_units: Units = choice(Units::Gasfx, LIVE, "what the light strengths mean: gasfx (the phase function peaks near 1, ambient a fraction of the key light) or cycles (light_intensity a Cycles sun's strength, a normalised phase function, Lambertian surfaces, ambient the strength of a world of the backdrop's mean colour)"),
    }
}

pub fn spec() -> NodeSpec {
    NodeSpec {
        kind: KIND,
        category: "output",
        description: "CPU volume ray-marcher: Beer–Lambert absorption, volume shadows from a key, a fill and a point light, multiple scattering by octaves, blackbody fire, traced solids, ground plane.",
        inputs: vec![
            input(
                "density",
                PortType::Density,
                true,
                false,
                "the volume to draw",
            ),
            input(
                "camera",
                PortType::Camera,
                false,
                false,
                "a camera node: its position, target, field of view, lens and shutter replace this node's camera (optional)",
            ),
        ],
        outputs: vec![output("image", PortType::Image, "the rendered frame")],
        params: Params::specs(),
    }
}

impl Params {
    pub fn render(&self) -> RenderParams {
        RenderParams {
            width: self.width as u32,
            height: self.height as u32,
            samples: self.samples as u32,
            camera_position: self.camera_position,
            camera_target: self.camera_target,
            fov_deg: self.fov,
            light_direction: self.light_direction,
            light_color: self.light_color,
            light_intensity: self.light_intensity,
            ambient: self.ambient,
            octaves: self.octaves as u32,
            fill_direction: self.fill_direction,
            fill_color: self.fill_color,
            fill_intensity: self.fill_intensity,
            point_position: self.point_position,
            point_color: self.point_color,
            point_intensity: self.point_intensity,
            density_scale: self.density_scale,
            albedo: self.albedo,
            smoke_color: self.smoke_color,
            soot_color: self.soot_color,
            emission: self.emission,
            emission_temperature: self.emission_temperature,
            flame_intensity: self.flame_intensity,
            flame_exposure: self.flame_exposure,
            flame_light: self.flame_light,
            ground: self.ground,
            ground_color: self.ground_color,
            background_top: self.background_top,
            background_bottom: self.background_bottom,
            step: self.step,
            exposure: self.exposure,
            shutter: 0.0,
            aperture: 0.0,
            focus_distance: 0.0,
            light_units: match self.light_units {
                Units::Gasfx => crate::render::LightUnits::Gasfx,
                Units::Cycles => crate::render::LightUnits::Cycles,
            },
        }
    }
}

/// The look of a `render` node with every parameter at its default: what a graph without
/// one is drawn with (the GUI's viewport).
pub fn defaults() -> RenderParams {
    render_params(&Node::new(KIND, KIND).expect("a registered kind"))
}

/// The look of a `render` node (the GUI's viewport uses it too).
pub fn render_params(n: &Node) -> RenderParams {
    Params::read(n).render()
}

pub fn compile(cx: &mut Cx, n: &Node) -> Result<Value, GraphError> {
    let mut render = Params::read(n).render();
    let d = cx.required_density(n)?;
    match cx.input(n, "camera")? {
        Some((_, Value::Camera(c))) => {
            render.camera_position = c.position;
            render.camera_target = c.target;
            render.fov_deg = c.fov;
            render.aperture = c.aperture;
            render.focus_distance = c.focus_distance;
            render.shutter = c.shutter;
        }
        Some((id, other)) => {
            return Err(cx.structure(
                &id,
                format!(
                    "`{id}` gives {} where the render's camera goes",
                    other.what()
                ),
                "wire a camera node's `camera` output here",
            ));
        }
        None => {}
    }
    Ok(Value::Image(Image {
        render,
        include_particles: d.include_particles,
    }))
}

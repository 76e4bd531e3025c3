//! `wind`: ambient wind the grid's air relaxes toward, with optional gusts.

use super::param::{BIG, output};
use super::{Cx, LIVE, RESET, Source, Value};
use crate::graph::{GraphError, Node, NodeSpec, PortType};
use crate::sim::forces::{Force, Wind};
use glam::Vec3;

pub const KIND: &str = "wind";

params! {
    pub struct Params {
        velocity: Vec3 = v3([1.0, 0.0, 0.0], -BIG, BIG, "m/s", LIVE, "wind velocity"),
        strength: f32 = f(2.0, 0.0, 1e3, "1/s", LIVE, "how fast the air takes on the wind (relaxation rate; 0: off)"),
        gust: f32 = f(0.0, 0.0, 1.0, "", LIVE, "gust amplitude as a fraction of the wind speed (0: steady)"),
        gust_period: f32 = f(2.0, 1e-3, 1e4, "s", LIVE, "period of the gusts"),
        start: f32 = f(0.0, 0.0, 1e6, "s", RESET, "when the wind starts"),
        end: f32 = f(-1.0, -1.0, 1e6, "s", RESET, "when it stops (-1: never)"),
    }
}

pub fn spec() -> NodeSpec {
    NodeSpec {
        kind: KIND,
        category: "grid",
        description: "Ambient wind: along each axis it blows along, the grid's air relaxes toward the wind velocity (with optional gusts), bending plumes and smoke downwind; other axes are left alone.",
        inputs: vec![],
        outputs: vec![output(
            "sources",
            PortType::Sources,
            "the wind, for the grid's sources",
        )],
        params: Params::specs(),
    }
}

impl Params {
    fn force(&self) -> Force {
        Force::Wind(Wind {
            velocity: self.velocity,
            strength: self.strength,
            gust: self.gust,
            gust_period: self.gust_period,
            start: self.start,
            end: self.end,
        })
    }
}

/// [`super::NodeKind::retune`]: force `index`.
pub fn retune(n: &Node, s: &mut crate::sim::SimulationSetup, index: usize) {
    s.forces[index] = Params::read(n).force();
}

pub fn compile(_: &mut Cx, n: &Node) -> Result<Value, GraphError> {
    Ok(Value::Source(Source::Force(Params::read(n).force())))
}

#[cfg(test)]
mod tests {
    use crate::graph::{Graph, Link, Node, ParamValue, PortRef};
    use crate::runtime::Executor;
    use crate::sim::channels::Channel;

    fn node(kind: &str, id: &str, params: &[(&str, ParamValue)]) -> Node {
        let mut n = Node::new(kind, id).unwrap();
        for (k, v) in params {
            n.set(k, v.clone()).unwrap();
        }
        n
    }

    fn link(from: &str, to: &str) -> Link {
        Link {
            from: PortRef::parse(from).unwrap(),
            to: PortRef::parse(to).unwrap(),
        }
    }

    /// Smoke-weighted mean x of a hot smoke source's plume on a 24³ grid after `frames`.
    fn smoke_x(wind: Option<[f64; 3]>, frames: usize) -> f64 {
        let mut g = Graph::new("plume");
        g.nodes = vec![
            node(
                "sphere",
                "ball",
                &[
                    ("center", ParamValue::Vec3([0.5, 0.2, 0.5])),
                    ("radius", ParamValue::Float(0.1)),
                ],
            ),
            node(
                "grid_source",
                "source",
                &[
                    ("smoke_rate", ParamValue::Float(5.0)),
                    ("temperature", ParamValue::Float(20.0)),
                ],
            ),
            node(
                "grid",
                "grid",
                &[
                    ("resolution", ParamValue::Int3([24, 24, 24])),
                    ("dx", ParamValue::Float(1.0 / 24.0)),
                    ("buoyancy_temperature", ParamValue::Float(0.1)),
                ],
            ),
        ];
        g.links = vec![
            link("ball.shape", "source.shape"),
            link("source.sources", "grid.sources"),
        ];
        if let Some(v) = wind {
            g.nodes.push(node(
                super::KIND,
                "wind",
                &[("velocity", ParamValue::Vec3(v))],
            ));
            g.links.push(link("wind.sources", "grid.sources"));
        }
        let s = crate::compile::compile(&g, "plume", 1.0).unwrap();
        let (d, dx) = (s.setup.grid.dims, s.setup.grid.dx);
        let mut exec = Executor::new(s);
        for _ in 0..frames {
            exec.step().unwrap();
        }
        let smoke = &exec.sim.grid.scalars[Channel::Smoke];
        let (mut m, mut mx) = (0.0f64, 0.0f64);
        for (c, &v) in smoke.iter().enumerate() {
            let (i, _, _) = d.ijk(c);
            m += v as f64;
            mx += v as f64 * ((i as f32 + 0.5) * dx) as f64;
        }
        assert!(m > 0.0, "the source made smoke");
        mx / m
    }

    #[test]
    fn wind_carries_the_plume_downwind_and_reversed_wind_the_other_way() {
        let still = smoke_x(None, 12);
        let east = smoke_x(Some([1.0, 0.0, 0.0]), 12);
        let west = smoke_x(Some([-1.0, 0.0, 0.0]), 12);
        assert!(east > still + 0.02, "east {east} vs still {still}");
        assert!(west < still - 0.02, "west {west} vs still {still}");
        // the scene is symmetric about its nozzle: the two shifts match
        let (a, b) = (east - still, still - west);
        assert!((a - b).abs() < 0.25 * a.max(b), "shifts {a} and {b}");
    }
}

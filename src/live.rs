//! An interactive simulation on a worker thread, as the GUI runs it: play, pause, step,
//! reset, live parameter changes, the frames of the session kept in memory under a cap,
//! and batch renders with progress. The caller never waits on a step: commands go down a
//! channel and frames come back on another. Nothing here knows about egui.

use crate::checkpoint::Retention;
use crate::graph::Graph;
use crate::runtime::{Executor, Job, Resume, run_job};
use crate::schedule::Schedule;
use crate::sim::channels::{Channel, Channels, Presence};
use crate::sim::{Dims, FrameReport};
use glam::Vec3;
use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::mpsc::{Receiver, Sender, SyncSender, TryRecvError, channel, sync_channel};
use std::thread::JoinHandle;

/// What the viewport draws of one simulated frame.
#[derive(Debug, Clone)]
pub struct FrameView {
    pub frame: i64,
    /// Simulated seconds at the end of the frame.
    pub time: f64,
    pub report: FrameReport,
    /// The cells of the fields below (a sparse simulation's window; else the box).
    pub dims: Dims,
    pub dx: f32,
    pub origin: Vec3,
    /// The box simulated (min and max corners), which the camera frames.
    pub domain: (Vec3, Vec3),
    /// The merged output density (grid smoke + particle splat), x fastest.
    pub density: Vec<f32>,
    /// Solid cells (1) of the grid; shared by every frame of one reset.
    pub solid: Arc<Vec<u8>>,
    /// The obstacles' surfaces where they are at this frame (shared while they stand
    /// still); None without obstacles.
    pub surface: Option<Arc<SolidSurface>>,
    /// The other merged channels the renderers shade (`ChannelSpec::shaded`: the
    /// temperature, flame and soot), where the graph burns (without fire the viewport
    /// draws the density alone); none otherwise.
    pub fields: Channels,
    /// The flame's point light at unit flame scale (`render::flame_point_light` with
    /// flame_intensity 1, flame_exposure 0, flame_light 1: its place and size do not
    /// depend on the look, its strength is linear in their product), where it burns:
    /// found here, on the simulation's thread, not in the viewport's frame.
    pub flame: Option<crate::render::FlamePoint>,
    /// SPH particles: position and speed.
    pub particles: Vec<[f32; 4]>,
    /// Wall seconds the worker spent on the step.
    pub step_seconds: f64,
}

impl FrameView {
    fn capture(exec: &Executor, solids: &Solids, report: FrameReport, secs: f64) -> Self {
        let gp = exec.sim.grid_params();
        let p = &exec.sim.particles;
        let mut view = Self {
            frame: exec.frame(),
            time: exec.sim.time(),
            report,
            dims: gp.dims,
            dx: gp.dx,
            origin: gp.origin,
            domain: {
                let bx = &exec.schedule.setup.grid;
                (bx.origin, bx.origin + bx.extent())
            },
            density: exec.sim.merged_density().to_vec(),
            solid: solids.mask.clone(),
            surface: solids.surface.clone(),
            fields: {
                let m = &exec.sim.merged().fields;
                let burns = m.iter().any(|(s, _)| s.presence == Presence::Fire);
                let mut f = Channels::with(0, |s| {
                    burns && s.shaded && s.channel != Channel::Smoke && m.has(s.channel)
                });
                for (s, v) in f.iter_mut() {
                    v.clone_from(&m[s.channel]);
                }
                f
            },
            particles: p
                .x
                .iter()
                .zip(&p.v)
                .map(|(x, v)| [x.x, x.y, x.z, v.length()])
                .collect(),
            flame: None,
            step_seconds: secs,
        };
        if view.fields.has(Channel::Flame) {
            let unit = crate::render::RenderParams {
                flame_intensity: 1.0,
                flame_exposure: 0.0,
                flame_light: 1.0,
                ..crate::nodes::render::defaults()
            };
            view.flame = crate::render::flame_point_light(&view.volume(&view.density), &unit);
        }
        view
    }

    /// The frame as the renderers read it, with `density` for its density (the merged
    /// one, or what a march attenuates by).
    pub fn volume<'a>(&'a self, density: &'a [f32]) -> crate::render::Volume<'a> {
        crate::render::Volume {
            dims: self.dims,
            dx: self.dx,
            origin: self.origin,
            ground: self.domain.0.y,
            box_size: (self.domain.1 - self.domain.0).max_element(),
            density,
            channels: std::array::from_fn(|k| {
                self.fields.get(crate::sim::channels::CHANNELS[k].channel)
            }),
            solid: Some(&self.solid),
            surface: self.surface.as_ref().map(|s| &s.shape),
            motion: None,
        }
    }

    /// Memory the frame holds (the solid mask and surface are shared between frames while
    /// the obstacles stand still, and not counted, as neither is while they move).
    pub fn bytes(&self) -> usize {
        self.density.len() * 4
            + self.fields.iter().map(|(_, v)| v.len() * 4).sum::<usize>()
            + self.particles.len() * 16
            + std::mem::size_of::<Self>()
    }

    /// World-space corners of the cells the fields cover (the box, or a sparse
    /// simulation's window; `domain` is the box).
    pub fn bounds(&self) -> (Vec3, Vec3) {
        let size = Vec3::new(
            self.dims.nx as f32,
            self.dims.ny as f32,
            self.dims.nz as f32,
        ) * self.dx;
        (self.origin, self.origin + size)
    }
}

/// Most distance samples along one axis of a [`SolidSurface`] (coarser than the grid
/// beyond it: the viewport's surfaces need no more).
const SURFACE_MAX_SAMPLES: usize = 192;

/// The obstacles' signed distance sampled at cell centres over their bounds (inside the
/// box, padded by two samples), which the GPU viewport sphere-traces as smooth surfaces
/// (trilinear between the samples; outside the samples' box, the distance to it, a lower
/// bound). The shape itself is kept for the CPU preview, which traces it exactly.
#[derive(Debug, Clone)]
pub struct SolidSurface {
    /// The obstacles posed at the frame.
    pub shape: crate::sim::shapes::Shape,
    /// Corner of the first sample's cell; samples lie at `origin + (i + 0.5) spacing`.
    pub origin: Vec3,
    pub spacing: f32,
    /// Samples along x, y, z (each ≥ 2).
    pub dims: [usize; 3],
    /// Signed distance, metres, x fastest.
    pub sdf: Vec<f32>,
}

impl SolidSurface {
    /// Samples `shape` over its bounds inside `domain` at `dx` (coarser where that would
    /// take more than [`SURFACE_MAX_SAMPLES`] along an axis); None where the shape lies
    /// outside the box.
    pub fn sample(shape: crate::sim::shapes::Shape, domain: (Vec3, Vec3), dx: f32) -> Option<Self> {
        use rayon::prelude::*;
        let (lo, hi) = shape.bounds_at(0.0);
        let spacing = dx.max((hi - lo).max_element() / (SURFACE_MAX_SAMPLES - 4) as f32);
        let pad = Vec3::splat(2.0 * spacing);
        let (lo, hi) = ((lo - pad).max(domain.0), (hi + pad).min(domain.1));
        if !(lo.is_finite() && hi.is_finite() && lo.cmplt(hi).all() && spacing > 0.0) {
            return None;
        }
        let n = ((hi - lo) / spacing).ceil();
        let dims = [n.x, n.y, n.z].map(|c| (c as usize).clamp(2, SURFACE_MAX_SAMPLES));
        let mut sdf = vec![0.0; dims[0] * dims[1] * dims[2]];
        sdf.par_chunks_mut(dims[0] * dims[1])
            .enumerate()
            .for_each(|(k, slab)| {
                for (c, d) in slab.iter_mut().enumerate() {
                    let (i, j) = (c % dims[0], c / dims[0]);
                    let p = lo + (Vec3::new(i as f32, j as f32, k as f32) + 0.5) * spacing;
                    *d = shape.sdf(p);
                }
            });
        Some(Self {
            shape,
            origin: lo,
            spacing,
            dims,
            sdf,
        })
    }

    /// The far corner of the samples' cells.
    pub fn max(&self) -> Vec3 {
        self.origin
            + Vec3::new(
                self.dims[0] as f32,
                self.dims[1] as f32,
                self.dims[2] as f32,
            ) * self.spacing
    }
}

/// The solid mask and surfaces the frames of one pose share.
struct Solids {
    mask: Arc<Vec<u8>>,
    surface: Option<Arc<SolidSurface>>,
}

impl Solids {
    fn of(exec: &Executor) -> Self {
        let domain = {
            let bx = &exec.schedule.setup.grid;
            (bx.origin, bx.origin + bx.extent())
        };
        Self {
            mask: Arc::new(exec.sim.grid.solid.clone()),
            surface: exec
                .posed_obstacles()
                .and_then(|s| SolidSurface::sample(s, domain, exec.sim.grid_params().dx))
                .map(Arc::new),
        }
    }
}

pub enum Command {
    Play,
    Pause,
    /// Simulate one frame, then pause.
    Step,
    /// Start again from frame 0 with this schedule.
    Reset(Box<Schedule>),
    /// Take these parameters from the next frame on (same structure).
    Live(Box<Schedule>),
}

pub enum Event {
    Frame(Arc<FrameView>),
    /// The simulation was reset (drop the frames kept so far).
    Reset,
    /// Playback reached the graph's last frame and paused.
    Finished,
    Failed(String),
}

/// The worker thread and its channels.
pub struct Session {
    commands: Sender<Command>,
    events: Receiver<Event>,
    worker: Option<JoinHandle<()>>,
}

/// Called on the worker thread after each event is sent (the GUI asks for a repaint).
pub type Waker = Arc<dyn Fn() + Send + Sync>;

impl Session {
    pub fn start(schedule: Schedule) -> Self {
        Self::start_with_waker(schedule, Arc::new(|| {}))
    }

    /// Starts the worker; `wake` runs after every event it sends.
    pub fn start_with_waker(schedule: Schedule, wake: Waker) -> Self {
        let (ctx, crx) = channel();
        // a few frames in flight at most: if the UI stops draining (a modal file dialog),
        // the worker waits instead of queueing frames past the timeline's memory cap
        let (etx, erx) = sync_channel(4);
        let worker = std::thread::Builder::new()
            .name("gasfx-sim".into())
            .spawn(move || {
                // leave a core to the UI: the simulation is deterministic whatever the
                // thread count, so this changes no result
                let threads = std::thread::available_parallelism()
                    .map_or(1, |n| n.get().saturating_sub(1).max(1));
                match rayon::ThreadPoolBuilder::new().num_threads(threads).build() {
                    Ok(pool) => pool.install(|| worker(schedule, crx, etx, wake)),
                    Err(_) => worker(schedule, crx, etx, wake),
                }
            })
            .expect("spawn the simulation thread");
        Self {
            commands: ctx,
            events: erx,
            worker: Some(worker),
        }
    }

    pub fn send(&self, c: Command) {
        // a worker that has gone away has reported why already
        let _ = self.commands.send(c);
    }

    /// Events since the last call (never blocks).
    pub fn poll(&self) -> Vec<Event> {
        self.events.try_iter().collect()
    }

    /// Waits for the next event (tests and the CLI; the GUI polls).
    pub fn wait(&self) -> Option<Event> {
        self.events.recv().ok()
    }
}

impl Drop for Session {
    fn drop(&mut self) {
        // Closing the channel stops the worker after the step it is in; do not wait for
        // it (a 128³ frame takes seconds and the window should close at once).
        let (dead, _) = channel();
        drop(std::mem::replace(&mut self.commands, dead));
        drop(self.worker.take());
    }
}

fn worker(schedule: Schedule, commands: Receiver<Command>, sink: SyncSender<Event>, wake: Waker) {
    let events = Notify { sink, wake };
    let mut exec = Executor::new(schedule);
    let mut solids = Solids::of(&exec);
    // the window the solid mask was taken on (None: the whole box)
    let mut window = None;
    let mut playing = false;
    let mut step_once = false;
    loop {
        let busy = playing || step_once;
        let cmd = if busy {
            match commands.try_recv() {
                Ok(c) => Some(c),
                Err(TryRecvError::Empty) => None,
                Err(TryRecvError::Disconnected) => return,
            }
        } else {
            match commands.recv() {
                Ok(c) => Some(c),
                Err(_) => return,
            }
        };
        if let Some(c) = cmd {
            match c {
                Command::Play => playing = true,
                Command::Pause => playing = false,
                Command::Step => step_once = true,
                Command::Reset(s) => {
                    exec = Executor::new(*s);
                    solids = Solids::of(&exec);
                    window = None;
                    step_once = false;
                    if events.send(Event::Reset).is_err() {
                        return;
                    }
                }
                Command::Live(s) => {
                    let s = *s;
                    if let Err(e) = exec.sim.apply_live(s.setup.clone()) {
                        let _ = events.send(Event::Failed(e));
                    } else {
                        exec.schedule = s;
                    }
                }
            }
            continue;
        }
        if exec.frame() >= exec.schedule.frames.1 {
            playing = false;
            step_once = false;
            if events.send(Event::Finished).is_err() {
                return;
            }
            continue;
        }
        step_once = false;
        let t = std::time::Instant::now();
        let ev = match exec.step() {
            Ok(rep) => Event::Frame(Arc::new({
                // a sparse simulation's window moved (or grew), or the obstacles move:
                // its solid cells are new (the viewport draws them where they are now)
                let moving = exec.sim.setup.obstacles.as_ref().is_some_and(|s| s.moves());
                if moving {
                    solids = Solids::of(&exec);
                } else if rep.window != window {
                    // a window's mask is new; the surfaces, in world space, are not
                    solids.mask = Arc::new(exec.sim.grid.solid.clone());
                }
                window = rep.window;
                FrameView::capture(&exec, &solids, rep, t.elapsed().as_secs_f64())
            })),
            Err(e) => {
                playing = false;
                Event::Failed(format!("frame {}: {e}", exec.frame() + 1))
            }
        };
        if events.send(ev).is_err() {
            return;
        }
    }
}

/// The event channel plus the waker.
struct Notify {
    sink: SyncSender<Event>,
    wake: Waker,
}

impl Notify {
    fn send(&self, e: Event) -> Result<(), ()> {
        self.sink.send(e).map_err(|_| ())?;
        (self.wake)();
        Ok(())
    }
}

/// The frames simulated in this session, newest kept, oldest dropped past a byte cap.
pub struct Timeline {
    frames: VecDeque<Arc<FrameView>>,
    cap_bytes: usize,
    bytes: usize,
}

impl Timeline {
    pub fn new(cap_bytes: usize) -> Self {
        Self {
            frames: VecDeque::new(),
            cap_bytes,
            bytes: 0,
        }
    }

    pub fn clear(&mut self) {
        self.frames.clear();
        self.bytes = 0;
    }

    pub fn push(&mut self, f: Arc<FrameView>) {
        self.bytes += f.bytes();
        self.frames.push_back(f);
        // keep at least the newest frame whatever the cap
        while self.bytes > self.cap_bytes && self.frames.len() > 1 {
            let old = self.frames.pop_front().expect("len > 1");
            self.bytes -= old.bytes();
        }
    }

    /// First and last frame kept.
    pub fn range(&self) -> Option<(i64, i64)> {
        Some((self.frames.front()?.frame, self.frames.back()?.frame))
    }

    pub fn get(&self, frame: i64) -> Option<&Arc<FrameView>> {
        let first = self.frames.front()?.frame;
        self.frames.get(usize::try_from(frame - first).ok()?)
    }

    pub fn latest(&self) -> Option<&Arc<FrameView>> {
        self.frames.back()
    }

    pub fn bytes(&self) -> usize {
        self.bytes
    }

    pub fn len(&self) -> usize {
        self.frames.len()
    }

    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }
}

/// Progress of a batch render started from the GUI.
#[derive(Debug)]
pub enum RenderEvent {
    Frame {
        frame: i64,
        last: i64,
    },
    Done {
        frames: usize,
        out_dir: PathBuf,
    },
    Failed(String),
    /// The graph did not compile.
    Refused(String),
}

/// Compiles `graph` (its resolution times `scale`) and runs `gasfx run`'s job (same
/// executor, same outputs, checkpoints), all on its own thread.
pub fn start_render(
    graph: Graph,
    file: String,
    scale: f32,
    out_dir: PathBuf,
) -> Receiver<RenderEvent> {
    let (tx, rx) = channel();
    std::thread::Builder::new()
        .name("gasfx-render".into())
        .spawn(move || {
            let schedule = match crate::compile::compile(&graph, &file, scale) {
                Ok(s) => s,
                Err(e) => {
                    let _ = tx.send(RenderEvent::Refused(e.to_string()));
                    return;
                }
            };
            let frames = schedule.frames;
            let mut exec = Executor::new(schedule);
            let job = Job {
                out_dir: out_dir.clone(),
                frames,
                render: true,
                checkpoints: Some(Retention::default()),
                resume: Resume::Fresh,
                break_lock: false,
            };
            let r = run_job(&mut exec, &job, |p| {
                let sent = tx.send(RenderEvent::Frame {
                    frame: p.frame,
                    last: p.last,
                });
                // nobody listens any more (the app closed): stop after this frame
                if sent.is_err() {
                    std::ops::ControlFlow::Break(())
                } else {
                    std::ops::ControlFlow::Continue(())
                }
            });
            let _ = tx.send(match r {
                Ok(s) => RenderEvent::Done {
                    frames: s.reports.len(),
                    out_dir,
                },
                Err(e) => RenderEvent::Failed(e.to_string()),
            });
        })
        .expect("spawn the render thread");
    rx
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::ParamValue;
    use crate::{compile, edit, graph};

    fn schedule(g: &graph::Graph) -> Schedule {
        compile::compile(g, "t", 0.2).unwrap()
    }

    fn next_frame(s: &Session) -> Arc<FrameView> {
        loop {
            match s.wait().expect("worker alive") {
                Event::Frame(f) => return f,
                Event::Failed(e) => panic!("{e}"),
                _ => {}
            }
        }
    }

    #[test]
    fn steps_match_the_batch_executor_and_live_edits_apply_next_frame() {
        let g = edit::starter_graph();
        let s = Session::start(schedule(&g));
        s.send(Command::Step);
        let f1 = next_frame(&s);
        assert_eq!(f1.frame, 1);

        // the same frame from the executor `gasfx run` uses
        let mut exec = Executor::new(schedule(&g));
        exec.step().unwrap();
        assert_eq!(exec.sim.merged_density(), &f1.density[..]);

        // a live change: the state carries on, the parameter applies from frame 2
        let mut g2 = g.clone();
        edit::set_param(
            &mut g2,
            "grid",
            "buoyancy_temperature",
            ParamValue::Float(2.0),
        )
        .unwrap();
        assert_eq!(compile::change_cost(&g, &g2), compile::ChangeCost::Live);
        s.send(Command::Live(Box::new(schedule(&g2))));
        s.send(Command::Step);
        let f2 = next_frame(&s);
        assert_eq!(f2.frame, 2);
        exec.sim.apply_live(schedule(&g2).setup).unwrap();
        exec.step().unwrap();
        assert_eq!(exec.sim.merged_density(), &f2.density[..]);
        let mut plain = Executor::new(schedule(&g));
        plain.step().unwrap();
        plain.step().unwrap();
        assert_ne!(
            plain.sim.merged_density(),
            &f2.density[..],
            "the edit had effect"
        );

        // reset starts again at frame 1
        s.send(Command::Reset(Box::new(schedule(&g))));
        s.send(Command::Step);
        loop {
            match s.wait().unwrap() {
                Event::Reset => break,
                Event::Frame(_) => {}
                _ => {}
            }
        }
        assert_eq!(next_frame(&s).density, f1.density);
    }

    #[test]
    fn render_frames_writes_what_the_cli_job_writes() {
        let mut g = edit::starter_graph();
        g.frames = (1, 2);
        let dir = tempfile::tempdir().unwrap();
        let rx = start_render(g.clone(), "t".into(), 0.2, dir.path().to_path_buf());
        let mut seen = Vec::new();
        loop {
            match rx.recv().unwrap() {
                RenderEvent::Frame { frame, last } => seen.push((frame, last)),
                RenderEvent::Done { frames, .. } => {
                    assert_eq!(frames, 2);
                    break;
                }
                RenderEvent::Failed(e) | RenderEvent::Refused(e) => panic!("{e}"),
            }
        }
        assert_eq!(seen, vec![(1, 2), (2, 2)]);
        // a graph that does not compile is refused from the render thread, naming why
        let mut broken = edit::starter_graph();
        broken.nodes.retain(|n| n.kind != "grid");
        let rx = start_render(broken, "t".into(), 0.2, dir.path().join("no"));
        match rx.recv().unwrap() {
            RenderEvent::Refused(e) => assert!(e.contains("grid"), "{e}"),
            other => panic!("{other:?}"),
        }
        let stats = std::fs::read_to_string(dir.path().join("stats.jsonl")).unwrap();
        assert_eq!(stats.lines().count(), 2);
        let png = dir.path().join("frames").join("beauty.0002.png");
        assert!(png.is_file(), "{png:?}");
        // the same frame as a batch run of the same schedule
        let mut exec = Executor::new(schedule(&g));
        exec.step().unwrap();
        exec.step().unwrap();
        let hash = crate::export::density_hash(exec.sim.merged_density());
        assert!(stats.lines().last().unwrap().contains(&hash));
    }

    /// A moving obstacle is drawn where it is in every frame: the rising rocket body's
    /// cells of frame 6 are not those of frame 1, while a still obstacle's mask is shared.
    #[test]
    fn frames_carry_a_moving_obstacles_cells_where_it_is() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs");
        let frames = |name: &str| {
            let g = crate::graph::load_file(&path.join(format!("{name}.ron"))).unwrap();
            let s = Session::start(compile::compile(&g, name, 0.25).unwrap());
            s.send(Command::Step);
            let first = next_frame(&s);
            let mut last = first.clone();
            // queued steps collapse into one: ask for each frame in turn
            while last.frame < 6 {
                s.send(Command::Step);
                last = next_frame(&s);
            }
            (first, last)
        };
        let (a, b) = frames("rocket_body");
        assert_ne!(a.solid, b.solid, "the body rose");
        let (sa, sb) = (a.surface.as_ref().unwrap(), b.surface.as_ref().unwrap());
        assert!(
            sa.shape != sb.shape && sa.sdf != sb.sdf,
            "its surface is sampled where it is"
        );
        let (a, b) = frames("rocket");
        assert!(Arc::ptr_eq(&a.solid, &b.solid));
        assert!(Arc::ptr_eq(
            a.surface.as_ref().unwrap(),
            b.surface.as_ref().unwrap()
        ));
    }

    #[test]
    fn a_surface_samples_the_distance_of_its_shape_inside_the_box() {
        use crate::sim::shapes::Shape;
        let ball = Shape::Sphere {
            center: Vec3::new(0.5, 0.2, 0.5),
            radius: 0.25,
        };
        let domain = (Vec3::ZERO, Vec3::ONE);
        let s = SolidSurface::sample(ball.clone(), domain, 0.02).unwrap();
        // clipped by the box's floor, padded by two samples elsewhere
        assert_eq!(s.origin.y, 0.0);
        assert!((s.origin.x - (0.25 - 0.04)).abs() < 1e-6);
        assert!(s.max().x >= 0.75 + 0.04 - 1e-6 && s.max().x <= 0.75 + 0.06 + 1e-6);
        let [nx, ny, _] = s.dims;
        for (c, &d) in s.sdf.iter().enumerate().step_by(7) {
            let (i, j, k) = (c % nx, (c / nx) % ny, c / (nx * ny));
            let p = s.origin + (Vec3::new(i as f32, j as f32, k as f32) + 0.5) * s.spacing;
            assert_eq!(d, ball.sdf(p));
        }
        // a huge shape is sampled coarser than the grid, never more than the cap an axis
        let wide = Shape::Box {
            center: Vec3::splat(0.5),
            half: Vec3::new(10.0, 0.1, 0.1),
            rotation_deg: Vec3::ZERO,
        };
        let w = SolidSurface::sample(wide, (Vec3::splat(-20.0), Vec3::splat(20.0)), 0.01).unwrap();
        assert!(w.dims.iter().all(|&n| n <= SURFACE_MAX_SAMPLES) && w.spacing > 0.01);
        let away = Shape::Sphere {
            center: Vec3::splat(5.0),
            radius: 0.5,
        };
        assert!(SolidSurface::sample(away, domain, 0.02).is_none());
    }

    #[test]
    fn a_structural_setup_is_refused_live() {
        let g = edit::starter_graph();
        let mut exec = Executor::new(schedule(&g));
        let bigger = compile::compile(&g, "t", 0.3).unwrap();
        assert!(exec.sim.apply_live(bigger.setup).is_err());
    }

    #[test]
    fn timeline_keeps_the_newest_frames_under_the_cap() {
        let d = Dims::new(4, 4, 4);
        let frame = |n: i64| {
            Arc::new(FrameView {
                frame: n,
                time: n as f64,
                report: FrameReport::default(),
                dims: d,
                dx: 0.25,
                origin: Vec3::ZERO,
                domain: (Vec3::ZERO, Vec3::ONE),
                density: vec![n as f32; d.len()],
                solid: Arc::new(vec![0; d.len()]),
                surface: None,
                fields: Default::default(),
                flame: None,
                particles: vec![[0.0; 4]; 3],
                step_seconds: 0.0,
            })
        };
        let one = frame(1).bytes();
        let mut t = Timeline::new(one * 2 + one / 2);
        assert!(t.is_empty() && t.range().is_none());
        for n in 1..=4 {
            t.push(frame(n));
        }
        assert_eq!(
            t.range(),
            Some((3, 4)),
            "two fit under the cap, the oldest went"
        );
        assert_eq!(t.get(3).unwrap().density[0], 3.0);
        assert!(t.get(2).is_none() && t.get(5).is_none());
        assert_eq!(t.bytes(), 2 * one);
        let mut tiny = Timeline::new(1);
        tiny.push(frame(7));
        assert_eq!(tiny.len(), 1, "the newest frame stays whatever the cap");
        t.clear();
        assert_eq!((t.len(), t.bytes()), (0, 0));
    }
}

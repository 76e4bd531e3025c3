//! The executor that runs a compiled schedule frame by frame, and the batch job the CLI
//! (and the GUI's "Render frames…") drive: simulate, render, write frames and stats.

use crate::checkpoint;
use crate::export;
use crate::flipbook::Flipbooks;
use crate::render::{self, Volume};
use crate::render_cache;
use crate::schedule::{ImageFormat, ImageOutput, Schedule, VolumeFormat, VolumeOutput};
use crate::sim::channels::{CHANNELS, Channel};
use crate::sim::{FrameReport, SimError, Simulation, SimulationSetup};
use crate::volume;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::time::Instant;
use thiserror::Error;

/// Runs a schedule: owns the simulation state.
pub struct Executor {
    pub schedule: Schedule,
    pub sim: Simulation,
}

impl Executor {
    pub fn new(schedule: Schedule) -> Self {
        let sim = Simulation::new(schedule.setup.clone());
        Self { schedule, sim }
    }

    /// Frames completed so far (0 before the first step).
    pub fn frame(&self) -> i64 {
        self.sim.frame
    }

    /// Simulates the next frame. The simulation's keyed parameters follow their tracks at
    /// every substep and grid step (between keys the values move within the frame); the
    /// outputs' keyed parameters are set once, to their values at the frame.
    pub fn step(&mut self) -> Result<FrameReport, SimError> {
        self.animate_outputs(self.sim.frame + 1)?;
        match self.schedule.tracks.clone() {
            Some(t) => self
                .sim
                .step_frame_with(Some(&|f, s: &mut SimulationSetup| t.apply(f, s))),
            None => self.sim.step_frame(),
        }
    }

    /// The schedule with the outputs' keyed parameters at `frame` (None: none is keyed).
    fn at_frame(&self, frame: i64) -> Result<Option<Schedule>, SimError> {
        let Some(a) = self.schedule.animation.clone() else {
            return Ok(None);
        };
        crate::compile::compile(&a.graph.at_frame(frame as f64), &a.file, a.scale)
            .map(Some)
            .map_err(|e| SimError::Animation {
                frame,
                message: e.to_string(),
            })
    }

    /// Sets the outputs' keyed parameters (a camera, an exposure) to `frame`, for
    /// rendering a cached frame.
    pub fn animate_outputs(&mut self, frame: i64) -> Result<(), SimError> {
        if let Some(s) = self.at_frame(frame)? {
            self.schedule.images = s.images;
            self.schedule.volumes = s.volumes;
            self.schedule.flipbooks = s.flipbooks;
        }
        Ok(())
    }

    /// The density an output draws: merged (the merge node's default), or grid smoke only.
    pub fn density_for(&self, include_particles: bool) -> &[f32] {
        if include_particles {
            self.sim.merged_density()
        } else {
            &self.sim.grid.scalars[Channel::Smoke]
        }
    }

    /// Channel `c` as an output draws it: merged with the particles' splat, or the
    /// grid's alone; None where the simulation has no such channel.
    pub fn channel_for(&self, c: Channel, include_particles: bool) -> Option<&[f32]> {
        if include_particles {
            self.sim.merged().channel(c)
        } else {
            let v = &self.sim.grid.scalars[c];
            self.sim.grid.scalars.has(c).then_some(v.as_slice())
        }
    }

    /// Writes one frame of a volume output under `dir/volumes/`.
    pub fn write_volume(&self, out: &VolumeOutput, dir: &Path, frame: i64) -> std::io::Result<()> {
        let gp = self.sim.grid_params();
        let place = volume::Placement {
            dims: gp.dims,
            dx: gp.dx,
            origin: gp.origin,
        };
        let density = self.density_for(out.include_particles);
        let vdir = dir.join("volumes");
        std::fs::create_dir_all(&vdir)?;
        match out.format {
            VolumeFormat::Vdb => {
                let bytes = self.vdb_frame(out, density, &place);
                export::atomic_write(&vdir.join(format!("{}.{frame:04}.vdb", out.name)), &bytes)
            }
            VolumeFormat::Vol => {
                export::atomic_write(
                    &vdir.join(format!("{}_density.{frame:04}.vol", out.name)),
                    &volume::vol_bytes(density, &place),
                )?;
                for &c in &out.channels {
                    if let Some(values) = self.channel_for(c, out.include_particles) {
                        export::atomic_write(
                            &vdir.join(format!("{}_{}.{frame:04}.vol", out.name, c.name())),
                            &volume::vol_bytes(values, &place),
                        )?;
                    }
                }
                Ok(())
            }
        }
    }

    /// One frame of a VDB output in memory: `density` and the output's channels, the
    /// density-like ones (density, fuel, flame, soot) clipped at the output's tolerance,
    /// the others (temperature, vel) active where a support channel is.
    pub fn vdb_frame(
        &self,
        out: &VolumeOutput,
        density: &[f32],
        place: &volume::Placement,
    ) -> Vec<u8> {
        use volume::{Active, VdbGrid};
        let clipped = |values: &[f32]| {
            let t = out.clip.threshold(values);
            if t > 0.0 {
                Active::Above(t)
            } else {
                Active::NonZero
            }
        };
        let on = |a: Active, v: f32| match a {
            Active::Above(t) => v > t,
            _ => v != 0.0,
        };
        // temperature and velocity are active where a support channel is (the density,
        // flame and soot: the visible gas)
        let d_active = clipped(density);
        let supports: Vec<(&[f32], Active)> = CHANNELS
            .iter()
            .filter(|s| s.support && s.channel != Channel::Smoke)
            .filter_map(|s| self.channel_for(s.channel, out.include_particles))
            .map(|v| (v, clipped(v)))
            .collect();
        let support: Vec<bool> = (0..density.len())
            .map(|c| on(d_active, density[c]) || supports.iter().any(|&(v, a)| on(a, v[c])))
            .collect();
        let mut grids = vec![VdbGrid {
            name: "density",
            data: volume::Channel::Scalar(density),
            active: d_active,
            half: out.half,
        }];
        for &c in &out.channels {
            let Some(values) = self.channel_for(c, out.include_particles) else {
                continue;
            };
            let like = c.spec().density_like;
            grids.push(VdbGrid {
                name: c.name(),
                data: volume::Channel::Scalar(values),
                active: if like {
                    clipped(values)
                } else {
                    Active::Mask(&support)
                },
                half: out.half && like,
            });
        }
        let vel = if out.velocity {
            self.sim.grid.cell_velocities()
        } else {
            Vec::new()
        };
        if out.velocity {
            grids.push(VdbGrid {
                name: "vel",
                data: volume::Channel::Vector(&vel),
                active: Active::Mask(&support),
                half: false,
            });
        }
        volume::vdb_bytes(&grids, place, out.storage)
    }

    /// Writes every image and volume output of the current frame.
    pub fn write_outputs(&self, dir: &Path, frame: i64) -> Result<(), JobError> {
        for out in &self.schedule.images {
            let p = export::frame_path(dir, &out.name, frame, out.format.extension());
            let frames = dir.join("frames");
            match out.format {
                ImageFormat::Png => {
                    let img = self.render(out);
                    export::write_png(&p, &img).map_err(io(&frames))?;
                }
                ImageFormat::Exr { backdrop, passes } => {
                    let bytes = export::exr_bytes(&self.render_passes(out, backdrop), passes)
                        .map_err(io(&frames))?;
                    export::atomic_write(&p, &bytes).map_err(io(&frames))?;
                }
            }
        }
        for out in &self.schedule.volumes {
            let vdir = dir.join("volumes");
            self.write_volume(out, dir, frame).map_err(io(&vdir))?;
        }
        Ok(())
    }

    pub fn render(&self, out: &ImageOutput) -> image::RgbImage {
        let posed = self.posed_obstacles();
        let vel = self.blur_velocity(out);
        render::render(&self.volume(out, posed.as_ref(), vel.as_ref()), &out.render)
    }

    /// The linear passes of an image output (EXR).
    pub fn render_passes(&self, out: &ImageOutput, backdrop: bool) -> render::Passes {
        let posed = self.posed_obstacles();
        let vel = self.blur_velocity(out);
        let v = self.volume(out, posed.as_ref(), vel.as_ref());
        render::render_passes(&v, &out.render, backdrop)
    }

    /// The cell-centred velocity components a motion-blurred output needs (None
    /// without motion blur).
    fn blur_velocity(&self, out: &ImageOutput) -> Option<[Vec<f32>; 3]> {
        (out.render.shutter > 0.0).then(|| self.sim.grid.cell_velocity_components())
    }

    /// The obstacles where they are at the current frame (a moving one posed by its
    /// motion), which the renderer traces as surfaces; None without obstacles.
    pub fn posed_obstacles(&self) -> Option<crate::sim::shapes::Shape> {
        let shape = self.sim.setup.obstacles.as_ref()?;
        let frame = self.sim.time() / f64::from(self.sim.frame_time().max(1e-9));
        Some(if shape.moves() {
            shape.at(frame)
        } else {
            shape.clone()
        })
    }

    /// The view of the current frame an image output draws.
    fn volume<'b>(
        &'b self,
        out: &ImageOutput,
        surface: Option<&'b crate::sim::shapes::Shape>,
        velocity: Option<&'b [Vec<f32>; 3]>,
    ) -> Volume<'b> {
        let gp = self.sim.grid_params();
        Volume {
            dims: gp.dims,
            dx: gp.dx,
            origin: gp.origin,
            ground: self.schedule.setup.grid.origin.y,
            box_size: self.schedule.setup.grid.extent().max_element(),
            density: self.density_for(out.include_particles),
            channels: std::array::from_fn(|k| {
                let s = &CHANNELS[k];
                (s.shaded && s.channel != Channel::Smoke)
                    .then(|| self.channel_for(s.channel, out.include_particles))
                    .flatten()
            }),
            solid: Some(&self.sim.grid.solid),
            surface,
            motion: velocity.map(|v| render::Motion {
                velocity: [&v[0], &v[1], &v[2]],
                frame_seconds: self.sim.frame_time(),
            }),
        }
    }
}

/// Where a job starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Resume {
    /// From frame 0.
    Fresh,
    /// From the newest valid checkpoint in the output folder (or fresh if none).
    Latest,
    /// From the checkpoint of this frame (re-simulates what follows).
    FromFrame(i64),
}

/// A batch job.
#[derive(Debug, Clone)]
pub struct Job {
    pub out_dir: PathBuf,
    /// Inclusive frame range to write; frames before it are simulated but not written.
    pub frames: (i64, i64),
    pub render: bool,
    /// Write a checkpoint after every frame, pruned by this policy (None: no cache).
    pub checkpoints: Option<checkpoint::Retention>,
    pub resume: Resume,
    /// Take over the output folder's lock even where its owner cannot be checked (a run
    /// on another host).
    pub break_lock: bool,
}

/// The lock file that makes an output folder one run's at a time.
pub const LOCK_FILE: &str = ".gasfx.lock";

/// An output folder owned by this run until dropped: `DIR/.gasfx.lock` holds the owner's
/// pid and host. A lock whose owner is a dead process on this host is reported and
/// taken over (a run killed with SIGKILL must be resumable); one from another host is
/// refused unless `break_lock`, since its owner cannot be checked from here.
struct OutputLock(PathBuf);

fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|h| h.trim().to_string())
        .unwrap_or_else(|_| "unknown".into())
}

/// Whether process `pid` of this host is running.
fn process_alive(pid: u32) -> bool {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: kill with signal 0 only checks that the process exists.
        let r = unsafe { libc::kill(pid as libc::pid_t, 0) };
        r == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = pid;
        true
    }
}

impl OutputLock {
    fn acquire(dir: &Path, break_lock: bool, notices: &mut Vec<String>) -> Result<Self, JobError> {
        let path = dir.join(LOCK_FILE);
        let me = format!("{} {}\n", std::process::id(), host_name());
        for _ in 0..2 {
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
            {
                Ok(mut f) => {
                    use std::io::Write;
                    f.write_all(me.as_bytes()).map_err(io(&path))?;
                    return Ok(Self(path));
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let text = std::fs::read_to_string(&path).unwrap_or_default();
                    let mut parts = text.split_whitespace();
                    let pid: Option<u32> = parts.next().and_then(|p| p.parse().ok());
                    let host = parts.next().unwrap_or("unknown").to_string();
                    let here = host == host_name();
                    let who =
                        pid.map_or("an unknown process".to_string(), |p| format!("process {p}"));
                    match pid {
                        Some(pid) if here && process_alive(pid) => {
                            return Err(JobError::Locked {
                                dir: dir.to_path_buf(),
                                owner: format!("process {pid} on this host"),
                            });
                        }
                        Some(pid) if here => notices.push(format!(
                            "the output folder's lock of process {pid}, which is not running (taken over)"
                        )),
                        _ if break_lock => notices.push(format!(
                            "the output folder's lock of {who} on {host} (broken: --break-lock)"
                        )),
                        _ => {
                            return Err(JobError::Locked {
                                dir: dir.to_path_buf(),
                                owner: format!(
                                    "{who} on host {host}, which cannot be checked from here; if it is gone, rerun with --break-lock"
                                ),
                            });
                        }
                    }
                    std::fs::remove_file(&path).map_err(io(&path))?;
                }
                Err(e) => return Err(io(&path)(e)),
            }
        }
        Err(JobError::Locked {
            dir: dir.to_path_buf(),
            owner: "another run that took it at the same moment".into(),
        })
    }
}

impl Drop for OutputLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// What a job did.
#[derive(Debug, Default)]
pub struct Summary {
    pub reports: Vec<FrameReport>,
    /// The checkpoint frame the job continued from.
    pub resumed_from: Option<i64>,
    /// The frame after which the caller asked the job to stop, if it did before the end.
    pub stopped_after: Option<i64>,
    /// Checkpoints skipped because they failed their checksum, and flipbooks left
    /// unwritten because the run did not reach their frames, with the reason.
    pub skipped: Vec<String>,
    /// The flipbooks written.
    pub flipbooks: Vec<crate::flipbook::Written>,
}

#[derive(Debug, Error)]
pub enum JobError {
    #[error(transparent)]
    Checkpoint(#[from] checkpoint::CheckpointError),
    #[error(
        "no checkpoint for frame {frame} in {dir} (available: {available}); simulate it first (`gasfx run`), or pick one of those"
    )]
    NoCheckpoint {
        frame: i64,
        dir: PathBuf,
        available: String,
    },
    #[error(
        "{message} (writing into {path}); make room or fix the folder, then run again with --resume"
    )]
    Output { path: PathBuf, message: String },
    #[error(
        "output folder {0}: exists and is not a folder; it was left untouched (choose another --out)"
    )]
    NotAFolder(PathBuf),
    #[error("output folder {dir} is in use by {owner}; wait for it to end or choose another --out")]
    Locked { dir: PathBuf, owner: String },
    /// (`error`, not `source`: the message already holds it, and a source would print
    /// it twice in a chain)
    #[error("frame {frame}: {error}")]
    Sim { frame: i64, error: SimError },
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> JobError + '_ {
    move |e| JobError::Output {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// Prepares DIR: refuses an existing file, creates DIR/frames.
pub fn prepare_output(dir: &Path) -> Result<(), JobError> {
    if dir.exists() && !dir.is_dir() {
        return Err(JobError::NotAFolder(dir.to_path_buf()));
    }
    std::fs::create_dir_all(dir.join("frames")).map_err(io(dir))?;
    // sweep temporaries of an earlier run killed in the middle of a write (only ours:
    // export::atomic_write names them .gasfx-*.tmp)
    for sub in [
        dir.to_path_buf(),
        dir.join("frames"),
        checkpoint::cache_dir(dir),
    ] {
        for e in std::fs::read_dir(&sub).into_iter().flatten().flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if name.starts_with(".gasfx-") && name.ends_with(".tmp") {
                std::fs::remove_file(e.path()).map_err(io(&sub))?;
            }
        }
    }
    Ok(())
}

/// What the job reports after each frame (for progress bars).
pub struct Progress<'a> {
    pub frame: i64,
    pub last: i64,
    pub report: &'a FrameReport,
    pub render_seconds: f64,
    /// The frame's line of stats.jsonl, for the frames the job writes (None for those
    /// it only simulates).
    pub record: Option<&'a serde_json::Value>,
}

/// Restores the newest usable checkpoint (or the one of `Resume::FromFrame`).
fn resume(exec: &mut Executor, job: &Job, summary: &mut Summary) -> Result<(), JobError> {
    let want = match job.resume {
        Resume::Fresh => return Ok(()),
        Resume::Latest => None,
        Resume::FromFrame(f) => Some(f),
    };
    let on_disk = checkpoint::frames_on_disk(&job.out_dir);
    let candidates: Vec<i64> = on_disk
        .iter()
        .rev()
        .copied()
        .filter(|&f| f <= job.frames.1 && want.is_none_or(|w| w == f))
        .collect();
    for f in candidates {
        let path = checkpoint::path_for(&job.out_dir, f);
        match checkpoint::restore(&path, &mut exec.sim) {
            Ok(frame) => {
                summary.resumed_from = Some(frame);
                return Ok(());
            }
            Err(e @ checkpoint::CheckpointError::Invalid { .. }) => {
                summary.skipped.push(e.to_string())
            }
            Err(e) => return Err(e.into()),
        }
    }
    match want {
        Some(frame) => Err(JobError::NoCheckpoint {
            frame,
            dir: checkpoint::cache_dir(&job.out_dir),
            available: format!("{on_disk:?}"),
        }),
        None => Ok(()),
    }
}

/// Stats lines of an earlier run for frames up to `last`, to keep on resume.
fn earlier_stats(path: &Path, first: i64, last: i64) -> Vec<String> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter(|l| {
            serde_json::from_str::<serde_json::Value>(l)
                .ok()
                .and_then(|v| v["frame"].as_i64())
                .is_some_and(|f| f >= first && f <= last)
        })
        .map(str::to_string)
        .collect()
}

/// Checkpoints above this many bytes are written as they are made, after their frame,
/// rather than copied for the writer thread: the copy of a 256³ window's state (125 MB)
/// raised the run's peak memory by its size (BENCHMARKS.md, session 21).
const STREAM_ABOVE: usize = 64 << 20;

/// A frame's render cache (if any), then its checkpoint (`state` writes it), then the
/// pruning of older checkpoints by `policy`: on the writer thread, or at once for a large
/// state.
fn write_frame(
    out: &Path,
    frame: i64,
    cache: Option<&[u8]>,
    policy: checkpoint::Retention,
    state: impl FnOnce(&Path) -> std::io::Result<PathBuf>,
) -> std::io::Result<()> {
    if let Some(c) = cache {
        render_cache::write_bytes(out, frame, c)?;
    }
    state(out)?;
    checkpoint::prune(out, policy)
}

/// A frame's render cache and checkpoint being written on a thread of their own (at most
/// one frame's at a time), so that the next frame simulates meanwhile: a 128³ state is
/// 50 MB, written and synced every frame.
struct Writer {
    pending: Option<std::thread::JoinHandle<std::io::Result<()>>>,
    /// The cache folder, which errors name.
    dir: PathBuf,
}

impl Writer {
    /// Writes `frame`'s render cache (if any) and full state atomically, then prunes the
    /// states by `policy`; the previous frame's writes must be waited for first.
    fn start(
        &mut self,
        out: &Path,
        frame: i64,
        cache: Option<Vec<u8>>,
        state: Vec<u8>,
        policy: checkpoint::Retention,
    ) {
        debug_assert!(self.pending.is_none(), "one frame's writes at a time");
        let out = out.to_path_buf();
        self.pending = Some(std::thread::spawn(move || {
            write_frame(&out, frame, cache.as_deref(), policy, |out| {
                checkpoint::write_bytes(out, frame, &state)
            })
        }));
    }

    /// Waits for the writes in flight; their error, if any, naming the file.
    fn wait(&mut self) -> Result<(), JobError> {
        match self.pending.take().map(|h| h.join()) {
            None => Ok(()),
            Some(Ok(done)) => done.map_err(io(&self.dir)),
            Some(Err(panic)) => std::panic::resume_unwind(panic),
        }
    }
}

impl Drop for Writer {
    /// A job that ends on an error still lets its last writes finish (each is atomic).
    fn drop(&mut self) {
        if let Some(h) = self.pending.take() {
            let _ = h.join();
        }
    }
}

/// Runs frames up to `job.frames.1`, writing frames `job.frames` and their stats, and a
/// checkpoint after every frame; with `Resume`, continues from a checkpoint.
pub fn run_job(
    exec: &mut Executor,
    job: &Job,
    mut progress: impl FnMut(Progress) -> ControlFlow<()>,
) -> Result<Summary, JobError> {
    prepare_output(&job.out_dir)?;
    let mut summary = Summary::default();
    let _lock = OutputLock::acquire(&job.out_dir, job.break_lock, &mut summary.skipped)?;
    resume(exec, job, &mut summary)?;
    let stats_path = job.out_dir.join(&exec.schedule.stats_file);
    let mut lines = String::new();
    if let Some(f) = summary.resumed_from {
        for l in earlier_stats(&stats_path, job.frames.0, f) {
            lines.push_str(&l);
            lines.push('\n');
        }
    }
    // (after the lock: dropped before it, so a pending write ends while it is held)
    let mut writer = Writer {
        pending: None,
        dir: checkpoint::cache_dir(&job.out_dir),
    };
    let mut books = Flipbooks::new(if job.render {
        &exec.schedule.flipbooks
    } else {
        &[]
    });
    if let Some(r) = summary.resumed_from {
        backfill(&mut books, &exec.schedule, &job.out_dir, (job.frames.0, r))?;
    }
    while exec.frame() < job.frames.1 {
        let frame = exec.frame() + 1;
        let report = exec
            .step()
            .map_err(|error| JobError::Sim { frame, error })?;
        // the previous frame's checkpoint went to disk while this one was simulated:
        // if it failed, the run stops before this frame's outputs
        writer.wait()?;
        let mut render_seconds = 0.0;
        let mut record = None;
        if frame >= job.frames.0 {
            let t = Instant::now();
            if job.render {
                exec.write_outputs(&job.out_dir, frame)?;
                flip(&mut books, exec, &job.out_dir, &mut summary.flipbooks)?;
            }
            render_seconds = t.elapsed().as_secs_f64();
            let hash = export::density_hash(exec.sim.merged_density());
            let r = export::stats_record(&report, render_seconds, &hash);
            lines.push_str(&r.to_string());
            lines.push('\n');
            record = Some(r);
            export::atomic_write(&stats_path, lines.as_bytes()).map_err(io(&stats_path))?;
        }
        if let Some(policy) = job.checkpoints {
            // what `gasfx render` needs of every frame, then the full state resume needs:
            // made here, written while the next frame is simulated
            let cache =
                (frame >= job.frames.0).then(|| render_cache::bytes(&exec.schedule, &exec.sim));
            if checkpoint::size(&exec.sim) > STREAM_ABOVE {
                // a large state is written now, as it is made, not copied for the thread
                // (the copy would add its size to the run's peak memory)
                let sim = &exec.sim;
                write_frame(&job.out_dir, frame, cache.as_deref(), policy, |out| {
                    checkpoint::write(out, sim)
                })
                .map_err(io(&writer.dir))?;
            } else {
                let state = checkpoint::bytes(&exec.sim).map_err(io(&writer.dir))?;
                writer.start(&job.out_dir, exec.sim.frame, cache, state, policy);
            }
        }
        let flow = progress(Progress {
            frame,
            last: job.frames.1,
            report: &report,
            render_seconds,
            record: record.as_ref(),
        });
        summary.reports.push(report);
        // asked to stop (a signal): the frame, its stats and its checkpoint are written
        if flow.is_break() && exec.frame() < job.frames.1 {
            summary.stopped_after = Some(frame);
            break;
        }
    }
    writer.wait()?;
    if summary.stopped_after.is_none() {
        summary.skipped.extend(books.unfinished());
    }
    Ok(summary)
}

/// Keeps the current frame for the flipbooks that want it and writes those complete.
fn flip(
    books: &mut Flipbooks,
    exec: &Executor,
    dir: &Path,
    written: &mut Vec<crate::flipbook::Written>,
) -> Result<(), JobError> {
    if books.wants(exec.frame()) {
        books.capture(exec);
        let files = books
            .write_ready(dir, exec.sim.frame_time())
            .map_err(io(&dir.join("flipbooks")))?;
        written.extend(files);
    }
    Ok(())
}

/// A resumed job's flipbooks take the frames `frames` that it does not simulate again
/// from their render caches (a run with checkpoints writes one every frame); a frame
/// without one stays missing and is reported at the end.
fn backfill(
    books: &mut Flipbooks,
    schedule: &Schedule,
    dir: &Path,
    frames: (i64, i64),
) -> Result<(), JobError> {
    let wanted: Vec<i64> = (frames.0..=frames.1).filter(|&f| books.wants(f)).collect();
    if wanted.is_empty() {
        return Ok(());
    }
    let caches = render_cache::frames_on_disk(dir);
    let mut past = Executor::new(schedule.clone());
    for f in wanted.into_iter().filter(|f| caches.contains(f)) {
        render_cache::restore(
            &render_cache::path_for(dir, f),
            &past.schedule,
            &mut past.sim,
        )?;
        past.animate_outputs(f)
            .map_err(|error| JobError::Sim { frame: f, error })?;
        books.capture(&past);
    }
    Ok(())
}

/// Renders frames `frames` of an earlier run from its caches, without simulating (farm
/// renders in parallel while the simulation runs once): each frame's render cache (a run
/// with checkpoints writes one per frame), or where there is none its full checkpoint.
/// Returns the flipbooks written, and those the frames did not complete (one line each).
pub fn render_from_cache(
    exec: &mut Executor,
    out_dir: &Path,
    frames: (i64, i64),
    mut progress: impl FnMut(i64),
) -> Result<(Vec<crate::flipbook::Written>, Vec<String>), JobError> {
    prepare_output(out_dir)?;
    let mut books = Flipbooks::new(&exec.schedule.flipbooks);
    let mut written = Vec::new();
    let caches = render_cache::frames_on_disk(out_dir);
    let states = checkpoint::frames_on_disk(out_dir);
    for frame in frames.0..=frames.1 {
        if caches.contains(&frame) {
            render_cache::restore(
                &render_cache::path_for(out_dir, frame),
                &exec.schedule,
                &mut exec.sim,
            )?;
        } else if states.contains(&frame) {
            checkpoint::restore(&checkpoint::path_for(out_dir, frame), &mut exec.sim)?;
        } else {
            let mut available: Vec<i64> = caches.iter().chain(&states).copied().collect();
            available.sort_unstable();
            available.dedup();
            return Err(JobError::NoCheckpoint {
                frame,
                dir: checkpoint::cache_dir(out_dir),
                available: format!("{available:?}"),
            });
        }
        exec.animate_outputs(frame)
            .map_err(|error| JobError::Sim { frame, error })?;
        exec.write_outputs(out_dir, frame)?;
        flip(&mut books, exec, out_dir, &mut written)?;
        progress(frame);
    }
    Ok((written, books.unfinished()))
}

//! The executor that runs a compiled schedule frame by frame, and the batch job the CLI
//! (and the GUI's "Render frames…") drive: simulate, render, write frames and stats.

use crate::compile::{ImageOutput, Schedule};
use crate::export;
use crate::render::{self, Volume};
use crate::sim::{FrameReport, SimError, Simulation};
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

    pub fn step(&mut self) -> Result<FrameReport, SimError> {
        self.sim.step_frame()
    }

    /// The density an image output draws: merged, or grid smoke only.
    pub fn density_for(&self, out: &ImageOutput) -> &[f32] {
        if out.include_particles {
            self.sim.merged_density()
        } else {
            &self.sim.grid.smoke
        }
    }

    pub fn render(&self, out: &ImageOutput) -> image::RgbImage {
        let gp = &self.schedule.setup.grid;
        let vol = Volume {
            dims: gp.dims,
            dx: gp.dx,
            origin: gp.origin,
            density: self.density_for(out),
            temperature: Some(&self.sim.grid.temperature),
            solid: Some(&self.sim.grid.solid),
        };
        render::render(&vol, &out.render)
    }
}

/// A batch job.
#[derive(Debug, Clone)]
pub struct Job {
    pub out_dir: PathBuf,
    /// Inclusive frame range to write; frames before it are simulated but not written.
    pub frames: (i64, i64),
    pub render: bool,
}

#[derive(Debug, Error)]
pub enum JobError {
    #[error("output folder {path}: {message}")]
    Output { path: PathBuf, message: String },
    #[error("frame {frame}: {source}")]
    Sim { frame: i64, source: SimError },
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
        return Err(JobError::Output {
            path: dir.to_path_buf(),
            message: "exists and is not a folder; it was left untouched (choose another --out)"
                .into(),
        });
    }
    std::fs::create_dir_all(dir.join("frames")).map_err(io(dir))
}

/// What the job reports after each frame (for progress bars).
pub struct Progress<'a> {
    pub frame: i64,
    pub last: i64,
    pub report: &'a FrameReport,
    pub render_seconds: f64,
}

/// Runs frames 1..=last, writing frames `job.frames` and the stats of those frames.
pub fn run_job(
    exec: &mut Executor,
    job: &Job,
    mut progress: impl FnMut(Progress),
) -> Result<Vec<FrameReport>, JobError> {
    prepare_output(&job.out_dir)?;
    let stats_path = job.out_dir.join(&exec.schedule.stats_file);
    let mut lines = String::new();
    let mut reports = Vec::new();
    while exec.frame() < job.frames.1 {
        let frame = exec.frame() + 1;
        let report = exec
            .step()
            .map_err(|source| JobError::Sim { frame, source })?;
        if frame < job.frames.0 {
            progress(Progress {
                frame,
                last: job.frames.1,
                report: &report,
                render_seconds: 0.0,
            });
            continue;
        }
        let t = Instant::now();
        if job.render {
            for out in &exec.schedule.images {
                let img = exec.render(out);
                let p = export::frame_path(&job.out_dir, &out.name, frame);
                export::write_png(&p, &img).map_err(io(&p))?;
            }
        }
        let render_seconds = t.elapsed().as_secs_f64();
        let hash = export::density_hash(exec.sim.merged_density());
        lines.push_str(&export::stats_record(&report, render_seconds, &hash).to_string());
        lines.push('\n');
        export::atomic_write(&stats_path, lines.as_bytes()).map_err(io(&stats_path))?;
        progress(Progress {
            frame,
            last: job.frames.1,
            report: &report,
            render_seconds,
        });
        reports.push(report);
    }
    Ok(reports)
}

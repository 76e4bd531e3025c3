//! `gasfx._gasfx`: the native half of gasfx's Python module, a thin layer over the
//! crate's graph loader, compiler and executor (the same code paths as the CLI). The
//! documented API, its docstrings and types live in `python/gasfx/__init__.py`, which
//! wraps these classes; figures cross as JSON text (the stats.jsonl records) and fields
//! as flat float32 NumPy arrays that the wrapper reshapes without a copy.

use gasfx::graph::{self, Graph, GraphError};
use gasfx::runtime::{self, Executor, Job, JobError, Resume};
use gasfx::sim::channels::{CHANNELS, Channel};
use numpy::IntoPyArray;
use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;
use std::path::PathBuf;
use std::sync::Mutex;

/// `gasfx.GraphError(message, file, line, column, node, param, hint)`.
fn graph_error(py: Python<'_>, e: &GraphError) -> PyErr {
    let (line, column) = e.pos.unzip();
    raise(
        py,
        "GraphError",
        (
            e.to_string(),
            e.file.clone(),
            line,
            column,
            e.node.clone(),
            e.param.clone(),
            e.hint.clone(),
        ),
    )
}

/// An exception class of the `gasfx` package built from `args`.
fn raise<A: for<'py> pyo3::call::PyCallArgs<'py>>(py: Python<'_>, class: &str, args: A) -> PyErr {
    let made = py
        .import("gasfx")
        .and_then(|m| m.getattr(class))
        .and_then(|c| c.call1(args));
    match made {
        Ok(e) => PyErr::from_value(e),
        Err(e) => e,
    }
}

fn job_error(py: Python<'_>, e: JobError) -> PyErr {
    match e {
        JobError::Sim { frame, error } => raise(
            py,
            "SimulationError",
            (format!("frame {frame}: {error}"), Some(frame)),
        ),
        JobError::Output { .. } | JobError::NotAFolder(_) | JobError::Locked { .. } => {
            PyOSError::new_err(e.to_string())
        }
        other => raise(py, "SimulationError", (other.to_string(), None::<i64>)),
    }
}

fn pool(threads: Option<usize>) -> PyResult<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()
        .map_err(|e| PyOSError::new_err(format!("cannot start worker threads: {e}")))
}

/// A graph document (the native half of `gasfx.Graph`).
#[pyclass(module = "gasfx._gasfx", name = "Graph")]
#[derive(Clone)]
struct NativeGraph {
    graph: Graph,
    file: String,
}

#[pymethods]
impl NativeGraph {
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        let graph = graph::load_file(&path).map_err(|e| graph_error(py, &e))?;
        Ok(Self {
            graph,
            file: path.display().to_string(),
        })
    }

    #[staticmethod]
    fn parse(py: Python<'_>, text: &str, file: &str) -> PyResult<Self> {
        let graph = graph::load_str(text, file).map_err(|e| graph_error(py, &e))?;
        Ok(Self {
            graph,
            file: file.to_string(),
        })
    }

    /// `NODE.PARAM=VALUE` with VALUE in RON, as the CLI's `--set`.
    fn set(&mut self, py: Python<'_>, assignment: &str) -> PyResult<()> {
        graph::apply_override(&mut self.graph, assignment).map_err(|m| {
            let (node, param) = assignment
                .split_once('=')
                .and_then(|(l, _)| l.split_once('.'))
                .map_or((None, None), |(n, p)| {
                    (Some(n.to_string()), Some(p.to_string()))
                });
            raise(
                py,
                "GraphError",
                (
                    m,
                    self.file.clone(),
                    None::<usize>,
                    None::<usize>,
                    node,
                    param,
                    String::new(),
                ),
            )
        })
    }

    /// The compiled schedule as `gasfx check` prints it.
    #[pyo3(signature = (scale = 1.0))]
    fn check(&self, py: Python<'_>, scale: f32) -> PyResult<String> {
        let s = gasfx::compile::compile(&self.graph, &self.file, scale)
            .map_err(|e| graph_error(py, &e))?;
        Ok(s.describe())
    }

    fn to_ron(&self) -> String {
        self.graph.to_ron()
    }

    #[getter]
    fn name(&self) -> String {
        self.graph.name.clone()
    }

    #[getter]
    fn file(&self) -> String {
        self.file.clone()
    }

    #[getter]
    fn frames(&self) -> (i64, i64) {
        self.graph.frames
    }

    /// (id, kind) of every node, in file order.
    fn nodes(&self) -> Vec<(String, String)> {
        self.graph
            .nodes
            .iter()
            .map(|n| (n.id.clone(), n.kind.clone()))
            .collect()
    }
}

/// A running simulation (the native half of `gasfx.Simulation`).
#[pyclass(module = "gasfx._gasfx", name = "Simulation")]
struct NativeSimulation {
    exec: Mutex<Executor>,
    pool: rayon::ThreadPool,
    last: Mutex<Option<String>>,
}

#[pymethods]
impl NativeSimulation {
    #[new]
    #[pyo3(signature = (graph, scale = 1.0, threads = None))]
    fn new(
        py: Python<'_>,
        graph: &NativeGraph,
        scale: f32,
        threads: Option<usize>,
    ) -> PyResult<Self> {
        if !(scale.is_finite() && scale > 0.0 && scale <= 8.0) {
            return Err(PyValueError::new_err(format!(
                "scale {scale}: give a factor in (0, 8], e.g. 0.25 for a quarter-resolution proxy"
            )));
        }
        let schedule = gasfx::compile::compile(&graph.graph, &graph.file, scale)
            .map_err(|e| graph_error(py, &e))?;
        let pool = pool(threads)?;
        let exec = py.detach(|| pool.install(|| Executor::new(schedule)));
        Ok(Self {
            exec: Mutex::new(exec),
            pool,
            last: Mutex::new(None),
        })
    }

    /// Simulates one frame; its stats record (JSON, the keys of stats.jsonl).
    fn step(&self, py: Python<'_>) -> PyResult<String> {
        let (pool, exec) = (&self.pool, &self.exec);
        let done = py.detach(|| {
            let mut guard = exec.lock().expect("simulation lock");
            let e: &mut Executor = &mut guard;
            let frame = e.frame() + 1;
            pool.install(|| e.step())
                .map(|r| {
                    let hash = gasfx::export::density_hash(e.sim.merged_density());
                    gasfx::export::stats_record(&r, 0.0, &hash).to_string()
                })
                .map_err(|error| JobError::Sim { frame, error })
        });
        let record = done.map_err(|e| job_error(py, e))?;
        *self.last.lock().expect("stats lock") = Some(record.clone());
        Ok(record)
    }

    #[getter]
    fn frame(&self) -> i64 {
        self.exec.lock().expect("simulation lock").frame()
    }

    /// The last frame's stats record (JSON), None before the first step.
    fn stats(&self) -> Option<String> {
        self.last.lock().expect("stats lock").clone()
    }

    /// Field `name` of the current frame, flat in x-fastest order, with its shape:
    /// (values, (nx, ny, nz)) or, for "velocity", (nx, ny, nz, 3) component after
    /// component. Names: the merged fields the outputs draw ("density" and every channel
    /// present: "temperature", "fuel", "flame", "soot"), the grid's own ("grid.smoke",
    /// "grid.temperature", …), "velocity" (cell-centred, m/s) and "solid" (1 in solid
    /// cells).
    fn field<'py>(&self, py: Python<'py>, name: &str) -> PyResult<(Bound<'py, PyAny>, Vec<usize>)> {
        let e = self.exec.lock().expect("simulation lock");
        let d = e.sim.grid_params().dims;
        let shape = vec![d.nx, d.ny, d.nz];
        let values: Vec<f32> = match name {
            "velocity" => {
                let planes = e.sim.grid.cell_velocity_components().concat();
                return Ok((
                    planes.into_pyarray(py).into_any(),
                    vec![d.nx, d.ny, d.nz, 3],
                ));
            }
            "solid" => e.sim.grid.solid.iter().map(|&s| f32::from(s)).collect(),
            "density" => e.density_for(true).to_vec(),
            other => {
                let (c, merged) = match other.strip_prefix("grid.") {
                    Some(g) => (Channel::named(g), false),
                    None => (
                        Channel::merged_named(other).filter(|c| *c != Channel::Smoke),
                        true,
                    ),
                };
                match c.and_then(|c| e.channel_for(c, merged)) {
                    Some(v) => v.to_vec(),
                    None => {
                        return Err(PyValueError::new_err(format!(
                            "no field `{other}` in this simulation; it has {}",
                            field_names(&e).join(", ")
                        )));
                    }
                }
            }
        };
        Ok((values.into_pyarray(py).into_any(), shape))
    }

    /// The names `field` takes for this simulation.
    fn fields(&self) -> Vec<String> {
        field_names(&self.exec.lock().expect("simulation lock"))
    }

    /// (dims, dx, origin) of the cells the fields cover (a sparse simulation's window).
    fn grid(&self) -> ((usize, usize, usize), f32, (f32, f32, f32)) {
        let e = self.exec.lock().expect("simulation lock");
        let g = e.sim.grid_params();
        (
            (g.dims.nx, g.dims.ny, g.dims.nz),
            g.dx,
            (g.origin.x, g.origin.y, g.origin.z),
        )
    }

    /// Writes the graph's image, volume and flipbook outputs of the current frame under
    /// `out` (a flipbook once all its frames have been written from one simulation).
    fn write_outputs(&self, py: Python<'_>, out: PathBuf) -> PyResult<()> {
        let (pool, exec) = (&self.pool, &self.exec);
        py.detach(|| {
            let guard = exec.lock().expect("simulation lock");
            let e: &Executor = &guard;
            runtime::prepare_output(&out)?;
            pool.install(|| e.write_outputs(&out, e.frame()))
        })
        .map_err(|e| job_error(py, e))
    }

    /// Writes the full state (`out/cache/state.<frame>.gfxc`); returns its path.
    fn checkpoint(&self, py: Python<'_>, out: PathBuf) -> PyResult<PathBuf> {
        let exec = &self.exec;
        py.detach(|| gasfx::checkpoint::write(&out, &exec.lock().expect("simulation lock").sim))
            .map_err(|e| PyOSError::new_err(e.to_string()))
    }

    /// Continues from a checkpoint file written by `checkpoint` (or `gasfx run`);
    /// returns its frame.
    fn restore(&self, py: Python<'_>, path: PathBuf) -> PyResult<i64> {
        let exec = &self.exec;
        let r = py.detach(|| {
            gasfx::checkpoint::restore(&path, &mut exec.lock().expect("simulation lock").sim)
        });
        *self.last.lock().expect("stats lock") = None;
        r.map_err(|e| job_error(py, e.into()))
    }
}

fn field_names(e: &Executor) -> Vec<String> {
    let mut names = vec!["density".to_string()];
    for s in CHANNELS.iter().filter(|s| s.channel != Channel::Smoke) {
        if e.channel_for(s.channel, true).is_some() {
            names.push(s.merged_name.to_string());
        }
    }
    for s in CHANNELS {
        if e.channel_for(s.channel, false).is_some() {
            names.push(format!("grid.{}", s.name));
        }
    }
    names.extend(["velocity".to_string(), "solid".to_string()]);
    names
}

/// Runs a batch job as `gasfx run` does (outputs, stats.jsonl, checkpoints, resume),
/// calling `progress(frame, last, record)` after each frame (a record of JSON); a
/// progress that returns False stops the job after that frame. Returns the records.
#[pyfunction]
#[pyo3(signature = (graph, first, last, out, progress = None, resume = false, scale = 1.0, threads = None, checkpoints = true, render = true))]
#[allow(clippy::too_many_arguments)]
fn run(
    py: Python<'_>,
    graph: &NativeGraph,
    first: i64,
    last: i64,
    out: PathBuf,
    progress: Option<Py<PyAny>>,
    resume: bool,
    scale: f32,
    threads: Option<usize>,
    checkpoints: bool,
    render: bool,
) -> PyResult<Vec<String>> {
    if !(scale.is_finite() && scale > 0.0 && scale <= 8.0) {
        return Err(PyValueError::new_err(format!(
            "scale {scale}: give a factor in (0, 8]"
        )));
    }
    if first < 1 || last < first {
        return Err(PyValueError::new_err(format!(
            "frames ({first}, {last}): give 1 <= first <= last"
        )));
    }
    let schedule = gasfx::compile::compile(&graph.graph, &graph.file, scale)
        .map_err(|e| graph_error(py, &e))?;
    let pool = pool(threads)?;
    let job = Job {
        out_dir: out,
        frames: (first, last),
        render,
        checkpoints: checkpoints.then_some(gasfx::checkpoint::Retention {
            keep_last: 2,
            keep_every: 10,
        }),
        resume: if resume {
            Resume::Latest
        } else {
            Resume::Fresh
        },
        break_lock: false,
    };
    let mut records = Vec::new();
    let mut failed: Option<PyErr> = None;
    let result = py.detach(|| {
        pool.install(|| {
            let mut exec = Executor::new(schedule);
            runtime::run_job(&mut exec, &job, |p| {
                // None for a frame before the range: simulated, not written
                let record = p.record.map(|r| r.to_string());
                records.extend(record.clone());
                let Some(cb) = &progress else {
                    return std::ops::ControlFlow::Continue(());
                };
                Python::attach(|py| match cb.call1(py, (p.frame, p.last, record)) {
                    Ok(v) if v.bind(py).is(&*pyo3::types::PyBool::new(py, false)) => {
                        std::ops::ControlFlow::Break(())
                    }
                    Ok(_) => std::ops::ControlFlow::Continue(()),
                    Err(e) => {
                        failed = Some(e);
                        std::ops::ControlFlow::Break(())
                    }
                })
            })
        })
    });
    if let Some(e) = failed {
        return Err(e);
    }
    result.map_err(|e| job_error(py, e))?;
    Ok(records)
}

#[pymodule]
fn _gasfx(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<NativeGraph>()?;
    m.add_class::<NativeSimulation>()?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}

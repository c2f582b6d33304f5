//! `twin4d`: the lifelong twin's 4D map in Python (PyO3). Open a saved map (`.t4d`), predict
//! it at a time into NumPy arrays, read one cell's FreMEn model (its components, observations
//! and p(t)), learn FreMEn on a binary series, and read a run's claims (`summary.json`). Every
//! figure is the Rust library's own (`twin::map`), so Python and `twin` agree bit for bit.

use numpy::ndarray::{Array2, Array3};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3};
use pyo3::exceptions::{PyIOError, PyValueError};
use pyo3::prelude::*;
use twin::kernel::SimTime;
use twin::map::fremen::{parse_periods, Fremen, Period};

/// A time: the office's clock (`"fri 15:00"`, `"d9 08:00"`) or milliseconds of sim time.
#[derive(FromPyObject)]
enum Time {
    Ms(i64),
    Text(String),
}

impl Time {
    fn sim(&self) -> PyResult<SimTime> {
        match self {
            Time::Ms(ms) => Ok(SimTime(*ms)),
            Time::Text(t) => t.parse::<SimTime>().map_err(|e| PyValueError::new_err(e.to_string())),
        }
    }
}

/// A series: times (ms) and p(t).
type Series<'py> = (Bound<'py, PyArray1<i64>>, Bound<'py, PyArray1<f64>>);
/// Occupied cells: indices, centres, p, periodic.
type Occupied<'py> =
    (Bound<'py, PyArray2<u32>>, Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<bool>>);

fn hours(p: Period) -> f64 {
    p.seconds() / 3600.0
}

/// One periodic component of a model: its period (hours), one-sided amplitude and phase.
#[pyclass(frozen, get_all, module = "twin4d")]
#[derive(Clone)]
struct Component {
    period_hours: f64,
    amplitude: f64,
    phase: f64,
}

#[pymethods]
impl Component {
    fn __repr__(&self) -> String {
        format!(
            "Component(period_hours={:.3}, amplitude={:.4}, phase={:.3})",
            self.period_hours, self.amplitude, self.phase
        )
    }
}

/// A candidate period of a cell: its power |γ|², the power expected by chance, their ratio and
/// whether the model kept it.
#[pyclass(frozen, get_all, module = "twin4d")]
#[derive(Clone)]
struct Candidate {
    period_hours: f64,
    power: f64,
    chance: f64,
    ratio: f64,
    kept: bool,
}

/// A FreMEn model: the mean α0 and its components; `predict(times_ms)` gives p(t), clamped as
/// the map clamps it.
#[pyclass(frozen, module = "twin4d")]
struct Model {
    model: twin::map::fremen::Model,
}

fn times_of(times: Vec<i64>) -> Vec<SimTime> {
    times.into_iter().map(SimTime).collect()
}

#[pymethods]
impl Model {
    #[getter]
    fn alpha0(&self) -> f64 {
        self.model.alpha0
    }

    #[getter]
    fn components(&self) -> Vec<Component> {
        self.model
            .components
            .iter()
            .map(|c| Component { period_hours: hours(c.period), amplitude: c.amplitude, phase: c.phase })
            .collect()
    }

    /// p(t) at each time (milliseconds of sim time).
    fn predict<'py>(&self, py: Python<'py>, times_ms: Vec<i64>) -> Bound<'py, PyArray1<f64>> {
        times_of(times_ms).into_iter().map(|t| self.model.predict(t)).collect::<Vec<_>>().into_pyarray(py)
    }

    fn __repr__(&self) -> String {
        format!("Model(alpha0={:.4}, components={})", self.model.alpha0, self.model.components.len())
    }
}

/// One cell of a map: where it is, what it observed, its model and why.
#[pyclass(frozen, module = "twin4d")]
struct Cell {
    report: twin::map::CellReport,
}

#[pymethods]
impl Cell {
    #[getter]
    fn index(&self) -> (u32, u32, u32) {
        let c = self.report.cell;
        (c[0], c[1], c[2])
    }

    #[getter]
    fn center(&self) -> (f64, f64, f64) {
        let c = self.report.center;
        (c[0], c[1], c[2])
    }

    #[getter]
    fn observations(&self) -> u32 {
        self.report.observations
    }

    #[getter]
    fn occupied_observations(&self) -> u32 {
        self.report.occupied
    }

    /// The state it was last seen in: `"free"` or `"occupied"`.
    #[getter]
    fn last_state(&self) -> &'static str {
        match self.report.last_state {
            twin::map::CellState::Occupied => "occupied",
            twin::map::CellState::Free => "free",
            twin::map::CellState::Unknown => "unknown",
        }
    }

    #[getter]
    fn model(&self) -> Model {
        Model { model: self.report.model.clone() }
    }

    #[getter]
    fn components(&self) -> Vec<Component> {
        self.model().components()
    }

    /// Every candidate period (empty for a cell whose observations are all alike).
    #[getter]
    fn candidates(&self) -> Vec<Candidate> {
        self.report
            .candidates
            .iter()
            .map(|k| Candidate {
                period_hours: hours(k.period),
                power: k.power,
                chance: k.chance,
                ratio: k.ratio(),
                kept: k.kept,
            })
            .collect()
    }

    /// p(t) from `start` for `hours` hours every `step_minutes`: (times in ms, p).
    #[pyo3(signature = (start, hours = 24, step_minutes = 60))]
    fn series<'py>(&self, py: Python<'py>, start: Time, hours: i64, step_minutes: i64) -> PyResult<Series<'py>> {
        let from = start.sim()?;
        if hours <= 0 || step_minutes <= 0 {
            return Err(PyValueError::new_err("hours and step_minutes must be positive"));
        }
        let to = SimTime(from.ms() + hours * twin::kernel::HOUR_MS);
        let s = self.report.series(from, to, step_minutes * twin::kernel::MINUTE_MS);
        let (t, p): (Vec<i64>, Vec<f64>) = s.into_iter().map(|(t, p)| (t.ms(), p)).unzip();
        Ok((t.into_pyarray(py), p.into_pyarray(py)))
    }

    fn __repr__(&self) -> String {
        let c = self.report.cell;
        format!(
            "Cell(index=({}, {}, {}), observations={}, occupied={}, components={})",
            c[0],
            c[1],
            c[2],
            self.report.observations,
            self.report.occupied,
            self.report.model.components.len()
        )
    }
}

/// A saved 4D map (`.t4d`).
#[pyclass(frozen, module = "twin4d")]
struct Map {
    map: twin::map::Map4D,
    path: String,
}

#[pymethods]
impl Map {
    /// Opens a saved map; a damaged or foreign file is a `ValueError` naming it.
    #[staticmethod]
    fn open(path: std::path::PathBuf) -> PyResult<Map> {
        match twin::map::store::load(&path) {
            Ok(map) => Ok(Map { map, path: path.display().to_string() }),
            Err(e @ twin::map::MapError::Io { .. }) => Err(PyIOError::new_err(e.to_string())),
            Err(e) => Err(PyValueError::new_err(e.to_string())),
        }
    }

    /// The grid's corner (metres), cell size (metres) and cells per axis (x, y, z).
    #[getter]
    fn origin(&self) -> (f64, f64, f64) {
        let o = self.map.geometry().origin;
        (o[0], o[1], o[2])
    }

    #[getter]
    fn resolution(&self) -> f64 {
        self.map.geometry().resolution
    }

    #[getter]
    fn shape(&self) -> (u32, u32, u32) {
        let d = self.map.geometry().dims;
        (d[0], d[1], d[2])
    }

    /// The candidate periods, in hours.
    #[getter]
    fn periods_hours(&self) -> Vec<f64> {
        self.map.periods().iter().map(|&p| hours(p)).collect()
    }

    #[getter]
    fn observed_cells(&self) -> usize {
        self.map.observed_cells()
    }

    /// The map's digest (as `twin` prints it).
    #[getter]
    fn digest(&self) -> String {
        format!("{:016x}", self.map.digest())
    }

    /// p(occupied) of every cell at `t`, an array indexed `[x, y, z]` (0.5 where never observed).
    fn predict<'py>(&self, py: Python<'py>, t: Time) -> PyResult<Bound<'py, PyArray3<f32>>> {
        let g = *self.map.geometry();
        let mut p = vec![0.0f32; g.len()];
        self.map.predict(t.sim()?, &mut p).map_err(|e| PyValueError::new_err(e.to_string()))?;
        let [nx, ny, nz] = g.dims.map(|d| d as usize);
        let a = Array3::from_shape_vec((nz, ny, nx), p).map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(a.reversed_axes().into_pyarray(py))
    }

    /// The cells predicted occupied at `t` (p > 0.5): their indices (N × 3), centres in metres
    /// (N × 3), p (N) and whether each is periodic (N), ordered by index.
    fn occupied<'py>(&self, py: Python<'py>, t: Time) -> PyResult<Occupied<'py>> {
        let g = *self.map.geometry();
        let cells = self.map.cells_at(t.sim()?).map_err(|e| PyValueError::new_err(e.to_string()))?;
        let occ: Vec<&twin::map::CellAt> = cells.iter().filter(|c| c.p > 0.5).collect();
        let n = occ.len();
        let idx: Vec<u32> = occ.iter().flat_map(|c| c.cell).collect();
        let ctr: Vec<f64> = occ.iter().flat_map(|c| g.center(c.cell)).collect();
        let shape = |e: numpy::ndarray::ShapeError| PyValueError::new_err(e.to_string());
        Ok((
            Array2::from_shape_vec((n, 3), idx).map_err(shape)?.into_pyarray(py),
            Array2::from_shape_vec((n, 3), ctr).map_err(shape)?.into_pyarray(py),
            occ.iter().map(|c| c.p).collect::<Vec<_>>().into_pyarray(py),
            occ.iter().map(|c| c.periodic).collect::<Vec<_>>().into_pyarray(py),
        ))
    }

    /// The cell of indices (x, y, z): `None` if never observed; an `IndexError` outside the grid.
    fn cell(&self, x: u32, y: u32, z: u32) -> PyResult<Option<Cell>> {
        let d = self.map.geometry().dims;
        if x >= d[0] || y >= d[1] || z >= d[2] {
            return Err(pyo3::exceptions::PyIndexError::new_err(format!(
                "{}: cell ({x}, {y}, {z}) is outside the grid of {:?} cells",
                self.path, d
            )));
        }
        Ok(self.map.inspect([x, y, z]).map(|report| Cell { report }))
    }

    /// The cell holding the point (x, y, z) in metres (as [`Map::cell`]).
    fn cell_at(&self, x: f64, y: f64, z: f64) -> PyResult<Option<Cell>> {
        match self.map.geometry().cell_of([x, y, z]) {
            Some(c) => self.cell(c[0], c[1], c[2]),
            None => Err(pyo3::exceptions::PyIndexError::new_err(format!(
                "{}: the point ({x}, {y}, {z}) is outside the grid",
                self.path
            ))),
        }
    }

    fn __repr__(&self) -> String {
        let d = self.map.geometry().dims;
        format!(
            "Map('{}', shape=({}, {}, {}), resolution={}, observed_cells={})",
            self.path,
            d[0],
            d[1],
            d[2],
            self.map.geometry().resolution,
            self.map.observed_cells()
        )
    }
}

/// FreMEn on a binary series: states (0/1) at times in milliseconds, candidate periods
/// (`"day"`, `"week"`, `"day+week"` or a list such as `"1d, 1d/2, 8h"`), the `order`
/// strongest components kept (the paper's plain model).
#[pyfunction]
#[pyo3(signature = (times_ms, states, periods = "day", order = 2))]
fn fremen(times_ms: Vec<i64>, states: Vec<f64>, periods: &str, order: usize) -> PyResult<Model> {
    if times_ms.len() != states.len() {
        return Err(PyValueError::new_err(format!("{} times for {} states", times_ms.len(), states.len())));
    }
    if let Some(s) = states.iter().find(|s| !(0.0..=1.0).contains(*s)) {
        return Err(PyValueError::new_err(format!("a state of {s}: states are 0 or 1")));
    }
    let periods = parse_periods(periods).map_err(|e| PyValueError::new_err(e.to_string()))?;
    let mut f = Fremen::new(periods).map_err(|e| PyValueError::new_err(e.to_string()))?;
    let obs: Vec<(SimTime, f64)> = times_ms.into_iter().map(SimTime).zip(states).collect();
    f.add_batch(&obs);
    let model = f.model(order).map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(Model { model })
}

/// The office clock (`"fri 15:00"`) in milliseconds of sim time.
#[pyfunction]
fn parse_time(text: String) -> PyResult<i64> {
    Ok(Time::Text(text).sim()?.ms())
}

/// One claim of a run's `summary.json`: the paper's statement, ours, and the verdict.
#[pyclass(frozen, get_all, module = "twin4d")]
struct Claim {
    id: String,
    paper: String,
    quantity: String,
    mean: Option<f64>,
    ci95: (Option<f64>, Option<f64>),
    p_value: Option<f64>,
    test: String,
    verdict: String,
    reason: String,
    seeds: u64,
}

#[pymethods]
impl Claim {
    fn __repr__(&self) -> String {
        format!("Claim(id='{}', verdict='{}', mean={:?}, seeds={})", self.id, self.verdict, self.mean, self.seeds)
    }
}

/// The claims of a run's (or a campaign's) `summary.json`.
#[pyfunction]
fn claims(path: std::path::PathBuf) -> PyResult<Vec<Claim>> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(&path).map_err(|e| PyIOError::new_err(format!("{file}: {e}")))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| PyValueError::new_err(format!("{file}: not JSON: {e}")))?;
    let Some(list) = v.get("claims").and_then(|c| c.as_array()) else {
        return Err(PyValueError::new_err(format!("{file}: no `claims` list: not a twin summary")));
    };
    let s = |c: &serde_json::Value, k: &str| c.get(k).and_then(|v| v.as_str()).unwrap_or("").to_string();
    let f = |c: Option<&serde_json::Value>| c.and_then(serde_json::Value::as_f64);
    Ok(list
        .iter()
        .map(|c| {
            let ours = c.get("ours");
            let ci = ours.and_then(|o| o.get("ci95")).and_then(|v| v.as_array());
            Claim {
                id: s(c, "id"),
                paper: s(c, "paper"),
                quantity: s(c, "quantity"),
                mean: f(ours.and_then(|o| o.get("mean"))),
                ci95: (f(ci.and_then(|a| a.first())), f(ci.and_then(|a| a.get(1)))),
                p_value: f(c.get("p_value")),
                test: s(c, "test"),
                verdict: s(c, "verdict"),
                reason: s(c, "reason"),
                seeds: c.get("seeds").and_then(serde_json::Value::as_u64).unwrap_or(0),
            }
        })
        .collect())
}

#[pymodule]
fn twin4d(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Map>()?;
    m.add_class::<Cell>()?;
    m.add_class::<Model>()?;
    m.add_class::<Component>()?;
    m.add_class::<Candidate>()?;
    m.add_class::<Claim>()?;
    m.add_function(wrap_pyfunction!(fremen, m)?)?;
    m.add_function(wrap_pyfunction!(parse_time, m)?)?;
    m.add_function(wrap_pyfunction!(claims, m)?)?;
    Ok(())
}

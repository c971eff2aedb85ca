//! What a run records when asked: the time series and the packet log.

use crate::link::{Fate, Packet, PortValues};
use crate::ph::PortHamiltonian;
use serde::{Deserialize, Serialize};

/// Time series of a run: one row per recorded instant.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Trace {
    /// Column names of `rows`, e.g. t, q, p, x2, u1, u2, H1.
    pub columns: Vec<String>,
    /// One row per recorded instant, values in the order of `columns`.
    pub rows: Vec<Vec<f64>>,
}

impl Trace {
    /// The time series of column `name`, if the trace has it.
    pub fn column(&self, name: &str) -> Option<Vec<f64>> {
        let i = self.columns.iter().position(|c| c == name)?;
        Some(self.rows.iter().map(|r| r[i]).collect())
    }

    /// CSV text with a header line; floats in shortest round-trip form (a value read
    /// back is the identical f64).
    pub fn to_csv(&self) -> String {
        let mut out = self.columns.join(",");
        out.push('\n');
        let mut buf = ryu::Buffer::new();
        for r in &self.rows {
            for (i, v) in r.iter().enumerate() {
                if i > 0 {
                    out.push(',');
                }
                out.push_str(buf.format(*v));
            }
            out.push('\n');
        }
        out
    }
}

/// One transmitted packet and what became of it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PacketRecord {
    /// Index of the transmission (0 for the first packet).
    pub seq: u64,
    /// Index ℓ of the sampling instant ℓh.
    pub sample_index: u64,
    /// Time of the sampling instant the packet carries (s).
    pub t_sample: f64,
    /// Requested delay τ.
    pub delay: f64,
    /// t_sample + τ.
    pub t_arrival: f64,
    /// When the controller applied it (the next grid time for `grid`), or None if dropped.
    pub t_applied: Option<f64>,
    /// The sampled y1 (inline up to four ports: a record per packet allocates nothing).
    pub y: PortValues,
    /// Lost in the channel.
    pub lost: bool,
}

/// Where a simulation puts its per-tick rows as it goes: a run of any length streams
/// them out instead of keeping them.
pub trait RowSink {
    /// Whether the row of tick `tick` is wanted (rows that are not are never built).
    fn wants(&self, _tick: u64) -> bool {
        true
    }
    /// Takes the row of tick `tick`; [`std::ops::ControlFlow::Break`] cancels the run.
    fn row(&mut self, tick: u64, row: &[f64]) -> std::ops::ControlFlow<()>;
}

/// Keeps every row (what `--out` of a short run and the tests use).
impl RowSink for Trace {
    fn row(&mut self, _tick: u64, row: &[f64]) -> std::ops::ControlFlow<()> {
        self.rows.push(row.to_vec());
        std::ops::ControlFlow::Continue(())
    }
}

/// Wants no rows.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoRows;

impl RowSink for NoRows {
    fn wants(&self, _tick: u64) -> bool {
        false
    }
    fn row(&mut self, _tick: u64, _row: &[f64]) -> std::ops::ControlFlow<()> {
        std::ops::ControlFlow::Continue(())
    }
}

impl PacketRecord {
    /// A packet released from the delay line at `t` (applied then, or dropped).
    pub fn released(p: &Packet, fate: Fate, t: f64) -> Self {
        Self {
            t_applied: (fate == Fate::Applied).then_some(t),
            ..Self::in_flight(p)
        }
    }

    /// A packet never released: still in flight at the end of the run, or lost.
    pub fn in_flight(p: &Packet) -> Self {
        Self::from(p.clone())
    }
}

impl From<Packet> for PacketRecord {
    /// [`PacketRecord::in_flight`] of a packet the caller no longer needs.
    fn from(p: Packet) -> Self {
        Self {
            seq: p.seq,
            sample_index: p.sample_index,
            t_sample: p.t_sample,
            delay: p.delay,
            t_arrival: p.t_arrival,
            t_applied: None,
            y: p.y,
            lost: p.lost,
        }
    }
}

/// One column of a trace: its name in files, a title for figures and its unit.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Column {
    /// The CSV header name.
    pub name: String,
    /// A title for figures ("Pendulum position q").
    pub title: String,
    /// The unit ("rad"), empty when the model does not say.
    pub unit: String,
}

impl Column {
    fn new(name: String, title: String, unit: &str) -> Self {
        Self {
            name,
            title,
            unit: unit.to_string(),
        }
    }

    /// The axis label of a figure: `name [unit]`, or the name alone.
    pub fn axis_label(&self) -> String {
        if self.unit.is_empty() {
            self.name.clone()
        } else {
            format!("{} [{}]", self.name, self.unit)
        }
    }
}

/// What a plotted signal is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SignalKind {
    /// A state of the plant.
    PlantState,
    /// The controller's input u2 = ŷ1: held between arrivals (drawn as steps).
    HeldInput,
    /// A state of the controller.
    ControllerState,
    /// The plant's energy H1.
    Energy,
}

/// A signal of a figure: its column, its index in a merged row, and what it is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plotted<'a> {
    /// The column.
    pub column: &'a Column,
    /// Its index in a merged row.
    pub index: usize,
    /// What it is.
    pub kind: SignalKind,
}

/// The one trace layout of a loop, shared by the simulator, the plant and controller
/// processes (their CSV files), collection, reports and sweeps. State names and units
/// come from the models ([`PortHamiltonian::state_labels`]); a model without names gets
/// `x1_i` (plant) or `x2`/`x2_i` (controller).
#[derive(Debug, Clone, PartialEq)]
pub struct TraceLayout {
    plant_states: Vec<Column>,
    controller_states: Vec<Column>,
    u1: Vec<Column>,
    u2: Vec<Column>,
    h1: Column,
}

fn state_columns(model: &dyn PortHamiltonian, prefix: &str, index_single: bool) -> Vec<Column> {
    if let Some(labels) = model.state_labels() {
        return labels
            .into_iter()
            .map(|l| Column::new(l.name, l.title, &l.unit))
            .collect();
    }
    let n = model.state_dim();
    let who = if prefix == "x1" {
        "Plant"
    } else {
        "Controller"
    };
    if n == 1 && !index_single {
        return vec![Column::new(
            prefix.into(),
            format!("{who} state {prefix}"),
            "",
        )];
    }
    (0..n)
        .map(|i| {
            let name = format!("{prefix}_{i}");
            Column::new(name.clone(), format!("{who} state {name}"), "")
        })
        .collect()
}

fn port_columns(name: &str, title: &str, m: usize, unit: &str) -> Vec<Column> {
    if m == 1 {
        return vec![Column::new(name.into(), format!("{title} {name}"), unit)];
    }
    (0..m)
        .map(|i| {
            let n = format!("{name}_{i}");
            Column::new(n.clone(), format!("{title} {n}"), unit)
        })
        .collect()
}

impl TraceLayout {
    /// The layout of the loop of `plant` and `controller`.
    pub fn new(plant: &dyn PortHamiltonian, controller: &dyn PortHamiltonian) -> Self {
        let m = plant.port_dim();
        // u2 = ŷ1 carries the plant's output, u1 = −y2 the controller's.
        Self {
            plant_states: state_columns(plant, "x1", true),
            controller_states: state_columns(controller, "x2", false),
            u1: port_columns("u1", "Plant input", m, controller.output_unit()),
            u2: port_columns("u2", "Controller input", m, plant.output_unit()),
            h1: Column::new("H1".into(), "Plant energy H1".into(), plant.energy_unit()),
        }
    }

    /// The names of the plant's states (their trace columns).
    pub fn plant_state_names(plant: &dyn PortHamiltonian) -> Vec<String> {
        Self::names(&state_columns(plant, "x1", true)).collect()
    }

    /// `plant.csv`'s columns for `plant`, without knowing the controller (the plant
    /// process builds only its own model): the same as [`TraceLayout::plant_columns`].
    pub fn plant_file_columns(plant: &dyn PortHamiltonian) -> Vec<String> {
        let m = plant.port_dim();
        ["tick".to_string(), "t".to_string()]
            .into_iter()
            .chain(Self::names(&state_columns(plant, "x1", true)))
            .chain(Self::names(&port_columns("u1", "", m, "")))
            .chain(std::iter::once("H1".to_string()))
            .collect()
    }

    /// `controller.csv`'s columns for `controller`: the same as
    /// [`TraceLayout::controller_columns`].
    pub fn controller_file_columns(controller: &dyn PortHamiltonian) -> Vec<String> {
        let m = controller.port_dim();
        ["tick".to_string(), "t".to_string()]
            .into_iter()
            .chain(Self::names(&state_columns(controller, "x2", false)))
            .chain(Self::names(&port_columns("u2", "", m, "")))
            .collect()
    }

    fn names(cols: &[Column]) -> impl Iterator<Item = String> + '_ {
        cols.iter().map(|c| c.name.clone())
    }

    /// The simulator's and the collected trace's columns: t, x1…, x2…, u1…, u2…, H1.
    pub fn merged(&self) -> Vec<String> {
        std::iter::once("t".to_string())
            .chain(Self::names(&self.plant_states))
            .chain(Self::names(&self.controller_states))
            .chain(Self::names(&self.u1))
            .chain(Self::names(&self.u2))
            .chain(std::iter::once(self.h1.name.clone()))
            .collect()
    }

    /// `plant.csv`: tick, t, x1…, u1…, H1.
    pub fn plant_columns(&self) -> Vec<String> {
        ["tick".to_string(), "t".to_string()]
            .into_iter()
            .chain(Self::names(&self.plant_states))
            .chain(Self::names(&self.u1))
            .chain(std::iter::once(self.h1.name.clone()))
            .collect()
    }

    /// `controller.csv`: tick, t, x2…, u2….
    pub fn controller_columns(&self) -> Vec<String> {
        ["tick".to_string(), "t".to_string()]
            .into_iter()
            .chain(Self::names(&self.controller_states))
            .chain(Self::names(&self.u2))
            .collect()
    }

    /// Number of plant states.
    pub fn n1(&self) -> usize {
        self.plant_states.len()
    }

    /// Number of controller states.
    pub fn n2(&self) -> usize {
        self.controller_states.len()
    }

    /// Port dimension m.
    pub fn m(&self) -> usize {
        self.u1.len()
    }

    /// The signals a figure of a run shows, each with its index in a merged row, in
    /// order: plant states, the held controller input u2 = ŷ1, controller states, H1.
    /// (u1 = −y2 is left out: it is the controller's output with its sign changed.)
    pub fn plotted(&self) -> Vec<Plotted<'_>> {
        let index = |c: &Column| {
            self.merged()
                .iter()
                .position(|n| *n == c.name)
                .expect("a column of this layout")
        };
        fn of(cols: &[Column], kind: SignalKind) -> impl Iterator<Item = (&Column, SignalKind)> {
            cols.iter().map(move |c| (c, kind))
        }
        of(&self.plant_states, SignalKind::PlantState)
            .chain(of(&self.u2, SignalKind::HeldInput))
            .chain(of(&self.controller_states, SignalKind::ControllerState))
            .chain(std::iter::once((&self.h1, SignalKind::Energy)))
            .map(|(column, kind)| Plotted {
                column,
                index: index(column),
                kind,
            })
            .collect()
    }

    /// Indices of the state columns (x1…, x2…) in a merged row.
    pub fn merged_state_range(&self) -> std::ops::Range<usize> {
        1..1 + self.n1() + self.n2()
    }

    /// Fills `row` with the merged row of one tick from its `plant.csv` and
    /// `controller.csv` rows (both starting with tick, t).
    pub fn merge_file_rows(&self, row: &mut Vec<f64>, plant: &[f64], controller: &[f64]) {
        let (n1, n2, m) = (self.n1(), self.n2(), self.m());
        let x1 = &plant[2..2 + n1];
        let u1 = &plant[2 + n1..2 + n1 + m];
        let x2 = &controller[2..2 + n2];
        let u2 = &controller[2 + n2..2 + n2 + m];
        self.merged_row(row, plant[1], x1, x2, u1, u2, plant[2 + n1 + m]);
    }

    /// Fills `row` with one merged row.
    #[allow(clippy::too_many_arguments)]
    pub fn merged_row(
        &self,
        row: &mut Vec<f64>,
        t: f64,
        x1: &[f64],
        x2: &[f64],
        u1: &[f64],
        u2: &[f64],
        h1: f64,
    ) {
        row.clear();
        row.push(t);
        push_all(row, x1);
        push_all(row, x2);
        push_all(row, u1);
        push_all(row, u2);
        row.push(h1);
    }
}

/// `row.extend_from_slice(values)` without a `memcpy` call for the one or two values a
/// part of a row usually has: the calls were the launcher's largest item while it merged
/// a lock-step run's rows (one row per tick, five parts each).
#[inline]
fn push_all(row: &mut Vec<f64>, values: &[f64]) {
    match *values {
        [a] => row.push(a),
        [a, b] => {
            row.push(a);
            row.push(b);
        }
        _ => row.extend_from_slice(values),
    }
}

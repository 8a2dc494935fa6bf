//! The checked, flattened diagram and the module that runs it under the lockstep.

use crate::blocks::{Kind, Linear};
use crate::config::{self, Def, Flat, RawInput, RawOutput};
use crate::error::FcsError;
use crate::expr::Scope;
use crate::linear::StateSpace;
use crate::sampled::Delay;
use lockstep::{Ctx, InputSpec, Inputs, Module, ModuleError, OutputSpec};
use msgs::{ControlInputs, FcsSignals, NamedControls, Payload, PayloadKind, PilotCommands};
use nalgebra::{Complex, DMatrix};
use std::cell::RefCell;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// A linear model of part of a diagram, see [`FcsModule::linear_model`].
#[derive(Debug, Clone, PartialEq)]
pub struct LinearModel {
    pub ss: StateSpace,
    /// For each state of `ss`, its index in the module's state vector.
    pub states: Vec<usize>,
}

/// One point of a Bode table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodePoint {
    pub freq_hz: f64,
    pub gain: Complex<f64>,
    pub mag_db: f64,
    /// Unwrapped phase, deg.
    pub phase_deg: f64,
}

/// One primitive block of the flattened diagram.
#[derive(Debug, Clone)]
pub struct Block {
    /// Its path through the subsystem instances, e.g. `roll/act_left/rate`.
    pub name: String,
    pub type_name: String,
    pub kind: Kind,
    /// Slots of its inputs.
    pub inputs: Vec<usize>,
    /// Offset of its continuous states in `x`, and of its discrete states in `z`.
    pub x_off: usize,
    pub z_off: usize,
    /// The sampled part (`[[sampled]]` index) the block belongs to. Its states then
    /// live in `z` at `z_off`: the discretized states (as many as `kind.n_states()`),
    /// the memory (`kind.n_discrete()`), the output shown between samples, and the
    /// output of the last sample waiting to be shown (one-sample delay).
    pub sampled: Option<usize>,
    file: PathBuf,
}

/// Where a module input's fields go.
#[derive(Debug, Clone)]
struct InPort {
    name: String,
    kind: PayloadKind,
    /// (field path, slot).
    fields: Vec<(String, usize)>,
    /// The same, parsed.
    paths: Vec<(Vec<crate::fields::Seg>, usize)>,
}

#[derive(Debug, Clone)]
enum OutFields {
    Control([usize; 4]),
    Pilot([usize; 4]),
    Signals {
        names: Vec<String>,
        slots: Vec<usize>,
    },
    /// An aircraft's named controls: `fields = { lef_rad = "lef.pos_rad" }`, the names
    /// in key order.
    Named {
        names: Vec<String>,
        slots: Vec<usize>,
    },
    /// Any other kind, built through its JSON form.
    Generic(Vec<(String, usize)>),
}

#[derive(Debug, Clone)]
struct OutPort {
    name: String,
    kind: PayloadKind,
    fields: OutFields,
    /// Blocks to evaluate for this port (in evaluation order) and input ports read.
    blocks: Vec<usize>,
    reads: Vec<usize>,
}

/// A flight-control diagram as a lockstep module.
///
/// Signals live in slots: slot `b` is the output of block `b`, slot
/// `blocks.len() + j` the module-input signal `j`.
#[derive(Debug, Clone)]
pub struct FcsModule {
    file: PathBuf,
    blocks: Vec<Block>,
    order: Vec<usize>,
    n_in: usize,
    in_ports: Vec<InPort>,
    out_ports: Vec<OutPort>,
    names: BTreeMap<String, usize>,
    units: Vec<Option<String>>,
    n_x: usize,
    n_zb: usize,
    /// Whether `z` ends with a copy of `x` at the start of the step (needed when
    /// discrete blocks sample signals that depend on continuous states).
    copy_x: bool,
    /// The sampled parts.
    groups: Vec<Group>,
    /// Per block: whether its output depends on its inputs at the same stage (a block
    /// of a part with a one-sample delay shows a held value: no).
    ft: Vec<bool>,
    /// Evaluation order of the blocks of the sampled parts at their samples.
    sample_order: Vec<usize>,
    /// Per block of a sampled part with continuous states: its zero-order-hold
    /// equivalent (Ad, Bd) at the part's period.
    disc: Vec<Option<(DMatrix<f64>, DMatrix<f64>)>>,
    /// Buffers reused from one evaluation to the next, and the signals of the last
    /// evaluations (see [`Memo`]).
    work: RefCell<Work>,
    /// Every input port, in order (what a whole evaluation reads).
    all_ports: Vec<usize>,
}

/// The buffers of one module's evaluations (a module is evaluated by one thread at a
/// time: modules are `Send`, not `Sync`), so that a step allocates nothing.
#[derive(Debug, Clone, Default)]
struct Work {
    sig: Vec<f64>,
    sig1: Vec<f64>,
    /// Input values read to compare them with a memo's.
    read: Vec<f64>,
    scratch: Vec<f64>,
    xk: Vec<f64>,
    fresh: Vec<f64>,
    found: Vec<bool>,
    /// One per RK4 stage (by `ctx.stage`): the step-boundary update at `t_k` finds the
    /// signals of stage 1 still there.
    memo: [Memo; 4],
}

/// The signals computed at one evaluation point: the context, the states (`x`, `z`)
/// and the input ports read so far, with the blocks evaluated so far. An output, the
/// next output and the derivatives of the same stage (and the step-boundary update at
/// its stage-1 point) each need a part of the diagram at the same point: each block is
/// evaluated once there, the later calls evaluate only the blocks the earlier ones did
/// not. A block's value depends only on the point and on the inputs the call that
/// evaluated it read (its feedthrough), so the signals are those of evaluating every
/// call afresh, bit for bit. Any difference of the point (bits of `x`, `z`, the time)
/// or of an input read before starts the memo afresh. Used only by diagrams without
/// sampled parts (whose stage-1 pass has its own path).
#[derive(Debug, Clone, Default)]
struct Memo {
    valid: bool,
    /// Step, stage and the bits of `t_s` and `dt_s`.
    key: [u64; 4],
    x: Vec<f64>,
    z: Vec<f64>,
    sig: Vec<f64>,
    /// Per block: evaluated at this point.
    done: Vec<bool>,
    /// Per input port: read into `sig`.
    read: Vec<bool>,
}

impl Memo {
    /// Empty, at a new point.
    fn reset(&mut self, key: [u64; 4], x: &[f64], z: &[f64], nb: usize, np: usize, n: usize) {
        self.key = key;
        self.x.clear();
        self.x.extend_from_slice(x);
        self.z.clear();
        self.z.extend_from_slice(z);
        self.sig.clear();
        self.sig.resize(n, 0.0);
        self.done.clear();
        self.done.resize(nb, false);
        self.read.clear();
        self.read.resize(np, false);
    }
}

fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(p, q)| p.to_bits() == q.to_bits())
}

/// A sampled part of the diagram (`[[sampled]]`).
#[derive(Debug, Clone)]
struct Group {
    period_s: f64,
    delay: Delay,
}

/// How one evaluation pass computes the blocks of the sampled parts that are live (at
/// a sample step with no computation delay).
#[derive(Clone, Copy)]
enum Pass<'a> {
    /// From this pass's own inputs: the pass is at stage 1, the sample instant.
    Sample,
    /// Taken from these signals, computed by a pass at stage 1 of the step.
    From(&'a [f64]),
}

fn resolve(flat: &Flat, mut id: usize, nb: usize) -> Result<usize, FcsError> {
    for _ in 0..=flat.signals.len() {
        match flat.signals[id].def {
            Def::Block(b) => return Ok(b),
            Def::Input(j) => return Ok(nb + j),
            Def::Alias(a) => id = a,
            Def::Pending => break,
        }
    }
    Err(FcsError::new(
        &flat.file,
        "",
        "",
        format!("signal '{}' has no source", flat.signals[id].name),
    ))
}

/// The sampled part of each flattened block (`[[sampled]]` index), checked: every
/// name in a part's `blocks` is a block or subsystem instance (by path), no block is
/// in two parts, and no part holds a block that samples at its own period.
fn sampled_parts(flat: &Flat) -> Result<Vec<Option<usize>>, FcsError> {
    let mut group_of: Vec<Option<usize>> = vec![None; flat.blocks.len()];
    for (g, s) in flat.sampled.iter().enumerate() {
        let Some(names) = &s.blocks else {
            group_of.iter_mut().for_each(|v| *v = Some(g));
            continue;
        };
        for (j, n) in names.iter().enumerate() {
            let prefix = format!("{n}/");
            let mut any = false;
            for (b, fb) in flat.blocks.iter().enumerate() {
                if fb.path == *n || fb.path.starts_with(&prefix) {
                    if let Some(h) = group_of[b].filter(|&h| h != g) {
                        return Err(FcsError::new(
                            &flat.file,
                            &fb.path,
                            format!("sampled[{g}].blocks[{j}]"),
                            format!("the block is already in sampled[{h}]"),
                        ));
                    }
                    group_of[b] = Some(g);
                    any = true;
                }
            }
            if !any {
                return Err(FcsError::new(
                    &flat.file,
                    "",
                    format!("sampled[{g}].blocks[{j}]"),
                    format!("no block or subsystem instance '{n}' in the diagram"),
                ));
            }
        }
    }
    for (b, fb) in flat.blocks.iter().enumerate() {
        if let (Some(g), Some(_)) = (group_of[b], fb.kind.sample_period()) {
            return Err(FcsError::new(
                &fb.file,
                &fb.path,
                format!("sampled[{g}]"),
                format!("a '{}' block samples at its own period and cannot be in a sampled part (whose continuous blocks are discretized at the part's period); keep it outside the part", fb.type_name),
            ));
        }
    }
    Ok(group_of)
}

/// Top-level property names of a message kind, from its JSON schema: its `properties`
/// and the exact names (`^name$`) of its `patternProperties`, where msgs describes the
/// fields that are arrays of arrays (the viewers' schema parsers refuse them).
fn kind_fields(kind: PayloadKind) -> Vec<String> {
    let Ok(v) = serde_json::from_str::<serde_json::Value>(&kind.json_schema()) else {
        return Vec::new();
    };
    let keys = |k: &str| -> Vec<String> {
        v.get(k)
            .and_then(|p| p.as_object())
            .map(|o| o.keys().cloned().collect())
            .unwrap_or_default()
    };
    let mut out = keys("properties");
    out.extend(
        keys("patternProperties")
            .into_iter()
            .map(|p| p.trim_start_matches('^').trim_end_matches('$').to_owned()),
    );
    out
}

fn parse_kind(file: &Path, field: &str, name: &str) -> Result<PayloadKind, FcsError> {
    PayloadKind::from_name(name).ok_or_else(|| {
        let all: Vec<_> = PayloadKind::ALL.iter().map(|k| k.name()).collect();
        FcsError::new(
            file,
            "",
            field,
            format!("unknown message kind '{name}' (kinds: {})", all.join(", ")),
        )
    })
}

impl FcsModule {
    /// Loads, flattens and checks the diagram in `path`; `set` overrides parameters of
    /// its `[params]` table.
    pub fn load(path: &Path, set: &Scope) -> Result<Self, FcsError> {
        let flat = config::load(path, set)?;
        Self::from_flat(flat)
    }

    fn from_flat(flat: Flat) -> Result<Self, FcsError> {
        let file = flat.file.clone();
        let nb = flat.blocks.len();
        let n_in = flat.input_signals.len();
        let group_of = sampled_parts(&flat)?;
        let mut blocks = Vec::with_capacity(nb);
        let (mut x_off, mut z_off) = (0, 0);
        for (b, fb) in flat.blocks.iter().enumerate() {
            let inputs = fb
                .inputs
                .iter()
                .map(|&id| resolve(&flat, id, nb))
                .collect::<Result<Vec<_>, _>>()?;
            blocks.push(Block {
                name: fb.path.clone(),
                type_name: fb.type_name.clone(),
                kind: fb.kind.clone(),
                inputs,
                x_off,
                z_off,
                sampled: group_of[b],
                file: fb.file.clone(),
            });
            if group_of[b].is_some() {
                z_off += fb.kind.n_states() + fb.kind.n_discrete() + 2;
            } else {
                x_off += fb.kind.n_states();
                z_off += fb.kind.n_discrete();
            }
        }
        let groups: Vec<Group> = flat
            .sampled
            .iter()
            .map(|s| Group {
                period_s: s.period_s,
                delay: s.delay,
            })
            .collect();
        let ft: Vec<bool> = blocks
            .iter()
            .map(|b| {
                b.kind.feedthrough()
                    && !b
                        .sampled
                        .is_some_and(|g| groups[g].delay == Delay::OneSample)
            })
            .collect();
        let disc = blocks
            .iter()
            .map(|b| match (&b.kind, b.sampled) {
                (Kind::Lti { ss, .. }, Some(g)) => {
                    Some(crate::sampled::zoh(ss, groups[g].period_s))
                }
                _ => None,
            })
            .collect();
        let mut names = BTreeMap::new();
        for (name, &id) in &flat.top {
            names.insert(name.clone(), resolve(&flat, id, nb)?);
        }
        for (id, s) in flat.signals.iter().enumerate() {
            if s.def != Def::Pending {
                names
                    .entry(s.name.clone())
                    .or_insert(resolve(&flat, id, nb)?);
            }
        }
        let order = topo_order(&blocks, nb, &|b, _| ft[b])?;
        // At a sample, a part's blocks are evaluated in the order of their own
        // feedthrough within the part; signals from outside it are given.
        let sample_order: Vec<usize> = topo_order(&blocks, nb, &|b, s| {
            blocks[b].sampled.is_some()
                && blocks[b].kind.feedthrough()
                && blocks[s].sampled == blocks[b].sampled
        })?
        .into_iter()
        .filter(|&b| blocks[b].sampled.is_some())
        .collect();

        // Units: stated ones, then carried through unit-preserving blocks.
        let mut units: Vec<Option<String>> = flat.blocks.iter().map(|b| b.unit.clone()).collect();
        units.extend(flat.input_signals.iter().map(|(_, u)| u.clone()));
        for _ in 0..=nb {
            let mut changed = false;
            for (b, fb) in flat.blocks.iter().enumerate() {
                if units[b].is_none() && fb.kind.preserves_unit() {
                    if let Some(&s) = blocks[b].inputs.first() {
                        if let Some(u) = units[s].clone() {
                            units[b] = Some(u);
                            changed = true;
                        }
                    }
                }
            }
            if !changed {
                break;
            }
        }
        let slot_name = |s: usize| -> String {
            if s < nb {
                blocks[s].name.clone()
            } else {
                flat.input_signals[s - nb].0.clone()
            }
        };
        for c in &flat.unit_checks {
            let s = resolve(&flat, c.signal, nb)?;
            if let Some(got) = &units[s] {
                if got != &c.unit {
                    return Err(FcsError::new(
                        &c.file,
                        &c.block,
                        &c.field,
                        format!(
                            "the subsystem input is in '{}' but '{}' wired to it is in '{got}'",
                            c.unit,
                            slot_name(s)
                        ),
                    ));
                }
            }
        }

        for (b, fb) in flat.blocks.iter().enumerate() {
            let err = |field: String, msg: String| FcsError::new(&fb.file, &fb.path, field, msg);
            if fb.kind.preserves_unit() {
                if let (Some(stated), Some(&s)) = (&fb.unit, blocks[b].inputs.first()) {
                    if let Some(got) = &units[s] {
                        if got != stated {
                            return Err(err("unit".into(), format!("the block states unit '{stated}' but its input '{}' is in '{got}'", slot_name(s))));
                        }
                    }
                }
            }
            let same = fb.kind.same_unit_inputs();
            let mut first: Option<(usize, &String)> = None;
            for (i, &s) in blocks[b].inputs.iter().enumerate() {
                if !same.contains(&i) {
                    continue;
                }
                if let Some(u) = &units[s] {
                    match first {
                        None => first = Some((i, u)),
                        Some((j, v)) if v != u => {
                            return Err(err(
                                format!("inputs[{i}]"),
                                format!(
                                    "input '{}' is in '{u}' but input {j} ('{}') is in '{v}'",
                                    slot_name(s),
                                    slot_name(blocks[b].inputs[j])
                                ),
                            ));
                        }
                        _ => {}
                    }
                }
            }
            if let Some(want) = &fb.by_unit {
                for &s in &blocks[b].inputs[1..] {
                    if let Some(got) = &units[s] {
                        if got != want {
                            return Err(err("by".into(), format!("scheduling signal '{}' is in '{got}', the variable needs '{want}'", slot_name(s))));
                        }
                    }
                }
            }
        }
        let mut in_ports = Vec::new();
        let mut slot_of_input = 0;
        for (i, inp) in flat.inputs.iter().enumerate() {
            in_ports.push(in_port(&file, i, inp, nb, &mut slot_of_input)?);
        }
        let n_x = x_off;
        let n_zb = z_off;
        let in_ports_len = in_ports.len();
        let has_discrete = blocks.iter().any(|b| b.kind.n_discrete() > 0);
        let mut m = Self {
            file: file.clone(),
            blocks,
            order,
            n_in,
            in_ports,
            out_ports: Vec::new(),
            names,
            units,
            n_x,
            n_zb,
            copy_x: (has_discrete || !groups.is_empty()) && n_x > 0,
            groups,
            ft,
            sample_order,
            disc,
            work: RefCell::new(Work::default()),
            all_ports: (0..in_ports_len).collect(),
        };
        let mut seen = BTreeSet::new();
        for (i, o) in flat.outputs.iter().enumerate() {
            if !seen.insert(o.port.clone()) {
                return Err(FcsError::new(
                    &file,
                    "",
                    format!("output[{i}].port"),
                    format!("output port '{}' is declared twice", o.port),
                ));
            }
            let p = m.out_port(i, o)?;
            m.out_ports.push(p);
        }
        Ok(m)
    }

    fn signal_slot(&self, field: &str, name: &str) -> Result<usize, FcsError> {
        self.names.get(name).copied().ok_or_else(|| {
            FcsError::new(
                &self.file,
                "",
                field,
                format!("no signal '{name}' in the diagram"),
            )
        })
    }

    fn out_port(&self, i: usize, o: &RawOutput) -> Result<OutPort, FcsError> {
        let kind = parse_kind(&self.file, &format!("output[{i}].kind"), &o.kind)?;
        let f = |k: &str| format!("output[{i}].fields.{k}");
        let fixed = |want: &[&str]| -> Result<Vec<usize>, FcsError> {
            for k in o.fields.keys() {
                if !want.contains(&k.as_str()) {
                    return Err(FcsError::new(
                        &self.file,
                        "",
                        f(k),
                        format!(
                            "{} has no field '{k}' (its fields: {})",
                            o.kind,
                            want.join(", ")
                        ),
                    ));
                }
            }
            want.iter()
                .map(|k| {
                    let s = o.fields.get(*k).ok_or_else(|| {
                        FcsError::new(
                            &self.file,
                            "",
                            f(k),
                            format!("field '{k}' of {} is not fed by any signal", o.kind),
                        )
                    })?;
                    let slot = self.signal_slot(&f(k), s)?;
                    if let (Some(want), Some(got)) = (config::unit_from_field(k), &self.units[slot])
                    {
                        if &want != got {
                            return Err(FcsError::new(
                                &self.file,
                                "",
                                f(k),
                                format!("signal '{s}' is in '{got}', the field needs '{want}'"),
                            ));
                        }
                    }
                    Ok(slot)
                })
                .collect()
        };
        if kind != PayloadKind::FcsSignals && !o.signals.is_empty() {
            return Err(FcsError::new(
                &self.file,
                "",
                format!("output[{i}].signals"),
                "only an FcsSignals output takes a signal list",
            ));
        }
        let (fields, slots): (OutFields, Vec<usize>) = match kind {
            PayloadKind::ControlInputs => {
                let s = fixed(&["elevator_rad", "aileron_rad", "rudder_rad", "throttle"])?;
                (OutFields::Control([s[0], s[1], s[2], s[3]]), s)
            }
            PayloadKind::PilotCommands => {
                let s = fixed(&["nz_cmd_g", "roll_rate_cmd_rad_s", "pedal_rad", "throttle"])?;
                (OutFields::Pilot([s[0], s[1], s[2], s[3]]), s)
            }
            PayloadKind::FcsSignals => {
                if !o.fields.is_empty() {
                    return Err(FcsError::new(
                        &self.file,
                        "",
                        format!("output[{i}].fields"),
                        "an FcsSignals output takes `signals = [...]`, not fields",
                    ));
                }
                let slots = o
                    .signals
                    .iter()
                    .enumerate()
                    .map(|(j, s)| self.signal_slot(&format!("output[{i}].signals[{j}]"), s))
                    .collect::<Result<Vec<_>, _>>()?;
                let names = o
                    .signals
                    .iter()
                    .zip(&slots)
                    .map(|(s, &sl)| match &self.units[sl] {
                        Some(u) => format!("{s} [{u}]"),
                        None => s.clone(),
                    })
                    .collect();
                (
                    OutFields::Signals {
                        names,
                        slots: slots.clone(),
                    },
                    slots,
                )
            }
            PayloadKind::NamedControls => {
                if o.fields.is_empty() {
                    return Err(FcsError::new(
                        &self.file,
                        "",
                        format!("output[{i}].fields"),
                        "a NamedControls output takes `fields = { CONTROL = \"signal\", ... }` (the aircraft's control names with their unit suffix, e.g. lef_rad)",
                    ));
                }
                let names: Vec<String> = o.fields.keys().cloned().collect();
                let slots = o
                    .fields
                    .iter()
                    .map(|(k, sname)| {
                        let slot = self.signal_slot(&f(k), sname)?;
                        if let (Some(want), Some(got)) =
                            (config::unit_from_field(k), &self.units[slot])
                        {
                            if &want != got {
                                return Err(FcsError::new(
                                    &self.file,
                                    "",
                                    f(k),
                                    format!(
                                        "signal '{sname}' is in '{got}', the control needs '{want}'"
                                    ),
                                ));
                            }
                        }
                        Ok(slot)
                    })
                    .collect::<Result<Vec<_>, _>>()?;
                (
                    OutFields::Named {
                        names,
                        slots: slots.clone(),
                    },
                    slots,
                )
            }
            _ => {
                let want = kind_fields(kind);
                let mut v = Vec::new();
                for (k, s) in &o.fields {
                    let top = k.split(['[', '.']).next().unwrap_or(k);
                    if !want.iter().any(|w| w == top) {
                        return Err(FcsError::new(
                            &self.file,
                            "",
                            f(k),
                            format!(
                                "{} has no field '{top}' (its fields: {})",
                                o.kind,
                                want.join(", ")
                            ),
                        ));
                    }
                    v.push((k.clone(), self.signal_slot(&f(k), s)?));
                }
                let zero = vec![0.0; self.blocks.len() + self.n_in];
                generic_payload(kind, &v, &zero)
                    .map_err(|m| FcsError::new(&self.file, "", format!("output[{i}].fields"), m))?;
                let slots = v.iter().map(|(_, s)| *s).collect();
                (OutFields::Generic(v), slots)
            }
        };
        let (blocks, reads) = self.needed(&slots);
        Ok(OutPort {
            name: o.port.clone(),
            kind,
            fields,
            blocks,
            reads,
        })
    }

    /// The blocks to evaluate (in order) and the input ports to read for `slots`.
    fn needed(&self, slots: &[usize]) -> (Vec<usize>, Vec<usize>) {
        let nb = self.blocks.len();
        let mut need = vec![false; nb];
        let mut in_need = vec![false; self.n_in];
        let mut stack: Vec<usize> = slots.to_vec();
        while let Some(s) = stack.pop() {
            if s >= nb {
                in_need[s - nb] = true;
                continue;
            }
            if need[s] {
                continue;
            }
            need[s] = true;
            if self.ft[s] {
                stack.extend(self.blocks[s].inputs.iter().copied());
            }
        }
        let blocks = self.order.iter().copied().filter(|&b| need[b]).collect();
        let reads = self
            .in_ports
            .iter()
            .enumerate()
            .filter(|(_, p)| p.fields.iter().any(|&(_, s)| in_need[s - nb]))
            .map(|(i, _)| i)
            .collect();
        (blocks, reads)
    }

    /// The flattened blocks, in definition order.
    pub fn blocks(&self) -> &[Block] {
        &self.blocks
    }

    /// The slot of a named signal (`block`, `instance.output`, `path/to/block`, or a
    /// module-input signal).
    pub fn slot(&self, name: &str) -> Option<usize> {
        self.names.get(name).copied()
    }

    /// Every named signal with its slot.
    pub fn signal_names(&self) -> &BTreeMap<String, usize> {
        &self.names
    }

    /// The unit of a slot, where stated or carried.
    pub fn unit(&self, slot: usize) -> Option<&str> {
        self.units.get(slot).and_then(|u| u.as_deref())
    }

    /// Reads the module inputs of ports `ports` into the signal slots.
    fn read_inputs(
        &self,
        ports: &[usize],
        u: &Inputs<'_>,
        sig: &mut [f64],
        found: &mut Vec<bool>,
    ) -> Result<(), ModuleError> {
        for &p in ports {
            let port = &self.in_ports[p];
            let payload = u.get(p)?;
            read_fields(port, payload, sig, found)?;
        }
        Ok(())
    }

    /// Runs `f` with the module's buffers (or fresh ones, should they be in use).
    fn with_work<R>(&self, f: impl FnOnce(&mut Work) -> R) -> R {
        match self.work.try_borrow_mut() {
            Ok(mut w) => f(&mut w),
            Err(_) => f(&mut Work::default()),
        }
    }

    /// [`FcsModule::signals`] into `w`: with no sampled part, through the memo of the
    /// stage (see [`Memo`]); the signals are then [`FcsModule::signals_of`] `w`.
    #[allow(clippy::too_many_arguments)]
    fn signals_in(
        &self,
        w: &mut Work,
        blocks: &[usize],
        reads: &[usize],
        ctx: &Ctx,
        x: &[f64],
        z: &[f64],
        u: &Inputs<'_>,
    ) -> Result<(), ModuleError> {
        let n = self.blocks.len() + self.n_in;
        if !self.groups.is_empty() {
            w.sig.clear();
            w.sig.resize(n, 0.0);
            return self.signals(
                blocks,
                reads,
                ctx,
                x,
                z,
                u,
                &mut w.sig,
                &mut w.sig1,
                &mut w.scratch,
                &mut w.found,
            );
        }
        let Work {
            memo,
            read,
            scratch,
            found,
            ..
        } = w;
        let m = &mut memo[usize::from(ctx.stage.clamp(1, 4) - 1)];
        let key = [
            ctx.step,
            u64::from(ctx.stage),
            ctx.t_s.to_bits(),
            ctx.dt_s.to_bits(),
        ];
        let (nb, np) = (self.blocks.len(), self.in_ports.len());
        if !(m.valid && m.key == key && same_bits(&m.x, x) && same_bits(&m.z, z)) {
            m.reset(key, x, z, nb, np, n);
        }
        // Valid again only once this call is through.
        m.valid = false;
        if read.len() != n {
            read.resize(n, 0.0);
        }
        for &p in reads {
            if !m.read[p] {
                continue;
            }
            let port = &self.in_ports[p];
            read_fields(port, u.get(p)?, read, found)?;
            if port
                .fields
                .iter()
                .any(|&(_, s)| read[s].to_bits() != m.sig[s].to_bits())
            {
                // Another input at the same point: everything afresh.
                m.reset(key, x, z, nb, np, n);
                break;
            }
        }
        for &p in reads {
            if !m.read[p] {
                read_fields(&self.in_ports[p], u.get(p)?, &mut m.sig, found)?;
                m.read[p] = true;
            }
        }
        // The signals and the flags as local slices: the gathers below need not reload
        // them from the memo after each write.
        let (sig, done) = (m.sig.as_mut_slice(), m.done.as_mut_slice());
        for &b in blocks {
            if done[b] {
                continue;
            }
            // As `eval` does for a block of no sampled part.
            let bl = &self.blocks[b];
            scratch.clear();
            scratch.extend(bl.inputs.iter().map(|&s| sig[s]));
            let nx = bl.kind.n_states();
            let nz = bl.kind.n_discrete();
            sig[b] = bl.kind.output(
                ctx,
                &x[bl.x_off..bl.x_off + nx],
                &z[bl.z_off..bl.z_off + nz],
                scratch,
            );
            done[b] = true;
        }
        m.valid = true;
        Ok(())
    }

    /// The signals [`FcsModule::signals_in`] computed at `ctx`.
    fn signals_of<'w>(&self, w: &'w Work, ctx: &Ctx) -> &'w [f64] {
        if self.groups.is_empty() {
            &w.memo[usize::from(ctx.stage.clamp(1, 4) - 1)].sig
        } else {
            &w.sig
        }
    }

    /// Output port `p` from the signals `sig`, into `out` (its vectors reused when it
    /// holds a value of the same kind).
    fn write_output(&self, p: &OutPort, sig: &[f64], out: &mut Payload) -> Result<(), ModuleError> {
        match &p.fields {
            OutFields::Control(s) => {
                *out = ControlInputs {
                    elevator_rad: sig[s[0]],
                    aileron_rad: sig[s[1]],
                    rudder_rad: sig[s[2]],
                    throttle: sig[s[3]],
                }
                .into()
            }
            OutFields::Pilot(s) => {
                *out = PilotCommands {
                    nz_cmd_g: sig[s[0]],
                    roll_rate_cmd_rad_s: sig[s[1]],
                    pedal_rad: sig[s[2]],
                    throttle: sig[s[3]],
                }
                .into()
            }
            OutFields::Signals { names, slots } => match out {
                Payload::FcsSignals(v) => {
                    if v.names != *names {
                        v.names.clone_from(names);
                    }
                    v.values.clear();
                    v.values.extend(slots.iter().map(|&s| sig[s]));
                }
                _ => {
                    *out = FcsSignals {
                        names: names.clone(),
                        values: slots.iter().map(|&s| sig[s]).collect(),
                    }
                    .into()
                }
            },
            OutFields::Named { names, slots } => match out {
                Payload::NamedControls(v) => {
                    if v.names != *names {
                        v.names.clone_from(names);
                    }
                    v.values.clear();
                    v.values.extend(slots.iter().map(|&s| sig[s]));
                }
                _ => {
                    *out = NamedControls {
                        names: names.clone(),
                        values: slots.iter().map(|&s| sig[s]).collect(),
                    }
                    .into()
                }
            },
            OutFields::Generic(f) => {
                *out = generic_payload(p.kind, f, sig).map_err(ModuleError::new)?
            }
        }
        Ok(())
    }

    #[allow(clippy::too_many_arguments)]
    fn eval(
        &self,
        blocks: &[usize],
        ctx: &Ctx,
        x: &[f64],
        z: &[f64],
        sig: &mut [f64],
        scratch: &mut Vec<f64>,
        pass: Pass<'_>,
    ) -> Result<(), ModuleError> {
        for &b in blocks {
            let bl = &self.blocks[b];
            if let Some(g) = bl.sampled {
                sig[b] = if !self.live(g, ctx)? {
                    z[bl.z_off + bl.kind.n_states() + bl.kind.n_discrete()]
                } else if let Pass::From(s1) = pass {
                    s1[b]
                } else {
                    scratch.clear();
                    scratch.extend(bl.inputs.iter().map(|&s| sig[s]));
                    self.sampled_value(b, ctx, z, scratch)
                };
                continue;
            }
            scratch.clear();
            scratch.extend(bl.inputs.iter().map(|&s| sig[s]));
            let nx = bl.kind.n_states();
            let nz = bl.kind.n_discrete();
            sig[b] = bl.kind.output(
                ctx,
                &x[bl.x_off..bl.x_off + nx],
                &z[bl.z_off..bl.z_off + nz],
                scratch,
            );
        }
        Ok(())
    }

    /// Whether sampled part `g` is live at `ctx`: its step is a sample step and its
    /// outputs have no computation delay, so they are computed from the sample at
    /// stage 1 of this step (else they are the values held in `z`).
    fn live(&self, g: usize, ctx: &Ctx) -> Result<bool, ModuleError> {
        let grp = &self.groups[g];
        Ok(grp.delay == Delay::None && self.group_hit(g, ctx)?)
    }

    /// Whether the step of `ctx` is a sample step of part `g` (`t0 + j T`).
    fn group_hit(&self, g: usize, ctx: &Ctx) -> Result<bool, ModuleError> {
        Ok(ctx.step % self.period_steps(g, ctx)? == 0)
    }

    /// The period of part `g` in steps.
    fn period_steps(&self, g: usize, ctx: &Ctx) -> Result<u64, ModuleError> {
        let t = self.groups[g].period_s;
        let n = (t / ctx.dt_s).round();
        if n < 1.0 || (n * ctx.dt_s - t).abs() > 1e-9 * t {
            return Err(ModuleError::new(format!(
                "{}: sampled[{g}].period_s = {t} s is not a whole multiple of the step dt = {} s",
                self.file.display(),
                ctx.dt_s
            )));
        }
        Ok(n as u64)
    }

    /// The output of block `b` of a sampled part at a sample, from its discretized
    /// states and memory in `z` and its inputs `u` at the sample instant.
    fn sampled_value(&self, b: usize, ctx: &Ctx, z: &[f64], u: &[f64]) -> f64 {
        let bl = &self.blocks[b];
        let (ns, nd) = (bl.kind.n_states(), bl.kind.n_discrete());
        let zb = &z[bl.z_off..bl.z_off + ns + nd];
        match &bl.kind {
            Kind::RateLimit {
                rising, falling, ..
            } => {
                // Moves at most rate * T from its output at the previous sample.
                let t = bl.sampled.map_or(ctx.dt_s, |g| self.groups[g].period_s);
                zb[0] + (u[0] - zb[0]).clamp(falling * t, rising * t)
            }
            k => k.output(ctx, &zb[..ns], &zb[ns..], u),
        }
    }

    /// Advances block `b` of a sampled part by one sample from its inputs `u` and its
    /// output `y` at the sample, and keeps `y`: shown from now on with no delay,
    /// waiting for the next sample instant with a one-sample delay.
    fn sampled_update(&self, b: usize, z: &mut [f64], u: &[f64], y: f64) {
        let bl = &self.blocks[b];
        let (ns, nd) = (bl.kind.n_states(), bl.kind.n_discrete());
        let g = bl.sampled.map(|g| &self.groups[g]);
        let t = g.map_or(0.0, |g| g.period_s);
        let delayed = g.is_some_and(|g| g.delay == Delay::OneSample);
        let zb = &mut z[bl.z_off..bl.z_off + ns + nd + 2];
        match (&bl.kind, &self.disc[b]) {
            (Kind::Lti { .. }, Some((ad, bd))) => {
                let next: Vec<f64> = (0..ns)
                    .map(|i| bd[(i, 0)] * u[0] + (0..ns).map(|j| ad[(i, j)] * zb[j]).sum::<f64>())
                    .collect();
                zb[..ns].copy_from_slice(&next);
            }
            (Kind::Integrator { k, min, max, .. }, _) => {
                zb[0] = (zb[0] + k * t * u[0]).clamp(*min, *max);
            }
            (k, _) => k.update(&mut zb[ns..ns + nd], u, y, true),
        }
        zb[ns + nd + usize::from(delayed)] = y;
    }

    /// At the end of the step before a sample instant of part `g` (period `n` steps)
    /// with a one-sample delay: the outputs of the last sample are shown from the next
    /// step on.
    fn show_next(&self, g: usize, n: u64, ctx: &Ctx, z: &mut [f64]) {
        if self.groups[g].delay != Delay::OneSample || (ctx.step + 1) % n != 0 {
            return;
        }
        for bl in self.blocks.iter().filter(|b| b.sampled == Some(g)) {
            let h = bl.z_off + bl.kind.n_states() + bl.kind.n_discrete();
            z[h] = z[h + 1];
        }
    }

    /// Reads the ports `reads` and evaluates `blocks` at `ctx`. At stages 2..4 of a
    /// sample step of a part with no computation delay, that part's signals are first
    /// computed by a pass at stage 1 (time `t_k`, the states at `t_k`, the stage-1
    /// inputs), so they do not depend on the inputs of stages 2..4.
    #[allow(clippy::too_many_arguments)]
    fn signals(
        &self,
        blocks: &[usize],
        reads: &[usize],
        ctx: &Ctx,
        x: &[f64],
        z: &[f64],
        u: &Inputs<'_>,
        sig: &mut [f64],
        sig1: &mut Vec<f64>,
        scratch: &mut Vec<f64>,
        found: &mut Vec<bool>,
    ) -> Result<(), ModuleError> {
        let mut need1 = false;
        if ctx.stage > 1 {
            for g in 0..self.groups.len() {
                need1 |= self.live(g, ctx)?;
            }
        }
        if need1 {
            let (u1, t1) = u.stage1().ok_or_else(|| {
                ModuleError::new(format!(
                    "{}: a sampled part needs the stage-1 inputs of the step at stage {}, and the runner did not give them",
                    self.file.display(),
                    ctx.stage
                ))
            })?;
            let ctx1 = Ctx {
                stage: 1,
                t_s: t1,
                ..*ctx
            };
            let xk = if self.copy_x {
                &z[self.n_zb..self.n_zb + self.n_x]
            } else {
                x
            };
            sig1.clear();
            sig1.resize(sig.len(), 0.0);
            self.read_inputs(reads, &u1, sig1, found)?;
            self.eval(blocks, &ctx1, xk, z, sig1, scratch, Pass::Sample)?;
            self.read_inputs(reads, u, sig, found)?;
            self.eval(blocks, ctx, x, z, sig, scratch, Pass::From(sig1))
        } else {
            self.read_inputs(reads, u, sig, found)?;
            self.eval(blocks, ctx, x, z, sig, scratch, Pass::Sample)
        }
    }

    /// Every signal of the diagram at `ctx` (slots as in [`FcsModule::slot`]), with
    /// every input port read.
    pub fn evaluate(
        &self,
        ctx: &Ctx,
        x: &[f64],
        z: &[f64],
        u: &Inputs<'_>,
    ) -> Result<Vec<f64>, ModuleError> {
        self.with_work(|w| {
            self.signals_in(w, &self.order, &self.all_ports, ctx, x, z, u)?;
            Ok(self.signals_of(w, ctx).to_vec())
        })
    }

    /// The linear state-space from signal `from` to signal `to`, with every block on
    /// the way in its linear form (limiters in their linear region, see
    /// [`Kind::small_signal`]). The signal `from` is replaced by the input, so a loop
    /// through it is opened there; blocks that do not lie between the two contribute
    /// constants and drop out.
    ///
    /// `op` gives operating values of signals by name, for the blocks that are linear
    /// only about an operating point: a schedule's scheduling signals (its gain is then
    /// `K(v0)`), a product's inputs that are not on the path, a switch's control input.
    /// Signals produced by constant blocks need no entry.
    pub fn path_state_space(
        &self,
        from: &str,
        to: &str,
        op: &BTreeMap<String, f64>,
    ) -> Result<StateSpace, FcsError> {
        Ok(self.linear_model(&[from], &[to], op)?.ss)
    }

    /// The linear model from the signals `from` (each replaced by an input, as in
    /// [`FcsModule::path_state_space`]) to the signals `to`: a MIMO state-space over
    /// the blocks that lie between them, with the module-state index of each of its
    /// states, for the linearization tool.
    pub fn linear_model(
        &self,
        from: &[&str],
        to: &[&str],
        op: &BTreeMap<String, f64>,
    ) -> Result<LinearModel, FcsError> {
        let e = |m: String| FcsError::new(&self.file, "", "", m);
        let mut op_slot = BTreeMap::new();
        for (n, v) in op {
            let s = self
                .slot(n)
                .ok_or_else(|| e(format!("operating point: no signal '{n}' in the diagram")))?;
            op_slot.insert(s, *v);
        }
        let slot = |n: &str| {
            self.slot(n)
                .ok_or_else(|| e(format!("no signal '{n}' in the diagram")))
        };
        let fs: Vec<usize> = from.iter().map(|n| slot(n)).collect::<Result<_, _>>()?;
        let ts: Vec<usize> = to.iter().map(|n| slot(n)).collect::<Result<_, _>>()?;
        let nb = self.blocks.len();
        let input_of = |s: usize| fs.iter().position(|&f| f == s);
        // Forward closure from `from` and backward closure from `to`, over every wire.
        let mut fwd = vec![false; nb];
        let mut changed = true;
        while changed {
            changed = false;
            for (b, bl) in self.blocks.iter().enumerate() {
                if !fwd[b]
                    && input_of(b).is_none()
                    && bl
                        .inputs
                        .iter()
                        .any(|&s| input_of(s).is_some() || (s < nb && fwd[s]))
                {
                    fwd[b] = true;
                    changed = true;
                }
            }
        }
        let mut bwd = vec![false; nb];
        let mut stack = ts.clone();
        while let Some(s) = stack.pop() {
            if s >= nb || bwd[s] || input_of(s).is_some() {
                continue;
            }
            bwd[s] = true;
            stack.extend(self.blocks[s].inputs.iter().copied());
        }
        let on_path = |s: usize| input_of(s).is_some() || (s < nb && fwd[s]);
        let set: Vec<usize> = (0..nb).filter(|&b| fwd[b] && bwd[b]).collect();
        let mut forms = Vec::with_capacity(set.len());
        for &b in &set {
            let bl = &self.blocks[b];
            if let Some(g) = bl.sampled {
                return Err(FcsError::new(
                    &bl.file,
                    &bl.name,
                    format!("sampled[{g}]"),
                    "the path runs through a sampled part; the linear model covers continuous paths only",
                ));
            }
            let ss = match bl.kind.linear() {
                Some(Linear::Continuous(ss)) => ss,
                Some(Linear::Discrete { .. }) => {
                    return Err(FcsError::new(&bl.file, &bl.name, "", "the path contains a sampled (discrete) block; the linear model covers continuous paths only"))
                }
                None if matches!(bl.kind, Kind::Schedule { .. } | Kind::Product { .. } | Kind::Switch { .. }) => {
                    self.operating_form(b, &on_path, &op_slot)?
                }
                None => bl.kind.small_signal().ok_or_else(|| {
                    FcsError::new(&bl.file, &bl.name, "", format!("block type '{}' has no linear form, and the path runs through it", bl.type_name))
                })?,
            };
            forms.push(ss);
        }
        let pos: BTreeMap<usize, usize> = set.iter().enumerate().map(|(i, &b)| (b, i)).collect();
        let n: usize = forms.iter().map(|f| f.states()).sum();
        let (m, nf, nt) = (set.len(), fs.len(), ts.len());
        let mut a = DMatrix::zeros(n, n);
        let mut by = DMatrix::zeros(n, m);
        let mut br = DMatrix::zeros(n, nf);
        let mut c = DMatrix::zeros(m, n);
        let mut dy = DMatrix::zeros(m, m);
        let mut dr = DMatrix::zeros(m, nf);
        let mut states = Vec::with_capacity(n);
        let mut off = 0;
        for (i, (&b, f)) in set.iter().zip(&forms).enumerate() {
            let k = f.states();
            a.view_mut((off, off), (k, k)).copy_from(&f.a);
            c.view_mut((i, off), (1, k)).copy_from(&f.c);
            states.extend(self.blocks[b].x_off..self.blocks[b].x_off + k);
            for (j, &s) in self.blocks[b].inputs.iter().enumerate() {
                if let Some(q) = input_of(s) {
                    for r in 0..k {
                        br[(off + r, q)] += f.b[(r, j)];
                    }
                    dr[(i, q)] += f.d[(0, j)];
                } else if let Some(&q) = pos.get(&s) {
                    for r in 0..k {
                        by[(off + r, q)] += f.b[(r, j)];
                    }
                    dy[(i, q)] += f.d[(0, j)];
                }
            }
            off += k;
        }
        let im = DMatrix::<f64>::identity(m, m) - &dy;
        let mi = im
            .try_inverse()
            .ok_or_else(|| e("the path's algebraic equations are singular".into()))?;
        let mc = &mi * &c;
        let md = &mi * &dr;
        let mut cout = DMatrix::zeros(nt, n);
        let mut dout = DMatrix::zeros(nt, nf);
        for (r, &t) in ts.iter().enumerate() {
            if let Some(q) = input_of(t) {
                dout[(r, q)] = 1.0;
            } else if let Some(&q) = pos.get(&t) {
                cout.row_mut(r).copy_from(&mc.row(q));
                dout.row_mut(r).copy_from(&md.row(q));
            }
        }
        Ok(LinearModel {
            ss: StateSpace {
                a: &a + &by * &mc,
                b: &br + &by * &md,
                c: cout,
                d: dout,
            },
            states,
        })
    }

    /// The linear form of a schedule, product or switch about the operating point
    /// (values from `op`, or the value of a constant block).
    fn operating_form(
        &self,
        b: usize,
        on_path: &dyn Fn(usize) -> bool,
        op: &BTreeMap<usize, f64>,
    ) -> Result<StateSpace, FcsError> {
        let bl = &self.blocks[b];
        let value = |s: usize| -> Result<f64, FcsError> {
            let name = self
                .names
                .iter()
                .find(|(_, &v)| v == s)
                .map(|(n, _)| n.clone())
                .unwrap_or_default();
            if let Some(Kind::Constant { value }) = self.blocks.get(s).map(|b| &b.kind) {
                return Ok(*value);
            }
            op.get(&s).copied().ok_or_else(|| {
                FcsError::new(&bl.file, &bl.name, "", format!("the path runs through this {} block: give the operating value of signal '{name}'", bl.type_name))
            })
        };
        let m = bl.inputs.len();
        let mut d = DMatrix::zeros(1, m);
        match &bl.kind {
            Kind::Schedule { table } => {
                if bl.inputs[1..].iter().any(|&s| on_path(s)) {
                    return Err(FcsError::new(&bl.file, &bl.name, "by", "the path runs through the scheduling variable itself; only the scheduled signal may be on the path"));
                }
                let v: Vec<f64> = bl.inputs[1..]
                    .iter()
                    .map(|&s| value(s))
                    .collect::<Result<_, _>>()?;
                d[(0, 0)] = table.eval(&v);
            }
            Kind::Product { divide } => {
                let path: Vec<usize> = (0..m).filter(|&j| on_path(bl.inputs[j])).collect();
                if path.len() != 1 || divide[path[0]] {
                    return Err(FcsError::new(&bl.file, &bl.name, "inputs", "a product is linearized only with one multiplied (not divided) input on the path"));
                }
                let mut g = 1.0;
                for (j, (&s, &div)) in bl.inputs.iter().zip(divide).enumerate() {
                    if j != path[0] {
                        let v = value(s)?;
                        g = if div { g / v } else { g * v };
                    }
                }
                d[(0, path[0])] = g;
            }
            Kind::Switch {
                threshold,
                criterion,
            } => {
                if on_path(bl.inputs[1]) {
                    return Err(FcsError::new(
                        &bl.file,
                        &bl.name,
                        "inputs[1]",
                        "the path runs through the switch's control input",
                    ));
                }
                let c = value(bl.inputs[1])?;
                let pass = match criterion {
                    crate::blocks::Criterion::GreaterEqual => c >= *threshold,
                    crate::blocks::Criterion::Greater => c > *threshold,
                    crate::blocks::Criterion::NonZero => c != 0.0,
                };
                d[(0, if pass { 0 } else { 2 })] = 1.0;
            }
            _ => {}
        }
        Ok(StateSpace::gain(d))
    }

    /// A Bode table of the path `from` -> `to` (see [`FcsModule::path_state_space`]):
    /// for each frequency (Hz), the magnitude in dB and the phase in degrees, unwrapped
    /// from the first frequency on (so it runs continuously past -180 deg), for
    /// `asesim fcs bode`.
    pub fn bode(
        &self,
        from: &str,
        to: &str,
        op: &BTreeMap<String, f64>,
        freqs_hz: &[f64],
    ) -> Result<Vec<BodePoint>, FcsError> {
        let g = self.frequency_response(from, to, op, freqs_hz)?;
        let mut out = Vec::with_capacity(g.len());
        let mut prev: Option<f64> = None;
        for (f, g) in freqs_hz.iter().zip(g) {
            let mut ph = g.arg().to_degrees();
            if let Some(p) = prev {
                ph -= 360.0 * ((ph - p) / 360.0).round();
            }
            prev = Some(ph);
            out.push(BodePoint {
                freq_hz: *f,
                gain: g,
                mag_db: 20.0 * g.norm().log10(),
                phase_deg: ph,
            });
        }
        Ok(out)
    }

    /// The frequency response (complex gains) from signal `from` to signal `to` at each
    /// frequency in Hz; see [`FcsModule::path_state_space`].
    pub fn frequency_response(
        &self,
        from: &str,
        to: &str,
        op: &BTreeMap<String, f64>,
        freqs_hz: &[f64],
    ) -> Result<Vec<Complex<f64>>, FcsError> {
        let ss = self.path_state_space(from, to, op)?;
        crate::linear::siso_response(&ss, freqs_hz)
            .into_iter()
            .zip(freqs_hz)
            .map(|(g, f)| {
                g.ok_or_else(|| {
                    FcsError::new(&self.file, "", "", format!("{f} Hz is a pole of the path"))
                })
            })
            .collect()
    }

    /// Steps (1) and (2) of [`Module::end_step`]: the discrete states' and memories'
    /// update at the step boundary, from the diagram at `t_k` (the signals of stage 1,
    /// evaluated again or found in the memo).
    fn update_discrete(
        &self,
        w: &mut Work,
        ctx: &Ctx,
        z: &mut [f64],
        u: &Inputs<'_>,
    ) -> Result<(), ModuleError> {
        let mut xk = std::mem::take(&mut w.xk);
        xk.clear();
        if self.copy_x {
            xk.extend_from_slice(&z[self.n_zb..self.n_zb + self.n_x]);
        }
        let r = self.signals_in(w, &self.order, &self.all_ports, ctx, &xk, z, u);
        w.xk = xk;
        r?;
        let Work {
            memo,
            sig,
            scratch,
            fresh,
            ..
        } = w;
        let sig: &[f64] = if self.groups.is_empty() {
            &memo[usize::from(ctx.stage.clamp(1, 4) - 1)].sig
        } else {
            sig
        };
        for (bi, b) in self.blocks.iter().enumerate() {
            let nz = b.kind.n_discrete();
            if nz == 0 || b.sampled.is_some() {
                continue;
            }
            let hit = self.sample_hit(b, ctx)?;
            scratch.clear();
            scratch.extend(b.inputs.iter().map(|&s| sig[s]));
            b.kind
                .update(&mut z[b.z_off..b.z_off + nz], scratch, sig[bi], hit);
        }
        for g in 0..self.groups.len() {
            let n = self.period_steps(g, ctx)?;
            if ctx.step % n != 0 {
                self.show_next(g, n, ctx, z);
                continue;
            }
            // The part's outputs from the sample at t_k (as the stages of this step saw
            // them when it has no delay), then its states and memories, each from those
            // values.
            fresh.clear();
            fresh.extend_from_slice(sig);
            for &b in &self.sample_order {
                let bl = &self.blocks[b];
                if bl.sampled == Some(g) {
                    scratch.clear();
                    scratch.extend(bl.inputs.iter().map(|&s| fresh[s]));
                    fresh[b] = self.sampled_value(b, ctx, z, scratch);
                }
            }
            for &b in &self.sample_order {
                let bl = &self.blocks[b];
                if bl.sampled == Some(g) {
                    scratch.clear();
                    scratch.extend(bl.inputs.iter().map(|&s| fresh[s]));
                    self.sampled_update(b, z, scratch, fresh[b]);
                }
            }
            self.show_next(g, n, ctx, z);
        }
        Ok(())
    }

    fn sample_hit(&self, b: &Block, ctx: &Ctx) -> Result<bool, ModuleError> {
        let Some(t) = b.kind.sample_period() else {
            return Ok(true);
        };
        let n = (t / ctx.dt_s).round();
        if n < 1.0 || (n * ctx.dt_s - t).abs() > 1e-9 * t {
            return Err(ModuleError::new(format!(
                "{}: block '{}': sample_period_s = {t} s is not a whole multiple of the step dt = {} s",
                b.file.display(),
                b.name,
                ctx.dt_s
            )));
        }
        Ok(ctx.step % (n as u64) == 0)
    }
}

fn in_port(
    file: &Path,
    i: usize,
    inp: &RawInput,
    nb: usize,
    next: &mut usize,
) -> Result<InPort, FcsError> {
    let kind = parse_kind(file, &format!("input[{i}].kind"), &inp.kind)?;
    if !msgs::valid_name(&inp.port) {
        return Err(FcsError::new(
            file,
            "",
            format!("input[{i}].port"),
            format!("'{}' is not a valid port name", inp.port),
        ));
    }
    let have = kind_fields(kind);
    let mut fields = Vec::new();
    let mut paths = Vec::new();
    for field in inp.fields.keys() {
        // A NamedControls input is read by control name (`lef_rad`), not by path.
        if kind == PayloadKind::NamedControls {
            fields.push((field.clone(), nb + *next));
            paths.push((vec![crate::fields::Seg::Field(field.clone())], nb + *next));
            *next += 1;
            continue;
        }
        let top = field.split(['[', '.']).next().unwrap_or(field);
        if !have.iter().any(|h| h == top) {
            return Err(FcsError::new(
                file,
                "",
                format!("input[{i}].fields.{field}"),
                format!(
                    "{} has no field '{top}' (its fields: {})",
                    inp.kind,
                    have.join(", ")
                ),
            ));
        }
        let Some(path) = crate::fields::parse_path(field) else {
            return Err(FcsError::new(
                file,
                "",
                format!("input[{i}].fields.{field}"),
                "not a field path (name, name[i] or name.sub)",
            ));
        };
        paths.push((path, nb + *next));
        fields.push((field.clone(), nb + *next));
        *next += 1;
    }
    Ok(InPort {
        name: inp.port.clone(),
        kind,
        fields,
        paths,
    })
}

fn index_of(path: &str, name: &str) -> Option<usize> {
    path.strip_prefix(name)?
        .strip_prefix('[')?
        .strip_suffix(']')?
        .parse()
        .ok()
}

fn read_fields(
    port: &InPort,
    p: &Payload,
    sig: &mut [f64],
    found: &mut Vec<bool>,
) -> Result<(), ModuleError> {
    let missing = |f: &str| {
        ModuleError::new(format!(
            "input '{}': the {} message has no field '{f}'",
            port.name,
            p.kind().name()
        ))
    };
    match p {
        Payload::PilotCommands(c) => {
            for (f, s) in &port.fields {
                sig[*s] = match f.as_str() {
                    "nz_cmd_g" => c.nz_cmd_g,
                    "roll_rate_cmd_rad_s" => c.roll_rate_cmd_rad_s,
                    "pedal_rad" => c.pedal_rad,
                    "throttle" => c.throttle,
                    _ => return Err(missing(f)),
                };
            }
        }
        Payload::ControlInputs(c) => {
            for (f, s) in &port.fields {
                sig[*s] = match f.as_str() {
                    "elevator_rad" => c.elevator_rad,
                    "aileron_rad" => c.aileron_rad,
                    "rudder_rad" => c.rudder_rad,
                    "throttle" => c.throttle,
                    _ => return Err(missing(f)),
                };
            }
        }
        Payload::FcsSignals(v) => {
            for (f, s) in &port.fields {
                let i = index_of(f, "values").ok_or_else(|| missing(f))?;
                sig[*s] = *v.values.get(i).ok_or_else(|| missing(f))?;
            }
        }
        Payload::NamedControls(v) => {
            for (f, s) in &port.fields {
                let i = v.names.iter().position(|n| n == f).ok_or_else(|| {
                    ModuleError::new(format!(
                        "input '{}': the NamedControls message has no control '{f}' (it has: {})",
                        port.name,
                        v.names.join(", ")
                    ))
                })?;
                sig[*s] = *v.values.get(i).ok_or_else(|| missing(f))?;
            }
        }
        _ => {
            // Any other kind: walk the message once for the wanted leaves.
            found.clear();
            found.resize(port.paths.len(), false);
            crate::fields::extract(p, &port.paths, sig, found);
            if let Some(i) = found.iter().position(|f| !f) {
                return Err(missing(&port.fields[i].0));
            }
        }
    }
    Ok(())
}

fn generic_payload(
    kind: PayloadKind,
    fields: &[(String, usize)],
    sig: &[f64],
) -> Result<Payload, String> {
    let mut obj = serde_json::Map::new();
    for (f, s) in fields {
        let v = serde_json::Value::from(sig[*s]);
        if let Some((name, rest)) = f.split_once('[') {
            let i: usize = rest
                .trim_end_matches(']')
                .parse()
                .map_err(|_| format!("bad field index in '{f}'"))?;
            let arr = obj
                .entry(name.to_owned())
                .or_insert_with(|| serde_json::Value::Array(Vec::new()));
            if let serde_json::Value::Array(a) = arr {
                if a.len() <= i {
                    a.resize(i + 1, serde_json::Value::from(0.0));
                }
                a[i] = v;
            }
        } else {
            obj.insert(f.clone(), v);
        }
    }
    let bytes = serde_json::to_vec(&serde_json::Value::Object(obj)).map_err(|e| e.to_string())?;
    Payload::from_json(kind, &bytes)
        .map_err(|e| format!("these fields do not make a {}: {e}", kind.name()))
}

/// Evaluation order: every block after the blocks it reads directly (`direct(b, s)`:
/// block `b` reads block `s` at the same instant); a cycle of direct-feedthrough blocks
/// is an algebraic loop.
fn topo_order(
    blocks: &[Block],
    nb: usize,
    direct: &dyn Fn(usize, usize) -> bool,
) -> Result<Vec<usize>, FcsError> {
    let mut colour = vec![0u8; nb];
    let mut order = Vec::with_capacity(nb);
    fn visit(
        b: usize,
        blocks: &[Block],
        nb: usize,
        direct: &dyn Fn(usize, usize) -> bool,
        colour: &mut [u8],
        order: &mut Vec<usize>,
        path: &mut Vec<usize>,
    ) -> Result<(), FcsError> {
        if colour[b] == 2 {
            return Ok(());
        }
        if colour[b] == 1 {
            // `path` runs from consumers to producers; the loop in signal-flow order
            // starts at `b` and runs back up the path.
            let start = path.iter().position(|&p| p == b).unwrap_or(0);
            let mut names = vec![blocks[b].name.clone()];
            names.extend(
                path[start + 1..]
                    .iter()
                    .rev()
                    .map(|&p| blocks[p].name.clone()),
            );
            names.push(blocks[b].name.clone());
            return Err(FcsError::new(
                &blocks[b].file,
                &blocks[b].name,
                "",
                format!(
                    "algebraic loop: {} (every block in it passes its input straight through; put a block with a state in the loop, e.g. a lag, an integrator or a delay)",
                    names.join(" -> ")
                ),
            ));
        }
        colour[b] = 1;
        path.push(b);
        for &s in &blocks[b].inputs {
            if s < nb && direct(b, s) {
                visit(s, blocks, nb, direct, colour, order, path)?;
            }
        }
        path.pop();
        colour[b] = 2;
        order.push(b);
        Ok(())
    }
    for b in 0..nb {
        let mut path = Vec::new();
        visit(b, blocks, nb, direct, &mut colour, &mut order, &mut path)?;
    }
    Ok(order)
}

impl Module for FcsModule {
    fn inputs(&self) -> Vec<InputSpec> {
        self.in_ports
            .iter()
            .map(|p| InputSpec::new(&p.name, p.kind))
            .collect()
    }

    fn outputs(&self) -> Vec<OutputSpec> {
        self.out_ports
            .iter()
            .map(|p| OutputSpec::new(&p.name, p.kind, &p.reads))
            .collect()
    }

    fn state_names(&self) -> Vec<String> {
        let mut v = Vec::with_capacity(self.n_x);
        for b in self.blocks.iter().filter(|b| b.sampled.is_none()) {
            for i in 0..b.kind.n_states() {
                v.push(format!("{}.x{i}", b.name));
            }
        }
        v
    }

    fn initial_state(&self) -> Vec<f64> {
        self.blocks
            .iter()
            .filter(|b| b.sampled.is_none())
            .flat_map(|b| b.kind.initial_state())
            .collect()
    }

    fn discrete_names(&self) -> Vec<String> {
        let mut v = Vec::new();
        for b in &self.blocks {
            if b.sampled.is_some() {
                for i in 0..b.kind.n_states() {
                    v.push(format!("{}.s{i}", b.name));
                }
            }
            for i in 0..b.kind.n_discrete() {
                v.push(format!("{}.z{i}", b.name));
            }
            if b.sampled.is_some() {
                v.push(format!("{}.held", b.name));
                v.push(format!("{}.next", b.name));
            }
        }
        if self.copy_x {
            v.extend(
                self.state_names()
                    .into_iter()
                    .map(|n| format!("{n}@step_start")),
            );
        }
        v
    }

    fn initial_discrete(&self) -> Vec<f64> {
        let mut z: Vec<f64> = Vec::with_capacity(self.n_zb + self.n_x);
        for b in &self.blocks {
            if b.sampled.is_some() {
                z.extend(b.kind.initial_state());
            }
            z.extend(b.kind.initial_discrete());
            if b.sampled.is_some() {
                // Shown before the first sample of a part with a one-sample delay.
                z.extend([0.0, 0.0]);
            }
        }
        if self.copy_x {
            z.extend(self.initial_state());
        }
        z
    }

    fn output(
        &self,
        port: usize,
        ctx: &Ctx,
        x: &[f64],
        z: &[f64],
        u: &Inputs<'_>,
    ) -> Result<Payload, ModuleError> {
        let mut y = Payload::Force1D(msgs::Force1D { force_n: 0.0 });
        self.output_into(port, ctx, x, z, u, &mut y)?;
        Ok(y)
    }

    fn output_into(
        &self,
        port: usize,
        ctx: &Ctx,
        x: &[f64],
        z: &[f64],
        u: &Inputs<'_>,
        out: &mut Payload,
    ) -> Result<(), ModuleError> {
        let p = self
            .out_ports
            .get(port)
            .ok_or_else(|| ModuleError::new(format!("no output port {port}")))?;
        self.with_work(|w| {
            self.signals_in(w, &p.blocks, &p.reads, ctx, x, z, u)?;
            self.write_output(p, self.signals_of(w, ctx), out)
        })
    }

    fn derivatives(
        &self,
        ctx: &Ctx,
        x: &[f64],
        z: &[f64],
        u: &Inputs<'_>,
        dx: &mut [f64],
    ) -> Result<(), ModuleError> {
        self.with_work(|w| {
            self.signals_in(w, &self.order, &self.all_ports, ctx, x, z, u)?;
            let sig = if self.groups.is_empty() {
                &w.memo[usize::from(ctx.stage.clamp(1, 4) - 1)].sig
            } else {
                &w.sig
            };
            let scratch = &mut w.scratch;
            for b in &self.blocks {
                let nx = b.kind.n_states();
                if nx == 0 || b.sampled.is_some() {
                    continue;
                }
                scratch.clear();
                scratch.extend(b.inputs.iter().map(|&s| sig[s]));
                b.kind.derivatives(
                    &x[b.x_off..b.x_off + nx],
                    scratch,
                    &mut dx[b.x_off..b.x_off + nx],
                );
            }
            Ok(())
        })
    }

    /// At each step boundary, in this order: (1) the whole diagram is evaluated at
    /// `t_k` from the states at `t_k` and the stage-1 inputs; (2) every discrete block
    /// at a sample instant, and every memory block, updates from those values, in block
    /// order (no update sees another's new value); (3) limited integrators are clamped
    /// to their limits; (4) the copy of `x` kept in `z` is set to `x_{k+1}`.
    fn end_step(
        &self,
        ctx: &Ctx,
        x_next: &mut [f64],
        z: &mut [f64],
        u: &Inputs<'_>,
    ) -> Result<(), ModuleError> {
        if self.n_zb > 0 {
            self.with_work(|w| self.update_discrete(w, ctx, z, u))?;
        }
        for b in &self.blocks {
            let nx = b.kind.n_states();
            if nx > 0 && b.sampled.is_none() {
                b.kind.project(&mut x_next[b.x_off..b.x_off + nx]);
            }
        }
        if self.copy_x {
            z[self.n_zb..self.n_zb + self.n_x].copy_from_slice(x_next);
        }
        Ok(())
    }
}

//! The checkpoint's binary encoding: little-endian integers, floats as
//! their IEEE bits, length-prefixed strings and vectors, and the agents'
//! and the run's state field by field (the layout `super` documents).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::model::automaton::Mode;
use crate::model::kinematics::Command;
use crate::sim::controller::ControlState;
use crate::sim::state::{AgentState, Milestones, Monitors, SimState};

/// Little-endian encoder into a byte buffer.
#[derive(Default)]
pub(super) struct Enc(pub(super) Vec<u8>);

impl Enc {
    pub(super) fn u8(&mut self, v: u8) {
        self.0.push(v);
    }
    pub(super) fn bool(&mut self, v: bool) {
        self.u8(v as u8);
    }
    pub(super) fn u64(&mut self, v: u64) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    pub(super) fn u128(&mut self, v: u128) {
        self.0.extend_from_slice(&v.to_le_bytes());
    }
    pub(super) fn f64(&mut self, v: f64) {
        self.0.extend_from_slice(&v.to_bits().to_le_bytes());
    }
    pub(super) fn f64s(&mut self, v: &[f64]) {
        for &x in v {
            self.f64(x);
        }
    }
    /// A length, then the values.
    pub(super) fn f64_vec(&mut self, v: &[f64]) {
        self.u64(v.len() as u64);
        self.f64s(v);
    }
    pub(super) fn opt_f64(&mut self, v: Option<f64>) {
        self.bool(v.is_some());
        self.f64(v.unwrap_or(0.0));
    }
    pub(super) fn str(&mut self, s: &str) {
        self.u64(s.len() as u64);
        self.0.extend_from_slice(s.as_bytes());
    }
}

/// Bounded little-endian decoder; every failure is a message.
pub(super) struct Dec<'a> {
    pub(super) b: &'a [u8],
}

pub(super) type R<T> = Result<T, String>;

impl<'a> Dec<'a> {
    pub(super) fn take(&mut self, n: usize) -> R<&'a [u8]> {
        if n > self.b.len() {
            return Err("the body ends early".into());
        }
        let (h, t) = self.b.split_at(n);
        self.b = t;
        Ok(h)
    }
    pub(super) fn arr<const N: usize>(&mut self) -> R<[u8; N]> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N)?);
        Ok(a)
    }
    pub(super) fn u8(&mut self) -> R<u8> {
        Ok(self.take(1)?[0])
    }
    pub(super) fn bool(&mut self) -> R<bool> {
        match self.u8()? {
            0 => Ok(false),
            1 => Ok(true),
            v => Err(format!("flag byte {v} is neither 0 nor 1")),
        }
    }
    pub(super) fn u64(&mut self) -> R<u64> {
        Ok(u64::from_le_bytes(self.arr()?))
    }
    pub(super) fn u128(&mut self) -> R<u128> {
        Ok(u128::from_le_bytes(self.arr()?))
    }
    pub(super) fn f64(&mut self) -> R<f64> {
        Ok(f64::from_bits(self.u64()?))
    }
    pub(super) fn f64s<const N: usize>(&mut self) -> R<[f64; N]> {
        let mut a = [0.0; N];
        for x in &mut a {
            *x = self.f64()?;
        }
        Ok(a)
    }
    pub(super) fn opt_f64(&mut self) -> R<Option<f64>> {
        let some = self.bool()?;
        let v = self.f64()?;
        Ok(some.then_some(v))
    }
    /// A length of items of `size` bytes each that must fit in what is left.
    pub(super) fn len(&mut self, size: usize) -> R<usize> {
        let n = self.u64()?;
        if n.saturating_mul(size as u64) > self.b.len() as u64 {
            return Err(format!("a length of {n} exceeds the body"));
        }
        Ok(n as usize)
    }
    /// A length, then that many values (as [`Enc::f64_vec`] writes them).
    pub(super) fn f64_vec(&mut self) -> R<Vec<f64>> {
        let n = self.len(8)?;
        (0..n).map(|_| self.f64()).collect()
    }
    pub(super) fn str(&mut self) -> R<String> {
        let n = self.len(1)?;
        String::from_utf8(self.take(n)?.to_vec()).map_err(|_| "a string is not UTF-8".into())
    }
}

pub(super) fn encode_agent(e: &mut Enc, a: &AgentState) {
    // Destructured in full: a field added to AgentState fails to compile here
    // until the checkpoint carries it.
    let AgentState {
        p,
        att,
        mode,
        waypoint,
        p_star,
        att_star,
        hold_clock,
        wait_clock,
        gamma_acc,
        effort,
        time_in_mode,
        mode_switches,
        leader,
        stall_ref,
        cmd,
        e_hat,
        terms,
        path,
    } = a;
    let Command { lin, rates } = cmd;
    e.f64s(p);
    e.f64s(att);
    e.u8(mode.index() as u8);
    e.bool(waypoint.is_some());
    e.u64(waypoint.unwrap_or(0) as u64);
    e.f64s(p_star);
    e.f64s(att_star);
    e.f64(*hold_clock);
    e.f64(*wait_clock);
    e.f64(*gamma_acc);
    e.f64(*effort);
    e.f64s(time_in_mode);
    e.u64(*mode_switches);
    e.bool(*leader);
    e.f64s(&stall_ref.0);
    e.f64(stall_ref.1);
    e.f64s(lin);
    e.f64s(rates);
    e.f64(*e_hat);
    e.f64s(terms);
    e.u64(path.len() as u64);
    for c in path {
        e.f64s(c);
    }
}

pub(super) fn decode_agent(d: &mut Dec) -> R<AgentState> {
    let p = d.f64s()?;
    let att = d.f64s()?;
    let m = d.u8()? as usize;
    let mode = *Mode::ALL
        .get(m)
        .ok_or_else(|| format!("mode index {m} is not a mode"))?;
    let has_wp = d.bool()?;
    let wp = d.u64()?;
    Ok(AgentState {
        p,
        att,
        mode,
        waypoint: has_wp.then_some(wp as usize),
        p_star: d.f64s()?,
        att_star: d.f64s()?,
        hold_clock: d.f64()?,
        wait_clock: d.f64()?,
        gamma_acc: d.f64()?,
        effort: d.f64()?,
        time_in_mode: d.f64s()?,
        mode_switches: d.u64()?,
        leader: d.bool()?,
        stall_ref: (d.f64s()?, d.f64()?),
        cmd: Command {
            lin: d.f64s()?,
            rates: d.f64s()?,
        },
        e_hat: d.f64()?,
        terms: d.f64s()?,
        path: {
            let n = d.len(24)?;
            (0..n).map(|_| d.f64s()).collect::<R<Vec<[f64; 3]>>>()?
        },
    })
}

pub(super) fn encode_state(e: &mut Enc, st: &SimState) {
    let SimState {
        t,
        steps,
        agents,
        e0,
        error,
        milestones,
        monitors,
        rng,
        control,
    } = st;
    let Milestones {
        t_90,
        t_99,
        t_999,
        t_full,
    } = milestones;
    let Monitors {
        min_separation_margin,
        collisions,
        first_collision,
        in_contact,
        contact_filter_steps,
        waypoint_reselections,
        error_rises,
        first_error_rise,
        min_obstacle_clearance,
        obstacle_collisions,
    } = monitors;
    e.f64(*t);
    e.u64(*steps);
    e.f64(*e0);
    e.f64(*error);
    for m in [t_90, t_99, t_999, t_full] {
        e.opt_f64(*m);
    }
    e.f64(*min_separation_margin);
    e.u64(*collisions);
    e.bool(first_collision.is_some());
    let (ct, ci, cj) = first_collision.unwrap_or((0.0, 0, 0));
    e.f64(ct);
    e.u64(ci as u64);
    e.u64(cj as u64);
    e.u64(in_contact.len() as u64);
    for &c in in_contact {
        e.bool(c);
    }
    e.u64(*contact_filter_steps);
    e.u64(*waypoint_reselections);
    e.u64(*error_rises);
    e.bool(first_error_rise.is_some());
    let (rt, ra) = first_error_rise.unwrap_or((0.0, 0.0));
    e.f64(rt);
    e.f64(ra);
    e.f64(*min_obstacle_clearance);
    e.u64(*obstacle_collisions);
    encode_rng(e, rng);
    e.u64(agents.len() as u64);
    for a in agents {
        encode_agent(e, a);
    }
    encode_control(e, control);
}

/// The controller's state: a tag (0 none, 1 lawnmower, 2 random), then its data.
fn encode_control(e: &mut Enc, c: &ControlState) {
    match c {
        ControlState::None => e.u8(0),
        ControlState::Lawnmower(seg) => {
            e.u8(1);
            e.u64(seg.len() as u64);
            for &s in seg {
                e.u64(s);
            }
        }
        ControlState::Random(rng) => {
            e.u8(2);
            encode_rng(e, rng);
        }
    }
}

fn decode_control(d: &mut Dec) -> R<ControlState> {
    match d.u8()? {
        0 => Ok(ControlState::None),
        1 => {
            let n = d.len(8)?;
            Ok(ControlState::Lawnmower(
                (0..n).map(|_| d.u64()).collect::<R<Vec<u64>>>()?,
            ))
        }
        2 => Ok(ControlState::Random(Box::new(decode_rng(d)?))),
        t => Err(format!("controller state tag {t} is not a controller's")),
    }
}

fn encode_rng(e: &mut Enc, rng: &ChaCha8Rng) {
    e.0.extend_from_slice(&rng.get_seed());
    e.u64(rng.get_stream());
    e.u128(rng.get_word_pos());
}

fn decode_rng(d: &mut Dec) -> R<ChaCha8Rng> {
    let seed: [u8; 32] = d.arr()?;
    let stream = d.u64()?;
    let word_pos = d.u128()?;
    let mut rng = ChaCha8Rng::from_seed(seed);
    rng.set_stream(stream);
    rng.set_word_pos(word_pos);
    Ok(rng)
}

pub(super) fn decode_state(d: &mut Dec) -> R<SimState> {
    let t = d.f64()?;
    let steps = d.u64()?;
    let e0 = d.f64()?;
    let error = d.f64()?;
    let milestones = Milestones {
        t_90: d.opt_f64()?,
        t_99: d.opt_f64()?,
        t_999: d.opt_f64()?,
        t_full: d.opt_f64()?,
    };
    let min_separation_margin = d.f64()?;
    let collisions = d.u64()?;
    let has_c = d.bool()?;
    let c = (d.f64()?, d.u64()? as usize, d.u64()? as usize);
    let n_contact = d.len(1)?;
    let mut in_contact = Vec::with_capacity(n_contact);
    for _ in 0..n_contact {
        in_contact.push(d.bool()?);
    }
    let contact_filter_steps = d.u64()?;
    let waypoint_reselections = d.u64()?;
    let error_rises = d.u64()?;
    let has_r = d.bool()?;
    let r = (d.f64()?, d.f64()?);
    let min_obstacle_clearance = d.f64()?;
    let obstacle_collisions = d.u64()?;
    let monitors = Monitors {
        min_separation_margin,
        collisions,
        first_collision: has_c.then_some(c),
        in_contact,
        contact_filter_steps,
        waypoint_reselections,
        error_rises,
        first_error_rise: has_r.then_some(r),
        min_obstacle_clearance,
        obstacle_collisions,
    };
    let rng = decode_rng(d)?;
    let n = d.len(1)?;
    let mut agents = Vec::with_capacity(n);
    for _ in 0..n {
        agents.push(decode_agent(d)?);
    }
    Ok(SimState {
        t,
        steps,
        agents,
        e0,
        error,
        milestones,
        monitors,
        rng,
        control: decode_control(d)?,
    })
}

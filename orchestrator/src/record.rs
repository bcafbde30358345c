//! A run's recording and the files it is written to: `trajectory.csv`,
//! `trajectory.npy` (shape frames x N x 3, little-endian f64) and `plan.csv`.
//!
//! `plan.csv` holds what the leaders were told to do at each recorded step: with
//! `[[legs]]` that is each leg's own plan (made at its hand-over from the chain's state),
//! so it is recorded with the run rather than recomputed from leg 0's plan.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::Path;

use wavechain_agent::integrate::Kinematics;
use wavechain_leader::End;

use crate::setup::Setup;

/// Positions of every agent at the recorded steps, frame-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    pub n_agents: usize,
    pub dt_secs: f64,
    pub steps: Vec<u64>,
    pub positions: Vec<[f64; 3]>,
    /// The leaders' planned state (left, right) at each recorded step: the plan of the
    /// leg in charge of that step, as the leaders replayed it. Empty if not recorded.
    pub leaders: Vec<[Kinematics; 2]>,
}

impl Recording {
    pub fn new(setup: &Setup) -> Recording {
        let frames = (setup.steps / setup.record_stride + 2) as usize;
        Recording {
            n_agents: setup.n_agents,
            dt_secs: setup.dt_secs,
            steps: Vec::with_capacity(frames),
            positions: Vec::with_capacity(frames * setup.n_agents),
            leaders: Vec::with_capacity(frames),
        }
    }

    /// The leaders' planned state at the next recorded step (push it with the frame).
    pub fn push_leaders(&mut self, left: Kinematics, right: Kinematics) {
        self.leaders.push([left, right]);
    }

    /// `plan.csv` of this run: the leaders' planned state at each recorded frame. A
    /// recording without it (never the case for `simulate` and `run`) falls back to
    /// leg 0's plan.
    pub fn write_plan_csv(&self, setup: &Setup, path: &Path) -> io::Result<()> {
        if self.leaders.len() != self.frames() {
            return write_plan_csv(setup, path);
        }
        write_plan_rows(path, self.steps.iter().zip(&self.leaders).map(|(&k, l)| (k, setup.t_of(k), *l)))
    }

    pub fn push(&mut self, step: u64, positions: impl Iterator<Item = [f64; 3]>) {
        self.steps.push(step);
        self.positions.extend(positions);
        debug_assert_eq!(self.positions.len(), self.steps.len() * self.n_agents);
    }

    pub fn frames(&self) -> usize {
        self.steps.len()
    }

    /// Position of agent j in frame f.
    pub fn at(&self, frame: usize, agent: usize) -> [f64; 3] {
        self.positions[frame * self.n_agents + agent]
    }

    pub fn write_csv(&self, path: &Path) -> io::Result<()> {
        let mut w = BufWriter::new(File::create(path)?);
        writeln!(w, "step,t_secs,agent,x,y,z")?;
        for (f, &step) in self.steps.iter().enumerate() {
            let t = step as f64 * self.dt_secs;
            for j in 0..self.n_agents {
                let p = self.at(f, j);
                writeln!(w, "{step},{t},{j},{},{},{}", p[0], p[1], p[2])?;
            }
        }
        w.flush()
    }

    pub fn write_npy(&self, path: &Path) -> io::Result<()> {
        let mut w = BufWriter::new(File::create(path)?);
        write_npy_header(&mut w, &[self.frames(), self.n_agents, 3])?;
        for p in &self.positions {
            for v in p {
                w.write_all(&v.to_le_bytes())?;
            }
        }
        w.flush()
    }

    /// Read back a `trajectory.npy` written by `write_npy` (shape frames x N x 3).
    pub fn read_npy(path: &Path) -> io::Result<(Vec<usize>, Vec<f64>)> {
        let bytes = std::fs::read(path)?;
        let bad = |m: &str| io::Error::new(io::ErrorKind::InvalidData, format!("{}: {m}", path.display()));
        if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
            return Err(bad("not a .npy file"));
        }
        let hlen = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        let header = std::str::from_utf8(bytes.get(10..10 + hlen).ok_or_else(|| bad("truncated header"))?)
            .map_err(|_| bad("header is not text"))?;
        if !header.contains("'descr': '<f8'") {
            return Err(bad("dtype is not <f8"));
        }
        let shape_txt =
            header.split("'shape': (").nth(1).and_then(|s| s.split(')').next()).ok_or_else(|| bad("no shape"))?;
        let shape: Vec<usize> = shape_txt
            .split(',')
            .filter(|s| !s.trim().is_empty())
            .map(|s| s.trim().parse::<usize>().map_err(|_| bad("bad shape")))
            .collect::<Result<_, _>>()?;
        let data = &bytes[10 + hlen..];
        let count: usize = shape.iter().product();
        if data.len() != count * 8 {
            return Err(bad("data length does not match the shape"));
        }
        let values = data.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8]))).collect();
        Ok((shape, values))
    }
}

fn write_npy_header(w: &mut impl Write, shape: &[usize]) -> io::Result<()> {
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let mut header = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({},), }}", dims.join(", "));
    // Pad so that magic (6) + version (2) + length (2) + header is a multiple of 64.
    let total = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - total % 64) % 64));
    header.push('\n');
    w.write_all(b"\x93NUMPY\x01\x00")?;
    w.write_all(&(header.len() as u16).to_le_bytes())?;
    w.write_all(header.as_bytes())
}

/// Both leaders' planned position, velocity and acceleration at every recorded step,
/// from leg 0's plan (`wavechain plan`: later legs are planned only during a run).
pub fn write_plan_csv(setup: &Setup, path: &Path) -> io::Result<()> {
    let at = |end: End, t: f64| {
        let s = setup.plan.leader(end, t);
        Kinematics { position: s.position, velocity: s.velocity, acceleration: s.acceleration }
    };
    write_plan_rows(
        path,
        setup.recorded_steps().into_iter().map(|k| {
            let t = setup.t_of(k);
            (k, t, [at(End::Left, t), at(End::Right, t)])
        }),
    )
}

fn write_plan_rows(path: &Path, rows: impl Iterator<Item = (u64, f64, [Kinematics; 2])>) -> io::Result<()> {
    let mut w = BufWriter::new(File::create(path)?);
    write!(w, "step,t_secs")?;
    for who in ["left", "right"] {
        for q in ["x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az"] {
            write!(w, ",{who}_{q}")?;
        }
    }
    writeln!(w)?;
    for (step, t, leaders) in rows {
        write!(w, "{step},{t}")?;
        for s in leaders {
            for v in s.position.iter().chain(&s.velocity).chain(&s.acceleration) {
                write!(w, ",{v}")?;
            }
        }
        writeln!(w)?;
    }
    w.flush()
}

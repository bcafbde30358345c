//! A run's recording and the files it is written to: `trajectory.csv`,
//! `trajectory.npy` (shape frames x N x 3, little-endian f64) and `plan.csv`.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::Path;

use wavechain_leader::End;

use crate::setup::Setup;

/// Positions of every agent at the recorded steps, frame-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    pub n_agents: usize,
    pub dt_secs: f64,
    pub steps: Vec<u64>,
    pub positions: Vec<[f64; 3]>,
}

impl Recording {
    pub fn new(setup: &Setup) -> Recording {
        let frames = (setup.steps / setup.record_stride + 2) as usize;
        Recording {
            n_agents: setup.n_agents,
            dt_secs: setup.dt_secs,
            steps: Vec::with_capacity(frames),
            positions: Vec::with_capacity(frames * setup.n_agents),
        }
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

/// Both leaders' planned position, velocity and acceleration at every recorded step.
pub fn write_plan_csv(setup: &Setup, path: &Path) -> io::Result<()> {
    let mut w = BufWriter::new(File::create(path)?);
    write!(w, "step,t_secs")?;
    for who in ["left", "right"] {
        for q in ["x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az"] {
            write!(w, ",{who}_{q}")?;
        }
    }
    writeln!(w)?;
    for step in setup.recorded_steps() {
        let t = setup.t_of(step);
        write!(w, "{step},{t}")?;
        for end in [End::Left, End::Right] {
            let s = setup.plan.leader(end, t);
            for v in s.position.iter().chain(&s.velocity).chain(&s.acceleration) {
                write!(w, ",{v}")?;
            }
        }
        writeln!(w)?;
    }
    w.flush()
}
